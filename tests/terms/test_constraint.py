"""pt.Constraint: automatic derivatives are exact; user mistakes get clear errors."""

from __future__ import annotations

import numpy as np
import pytest
from finite_differences import relative_error, spread_points

import potentia as pt

rng = np.random.default_rng(5)


def test_distance_constraint_equals_the_closed_form_spring_to_rounding():
    """C = |p_k − p_l| − L through automatic derivatives reproduces Spring (note §5)."""
    x, v = spread_points(rng, 5), rng.normal(size=(5, 3))
    pairs = np.array([[0, 1], [1, 2], [3, 4], [4, 0]])
    L = rng.uniform(0.2, 1.0, 4)
    ks, kd = rng.uniform(1, 5, 4), rng.uniform(0.1, 1, 4)

    def stretch(p):
        return np.linalg.norm(p[:, 0] - p[:, 1], axis=-1) - L

    a, b = pt.ParticleSystem(x, v), pt.ParticleSystem(x, v)
    a.add(pt.Constraint(pairs, stretch, ks, kd))
    b.add(pt.Spring(pairs, ks, kd, rest_length=L))
    assert relative_error(a.forces(), b.forces()) <= 1e-13
    assert a.potential_energy() == pytest.approx(b.potential_energy(), rel=1e-13)
    for definite in (False, True):
        Ka, Da = a.jacobians(definite=definite)
        Kb, Db = b.jacobians(definite=definite)
        assert relative_error(Da.toarray(), Db.toarray()) <= 1e-13
        if not definite:  # Gauss–Newton (constraint) and clamping (spring) differ by design
            assert relative_error(Ka.toarray(), Kb.toarray()) <= 1e-13


def test_constraint_on_one_particle_and_several_rows():
    x = np.array([[0.3, -0.2, 1.4], [2.0, 0.1, 0.2]])

    def circle(p):  # keep p on the unit circle in the plane z = 0: two rows
        q = p[:, 0]
        return np.stack([np.sqrt(q[:, 0] ** 2 + q[:, 1] ** 2) - 1.0, q[:, 2]], axis=-1)

    s = pt.ParticleSystem(x, rng.normal(size=(2, 3)))
    s.add(pt.Constraint([[0], [1]], circle, 10.0, 0.5))
    assert pt.check_derivatives(s).ok


def test_unsupported_operation_is_reported_when_added():
    s = pt.ParticleSystem(rng.random((2, 3)))

    def uses_sort(p):
        return np.sort(p[:, 0], axis=-1)[:, :1]

    with pytest.raises(ValueError, match=r"cannot differentiate function.*np\.sort.*not supported"):
        s.add(pt.Constraint([[0, 1]], uses_sort, 1.0))


def test_wrong_user_jacobian_is_refused():
    s = pt.ParticleSystem(spread_points(rng, 2))

    def dist(p):
        return np.linalg.norm(p[:, 0] - p[:, 1], axis=-1) - 1.0

    def wrong(p):
        d = p[:, 0] - p[:, 1]
        return np.stack([d, d], axis=1)[:, None]  # sign of the second block wrong, not unit

    with pytest.raises(ValueError, match="jacobian.*does not match the derivative of function"):
        s.add(pt.Constraint([[0, 1]], dist, 1.0, jacobian=wrong))


@pytest.mark.parametrize(
    "function, message",
    [
        (lambda p: np.zeros((3, 1)), r"must return shape \(1, r\), got \(3, 1\)"),
        (lambda p: np.full((1, 1), np.nan), "not finite for instance 0"),
        (lambda p: p.undefined_attribute, "function\\(p\\) failed"),
    ],
)
def test_bad_constraint_functions_are_refused(function, message):
    s = pt.ParticleSystem(rng.random((2, 3)))
    with pytest.raises(ValueError, match=message):
        s.add(pt.Constraint([[0, 1]], function, 1.0))


def test_constraint_refuses_non_callables_and_bad_indices():
    with pytest.raises(ValueError, match="function must be callable"):
        pt.Constraint([[0, 1]], 3.0, 1.0)
    with pytest.raises(ValueError, match=r"indices must have shape \(m, k\)"):
        pt.Constraint([0, 1], lambda p: p, 1.0)
