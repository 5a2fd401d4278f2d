"""Every built-in term: forces = −∇U, and exact Jacobians = differences of forces.

20 random non-degenerate configurations with random velocities per term, each
comparison to a relative error <= 1e-6 (issue 2).
"""

from __future__ import annotations

import numpy as np
import pytest
from finite_differences import gradient, jacobian, relative_error, spread_points

import potentia as pt

N = 6
PAIRS = np.array([[0, 1], [2, 3], [1, 4], [5, 0]])
TRIPLES = np.array([[0, 1, 2], [1, 2, 3], [3, 4, 5]])
TOL = 1e-6
H = 1e-6  # position step: the configurations span the unit cube
H_V = 1e-4  # velocity step: every built-in force is linear in v, so only rounding matters


def _signed(rng, m):
    return rng.uniform(0.5, 2.0, m) * rng.choice([-1.0, 1.0], m)


def _area(p):
    """Triangle area minus 0.1, and the squared length of one side minus 0.2."""
    a, b = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    return np.stack([0.5 * np.linalg.norm(np.cross(a, b), axis=-1) - 0.1, np.sum(a * a, axis=-1) - 0.2], axis=-1)


def _angle(p):
    """A constraint built of arctan2, exp and division (exercises the automatic derivatives)."""
    d = p[:, 1] - p[:, 0]
    return np.arctan2(d[:, 1], d[:, 0]) * np.exp(-(d[:, 2] ** 2)) / (1.0 + p[:, 2, 0] ** 2)


def _unit_distance(p):
    return np.sqrt(np.sum((p[:, 0] - p[:, 1]) ** 2, axis=-1)) - 1.0


def _unit_distance_jacobian(p):
    d = p[:, 0] - p[:, 1]
    u = d / np.sqrt(np.sum(d * d, axis=-1))[:, None]
    return np.stack([u, -u], axis=1)[:, None]  # (m, 1, 2, 3)


FACTORIES = {
    "DistanceSquared": lambda rng, x: pt.DistanceSquared(PAIRS, k=_signed(rng, 4)),
    "Distance": lambda rng, x: pt.Distance(PAIRS, k=_signed(rng, 4)),
    "PowerLaw": lambda rng, x: pt.PowerLaw(PAIRS, rng.uniform(-2.0, 3.0, 4), k=_signed(rng, 4)),
    "AllPairsPowerLaw": lambda rng, x: pt.AllPairsPowerLaw(
        rng.uniform(-2.0, 3.0), _signed(rng, 1)[0], rng.uniform(0.5, 2.0, N)
    ),  # fmt: skip
    "ZeroLengthSpring": lambda rng, x: pt.ZeroLengthSpring(PAIRS, rng.uniform(1, 10, 4), rng.uniform(0, 2, 4)),
    "Spring": lambda rng, x: pt.Spring(
        PAIRS,
        rng.uniform(1, 10, 4),
        rng.uniform(0.1, 2, 4),
        rest_length=np.linalg.norm(x[PAIRS[:, 0]] - x[PAIRS[:, 1]], axis=1) * rng.uniform(0.5, 1.5, 4),
    ),
    "BendSpring": lambda rng, x: pt.BendSpring(TRIPLES, rng.uniform(0.5, 5.0, 3)),
    "BendSpring-rest-angles": lambda rng, x: pt.BendSpring(TRIPLES, rng.uniform(0.5, 5.0, 3), rng.uniform(0.1, 3.0, 3)),
    "BendDamper": lambda rng, x: pt.BendDamper(TRIPLES, rng.uniform(0.1, 2.0, 3)),
    "Constraint": lambda rng, x: pt.Constraint([[0, 1, 2], [3, 4, 5]], _area, rng.uniform(1, 10), rng.uniform(0, 2)),
    "Constraint-angle": lambda rng, x: pt.Constraint([[0, 1, 2], [5, 3, 4]], _angle, 3.0, 0.5),
    "Constraint-jacobian": lambda rng, x: pt.Constraint(
        PAIRS, _unit_distance, 4.0, 0.7, jacobian=_unit_distance_jacobian
    ),
    "Gravity": lambda rng, x: pt.Gravity(rng.normal(size=3)),
    "Drag": lambda rng, x: pt.Drag(rng.uniform(0, 2, N)),
    "Plane": lambda rng, x: pt.Plane([0.5, 0.5, 0.5], rng.normal(size=3), rng.uniform(1, 100), rng.uniform(0, 2)),
    "Sphere": lambda rng, x: pt.Sphere([0.5, 0.5, 0.5], 0.5, rng.uniform(1, 100), rng.uniform(0, 2)),
}


