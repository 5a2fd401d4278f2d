"""Internal forces: no net force, no net torque; the bend spring's closed forms (note §6)."""

from __future__ import annotations

import numpy as np
import pytest
from finite_differences import spread_points

import potentia as pt

rng = np.random.default_rng(11)
N = 8
PAIRS = np.array([[0, 1], [1, 2], [2, 3], [4, 5], [6, 7], [0, 7], [3, 5]])
TRIPLES = np.array([[0, 1, 2], [1, 2, 3], [4, 5, 6], [5, 6, 7]])

INTERNAL = {
    "DistanceSquared": lambda: pt.DistanceSquared(PAIRS, k=rng.uniform(-2, 2, len(PAIRS))),
    "Distance": lambda: pt.Distance(PAIRS, k=rng.uniform(-2, 2, len(PAIRS))),
    "PowerLaw": lambda: pt.PowerLaw(PAIRS, rng.uniform(-2, 3, len(PAIRS)), k=rng.uniform(-2, 2, len(PAIRS))),
    # Its damper −kd (v_k − v_l) is not central, so it is checked separately below.
    "ZeroLengthSpring": lambda: pt.ZeroLengthSpring(PAIRS, 5.0, 0.0),
    "Spring": lambda: pt.Spring(PAIRS, 5.0, 0.5, rest_length=rng.uniform(0.2, 1.0, len(PAIRS))),
    "BendSpring": lambda: pt.BendSpring(TRIPLES, rng.uniform(0.5, 3.0, len(TRIPLES))),
    "BendSpring-rest-angles": lambda: pt.BendSpring(TRIPLES, 2.0, rng.uniform(0.1, 3.0, len(TRIPLES))),
    "AllPairsPowerLaw": lambda: pt.AllPairsPowerLaw(rng.uniform(-2, 3), -1.5, rng.uniform(0.5, 2.0, N)),
}


@pytest.mark.parametrize("name", INTERNAL)
def test_internal_forces_have_no_net_force_or_torque(name):
    for _ in range(10):
        x = spread_points(rng, N) * 3.0 + rng.normal(size=3) * 5.0  # away from the origin
        s = pt.ParticleSystem(x, rng.normal(size=(N, 3)))
        s.add(INTERNAL[name]())
        f = s.forces()
        net = f.sum(axis=0)
        torque = np.cross(x, f).sum(axis=0)
        assert np.abs(net).max() <= 1e-12 * np.abs(f).sum()
        scale = np.sum(np.linalg.norm(x, axis=1) * np.linalg.norm(f, axis=1))
        assert np.abs(torque).max() <= 1e-12 * scale


def test_bend_spring_matches_the_notes_closed_forms():
    for _ in range(20):
        p = spread_points(rng, 3)
        k = rng.uniform(0.1, 10.0)
        s = pt.ParticleSystem(p)
        s.add(pt.BendSpring([[0, 1, 2]], k))
        f = s.forces()
        a, b = p[1] - p[0], p[2] - p[1]
        ah, bh = a / np.linalg.norm(a), b / np.linalg.norm(b)
        c = ah @ bh
        f0 = -k / (2 * np.linalg.norm(a)) * (bh - c * ah)
        f2 = k / (2 * np.linalg.norm(b)) * (ah - c * bh)
        scale = np.abs(f).max()
        assert np.abs(f[0] - f0).max() <= 1e-12 * scale
        assert np.abs(f[2] - f2).max() <= 1e-12 * scale
        assert np.abs(f[1] - (-f0 - f2)).max() <= 1e-12 * scale
        assert s.potential_energy() == pytest.approx(k / 2 * (1 - c), rel=1e-12)


def test_bend_spring_small_angle_stiffness_is_k_over_two():
    """U = k/2 (1 − cos θ) ≈ k θ²/4 (NOTES.md)."""
    k, theta = 3.0, 1e-3
    p = [[-1.0, 0.0, 0.0], [0.0, 0.0, 0.0], [np.cos(theta), np.sin(theta), 0.0]]
    s = pt.ParticleSystem(p)
    s.add(pt.BendSpring([[0, 1, 2]], k))
    assert s.potential_energy() == pytest.approx(k * theta**2 / 4, rel=1e-6)


def test_spring_force_matches_the_notes_formula():
    """f_i = −(δ_ki − δ_li) u (ks (|d| − L) + kd uᵀ(v_k − v_l)) (note §5)."""
    x, v = rng.normal(size=(2, 3)), rng.normal(size=(2, 3))
    ks, kd, L = 7.0, 0.3, 0.4
    s = pt.ParticleSystem(x, v)
    s.add(pt.Spring([[0, 1]], ks, kd, rest_length=L))
    d = x[0] - x[1]
    u = d / np.linalg.norm(d)
    fk = -u * (ks * (np.linalg.norm(d) - L) + kd * u @ (v[0] - v[1]))
    np.testing.assert_allclose(s.forces(), [fk, -fk], rtol=1e-13, atol=1e-14 * np.abs(fk).max())


