"""Driven particles (``ParticleSystem.drive``): prescribed motion under every integrator."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import potentia as pt
from potentia.scenes import generators

INTEGRATORS = ["explicit_euler", "symplectic_euler", "verlet", "rk4", "implicit_euler"]


def shaken(t, amplitude=0.05, omega=6.0):
    """One end of a rope shaken up and down: positions (1, 3) and velocities (1, 3) at time t."""
    s = np.sin(omega * t)
    return np.array([[0.0, 0.0, amplitude * s]]), np.array([[0.0, 0.0, amplitude * omega * np.cos(omega * t)]])


def rope(fixed="start", **kw):
    s = generators.rope(points=12, fixed=fixed, stiffness=200.0, damping=0.01, **kw).system()
    s.add(pt.Gravity())
    return s


@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_a_driven_particle_follows_its_motion_exactly_under_every_integrator(integrator):
    s = rope(fixed="start")
    last = s.n - 1
    s.drive([last], lambda t: (shaken(t)[0] + [1.0, 0.0, 0.0], shaken(t)[1]))
    sim = pt.Simulator(s, 1e-3, integrator)
    for _ in range(50):
        sim.step()
        x, v = shaken(sim.time)
        assert np.array_equal(s.x[last], x[0] + [1.0, 0.0, 0.0]) and np.array_equal(s.v[last], v[0])
    assert np.abs(s.x[last - 1, 2]) > 1e-6  # its neighbour is pulled along
    assert np.array_equal(s.x[0], [0.0, 0.0, 0.0])  # the fixed end stays


def backward_euler_reference(s, h, t1, driven, vd):
    """(M − hD − h²K) Δv = h (f + h K v0) solved densely with the driven Δv_d given: the scheme, written out."""
    N = 3 * s.n
    f = s.forces().ravel()
    K, D = (A.toarray() for A in s.jacobians(definite=True))
    A = np.diag(np.repeat(s.masses, 3)) - h * D - h * h * K
    b = h * (f + h * K @ s.v.ravel())
    dv = np.zeros(N)
    d = np.repeat(s.fixed, 3)
    dv[np.repeat(driven, 3)] = (vd - s.v[driven]).ravel()
    free = ~d
    dv[free] = np.linalg.solve(A[np.ix_(free, free)], b[free] - A[np.ix_(free, d)] @ dv[d])
    return dv.reshape(-1, 3)


@pytest.mark.parametrize("solver", ["strands", "general"])
def test_implicit_euler_moves_the_prescribed_change_to_the_right_hand_side(solver):
    """One step against a dense solve of the same linear system with the driven Δv_d eliminated."""
    s = rope(fixed="start")
    s.v = np.random.default_rng(0).normal(size=(s.n, 3)) * 0.01
    last = np.array([s.n - 1])
    s.drive(last, lambda t: (np.array([[1.0, 0.0, 0.5 * t]]), np.array([[0.0, 0.3, 0.5]])))  # a sudden push
    h = 1e-2
    s.time = h  # the reference is evaluated where the integrator evaluates: the step's end
    dv = backward_euler_reference(s, h, h, last, np.array([[0.0, 0.3, 0.5]]))
    s.time = 0.0
    v0 = s.v.copy()
    sim = pt.Simulator(s, h, "implicit_euler", solver=solver)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sim.step()
    assert sim.integrator.last_solver == solver or solver == "general"
    assert np.abs(s.v - v0 - dv).max() <= 1e-10 * np.abs(dv).max()
    assert np.array_equal(s.v[last], [[0.0, 0.3, 0.5]])  # Δv_d is the prescribed change, not 0
    assert np.abs(s.v[-2] - v0[-2]).max() > 1e-3  # the neighbour feels it within the step


@pytest.mark.parametrize("solver", ["strands", "general"])
def test_a_fixed_particle_is_a_driven_one_that_stands_still(solver):
    runs = []
    for drive in (False, True):
        s = rope(fixed="start" if drive else "both")
        if drive:
            end = s.x[-1:].copy()
            s.drive([s.n - 1], lambda t, end=end: (end, np.zeros((1, 3))))
        sim = pt.Simulator(s, 1 / 240, "implicit_euler", solver=solver)
        sim.step(30)
        runs.append(s.x.copy())
    assert np.array_equal(runs[0], runs[1])


def test_rk4_keeps_fourth_order_with_a_driven_base():
    """Base excitation m ẍ = −k (x − y(t)), y = A sin ωt: from the particular solution's state it stays on it."""
    m, k, A, w = 1.0, 100.0, 0.1, 3.0
    X = A * k / (k - m * w * w)  # the steady response's amplitude (undamped)

    def error(dt, T=2.0):
        s = pt.ParticleSystem([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]], [[0.0, 0.0, 0.0], [0.0, 0.0, X * w]], [1.0, m])
        s.add(pt.ZeroLengthSpring([[0, 1]], k))
        s.drive(
            [0], lambda t: (np.array([[0.0, 0.0, A * np.sin(w * t)]]), np.array([[0.0, 0.0, A * w * np.cos(w * t)]]))
        )
        sim = pt.Simulator(s, dt, "rk4")
        sim.step(round(T / dt))
        return abs(s.x[1, 2] - X * np.sin(w * sim.time))

    e1, e2 = error(0.01), error(0.005)
    assert e1 < 1e-6
    assert e1 / e2 > 12.0  # 16 for fourth order; a driven base sampled at the step's start would give 2-4


def test_bad_drives_are_refused_in_one_line():
    s = rope()
    with pytest.raises(ValueError, match=r"drive: indices.*12"):
        s.drive([12], lambda t: (np.zeros((1, 3)), np.zeros((1, 3))))
    with pytest.raises(ValueError, match=r"drive: particle 3 is listed twice"):
        s.drive([3, 3], lambda t: (np.zeros((2, 3)), np.zeros((2, 3))))
    with pytest.raises(ValueError, match=r"drive: motion\(0\) positions must have shape \(2, 3\)"):
        s.drive([3, 4], lambda t: (np.zeros((1, 3)), np.zeros((2, 3))))
    with pytest.raises(ValueError, match=r"drive: motion\(t\) must return \(positions, velocities\)"):
        s.drive([3], lambda t: np.zeros((1, 3)))
    with pytest.raises(ValueError, match=r"drive: motion must be a potentia.RigidMotion or a callable"):
        s.drive([3], 42)
    s.drive([3], lambda t: (np.zeros((1, 3)), np.zeros((1, 3))))
    with pytest.raises(ValueError, match=r"drive: particle 3 is already driven"):
        s.drive([2, 3], lambda t: (np.zeros((2, 3)), np.zeros((2, 3))))