def _configurations(name, count=20):
    rng = np.random.default_rng(abs(hash(name)) % 2**32)
    for _ in range(count):
        x = spread_points(rng, N)
        v = rng.normal(size=(N, 3))
        s = pt.ParticleSystem(x, v, masses=rng.uniform(0.5, 2.0, N))
        s.add(FACTORIES[name](rng, x))
        yield s


@pytest.mark.parametrize("name", FACTORIES)
def test_forces_are_minus_gradient_of_energy(name):
    for s in _configurations(name):
        term = s.terms[0]
        f_rest = s.forces(v=np.zeros_like(s.v))
        if term.has_potential:
            grad = gradient(lambda y: s.potential_energy(y, s.v), s.x.copy(), H)
            assert relative_error(f_rest, -grad) <= TOL
        else:  # dissipative: no force at rest
            assert np.abs(f_rest).max() == 0.0


@pytest.mark.parametrize("name", FACTORIES)
def test_jacobians_are_differences_of_forces(name):
    for s in _configurations(name):
        x, v = s.x.copy(), s.v.copy()
        K, D = s.jacobians()
        assert K.shape == D.shape == (3 * N, 3 * N)
        K_fd = jacobian(lambda y: s.forces(y, v), x, H)
        D_fd = jacobian(lambda w: s.forces(x, w), v, H_V)
        assert relative_error(K.toarray(), K_fd) <= TOL
        assert relative_error(D.toarray(), D_fd) <= TOL


@pytest.mark.parametrize("name", FACTORIES)
def test_check_derivatives_agrees(name):
    for s in _configurations(name):
        report = pt.check_derivatives(s)
        assert report.ok, str(report)
        (row,) = report.rows
        assert row.dfdx <= TOL and row.dfdv <= TOL


@pytest.mark.parametrize("name", [n for n in FACTORIES if n != "Constraint-jacobian"])
def test_definite_jacobians_are_symmetric_negative_semidefinite(name):
    for s in _configurations(name, count=5):
        K, D = s.jacobians(definite=True)
        for A in (K.toarray(), D.toarray()):
            scale = max(np.abs(A).max(), 1e-300)
            assert np.abs(A - A.T).max() <= 1e-12 * scale
            assert np.linalg.eigvalsh(A).max() <= 1e-10 * scale


def test_definite_equals_exact_for_stretched_undamped_springs():
    rng = np.random.default_rng(3)
    x = spread_points(rng, N)
    lengths = np.linalg.norm(x[PAIRS[:, 0]] - x[PAIRS[:, 1]], axis=1)
    s = pt.ParticleSystem(x)
    s.add(pt.Spring(PAIRS, 5.0, rest_length=0.8 * lengths))
    exact, definite = s.jacobians()[0].toarray(), s.jacobians(definite=True)[0].toarray()
    assert relative_error(definite, exact) <= 1e-14


def test_compressed_spring_exact_block_is_indefinite_and_clamped_is_not():
    s = pt.ParticleSystem([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0]])
    s.add(pt.Spring([[0, 1]], 10.0, rest_length=1.0))
    exact = np.linalg.eigvalsh(s.jacobians()[0].toarray())
    clamped = np.linalg.eigvalsh(s.jacobians(definite=True)[0].toarray())
    # −ks [u uᵀ + (1 − L/l) P] with 1 − L/l = −1: transverse eigenvalue +2 ks (x2 for the pair)
    assert exact.max() == pytest.approx(2 * 10.0 * 1.0, rel=1e-12)
    assert clamped.max() <= 1e-12
    assert clamped.min() == pytest.approx(-2 * 10.0, rel=1e-12)