def test_zero_length_spring_damper_torque_is_the_notes_formula():
    """The note's §5 damper −kd (v_k − v_l) acts along Δv, not along d: its torque
    on the pair is d × f_k = −kd d × Δv (and the net force is still zero)."""
    x, v = rng.normal(size=(2, 3)), rng.normal(size=(2, 3))
    s = pt.ParticleSystem(x, v)
    s.add(pt.ZeroLengthSpring([[0, 1]], 5.0, 0.5))
    f = s.forces()
    d, dv = x[0] - x[1], v[0] - v[1]
    np.testing.assert_allclose(np.cross(x, f).sum(axis=0), -0.5 * np.cross(d, dv), rtol=1e-12, atol=1e-13)
    assert np.abs(f.sum(axis=0)).max() <= 1e-14 * np.abs(f).max()


def test_all_pairs_power_law_equals_power_law_on_every_pair():
    """Each pair once, in any schedule of blocks: the same forces as the explicit pair list."""
    for n in (1, 2, 3, 17, 64):
        x = rng.normal(size=(n, 3))
        w = rng.uniform(0.5, 2.0, n)
        a, b = pt.ParticleSystem(x), pt.ParticleSystem(x)
        a.add(pt.AllPairsPowerLaw(-1.0, -0.7, w))
        i, j = np.triu_indices(n, k=1)
        b.add(pt.PowerLaw(np.stack([i, j], 1), -1.0, -0.7 * w[i] * w[j]))
        fa, fb = a.forces(), b.forces()
        assert np.abs(fa - fb).max() <= 1e-13 * max(np.abs(fb).max(), 1e-300)
        assert a.potential_energy() == pytest.approx(b.potential_energy(), rel=1e-13, abs=1e-300)
        assert np.array_equal(a.jacobians()[0].toarray(), b.jacobians()[0].toarray())


def test_bend_spring_with_rest_angle_is_one_minus_cosine_of_the_angle_error():
    """U = k/2 (1 − cos(θ − θ0)) for θ and θ0 across (0, π)."""
    for _ in range(20):
        k, theta0, theta = rng.uniform(0.1, 5.0), rng.uniform(0.05, 3.1), rng.uniform(0.05, 3.1)
        p = [[-1.0, 0.0, 0.0], [0.0, 0.0, 0.0], [np.cos(theta), np.sin(theta), 0.0]]
        s = pt.ParticleSystem(p)
        s.add(pt.BendSpring([[0, 1, 2]], k, theta0))
        assert s.potential_energy() == pytest.approx(k / 2 * (1 - np.cos(theta - theta0)), rel=1e-12, abs=1e-15)


def test_bend_spring_at_rest_holds_a_curved_chain_still():
    """The rest shape is an equilibrium and its definite Jacobian is the exact one there."""
    t = np.linspace(0.0, 3.0, 12)
    x = np.stack([np.cos(2 * t), np.sin(2 * t), 0.3 * t], axis=1)  # a helix
    triples = np.stack([np.arange(10), np.arange(1, 11), np.arange(2, 12)], axis=1)
    s = pt.ParticleSystem(x)
    bend = s.add(pt.BendSpring.at_rest(triples, 2.0, x))
    assert np.all(bend.rest_angles > 0.1)
    assert np.abs(s.forces()).max() <= 1e-14
    assert s.potential_energy() <= 1e-14
    exact, definite = (A.toarray() for A in (s.jacobians()[0], s.jacobians(definite=True)[0]))
    assert np.abs(definite - exact).max() <= 1e-9 * np.abs(exact).max()
    # and it pulls a displaced point back: the work of the force along a small push is negative
    push = np.zeros_like(x)
    push[5] = [0.0, 0.0, 1e-3]
    assert np.sum(s.forces(x + push) * push) < 0


def test_bend_spring_refuses_rest_angles_outside_zero_to_pi():
    with pytest.raises(ValueError, match=r"rest_angles\[1\] = 3.5 must be in \[0, π\]"):
        pt.BendSpring([[0, 1, 2], [1, 2, 3]], 1.0, [0.5, 3.5])
    with pytest.raises(ValueError, match=r"rest_angles\[0\] = -0.1 must be >= 0"):
        pt.BendSpring([[0, 1, 2]], 1.0, [-0.1])
