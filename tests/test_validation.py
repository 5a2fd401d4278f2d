"""Bad input is refused at construction with a ValueError saying what and where."""

from __future__ import annotations

import numpy as np
import pytest

import potentia as pt

X = np.arange(12, dtype=float).reshape(4, 3)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"positions": np.zeros((4, 2))}, r"positions must have shape \(n, 3\), got \(4, 2\)"),
        ({"positions": [[0, 0, np.nan]]}, r"positions\[\[0, 2\]\] = nan is not finite"),
        ({"positions": np.zeros((0, 3))}, "at least one particle"),
        ({"positions": "abc"}, "positions must be an array of numbers"),
        ({"velocities": np.zeros((3, 3))}, r"velocities must have shape \(4, 3\), got \(3, 3\)"),
        ({"velocities": np.full((4, 3), np.inf)}, "velocities.*is not finite"),
        ({"masses": [1.0, -2.0, 1.0, 1.0]}, r"masses\[1\] = -2 must be >= 0"),
        ({"masses": [1.0, 1.0, np.nan, 1.0]}, r"masses\[2\] = nan is not finite"),
        ({"masses": [1.0, 1.0]}, r"masses must be a scalar or have shape \(4,\), got \(2,\)"),
        ({"masses": [1.0, 0.0, 1.0, 1.0]}, r"masses\[1\] = 0 must be > 0 for a particle that is not fixed"),
        ({"fixed": [True, False]}, r"fixed as a mask must have shape \(4,\)"),
        ({"fixed": [0, 7]}, r"fixed\[1\] = 7 is out of range for a system of 4 particles"),
        ({"fixed": [0.5]}, "fixed must be None, a bool mask"),
    ],
)
def test_particle_system_refuses(kwargs, message):
    args = {"positions": X} | kwargs
    with pytest.raises(ValueError, match=message):
        pt.ParticleSystem(**args)


def test_zero_mass_is_allowed_for_a_fixed_particle():
    s = pt.ParticleSystem(X, masses=[0.0, 1.0, 1.0, 1.0], fixed=[0])
    assert s.fixed.tolist() == [True, False, False, False]


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda: pt.Spring([[0, 0]], 1.0), r"Spring: pairs\[0\] = \[0, 0\] names particle 0 twice"),
        (lambda: pt.Spring([[0, 1, 2]], 1.0), r"Spring: pairs must have shape \(m, 2\), got \(1, 3\)"),
        (lambda: pt.Spring([[0.5, 1]], 1.0), "Spring: pairs must be an integer array"),
        (lambda: pt.Spring([[0, 1], [1, 2]], [1.0, -1.0]), r"Spring: stiffness\[1\] = -1 must be >= 0"),
        (lambda: pt.Spring([[0, 1]], np.inf), "Spring: stiffness = inf is not finite"),
        (lambda: pt.Spring([[0, 1]], 1.0, damping=-0.1), "Spring: damping = -0.1 must be >= 0"),
        (lambda: pt.Spring([[0, 1]], 1.0, rest_length=-1.0), "Spring: rest_length = -1 must be >= 0"),
        (lambda: pt.Spring([[0, 1]], [1.0, 2.0]), r"Spring: stiffness must be a scalar or have shape \(1,\)"),
        (lambda: pt.ZeroLengthSpring([[1, 1]], 1.0), "names particle 1 twice"),
        (lambda: pt.ZeroLengthSpring([[0, 1]], -1.0), "ZeroLengthSpring: stiffness = -1 must be >= 0"),
        (lambda: pt.PowerLaw([[0, 1]], np.nan), "PowerLaw: exponent = nan is not finite"),
        (lambda: pt.Distance([[2, 2]], 1.0), "Distance: pairs"),
        (lambda: pt.DistanceSquared([[0, 1]], np.inf), "DistanceSquared: k = inf is not finite"),
        (
            lambda: pt.BendSpring([[0, 1, 0]], 1.0),
            r"BendSpring: triples\[0\] = \[0, 1, 0\] names particle 0 twice",
        ),
        (lambda: pt.BendSpring([[0, 1, 2]], -3.0), "BendSpring: stiffness = -3 must be >= 0"),
        (lambda: pt.Constraint([[0, 1]], lambda p: p, -1.0), "Constraint: stiffness = -1 must be >= 0"),
        (lambda: pt.Gravity([0.0, 9.81]), r"Gravity: acceleration must have shape \(3,\)"),
        (lambda: pt.Plane([0, 0, 0], [0, 0, 0], 1.0), "Plane: normal must be non-zero"),
        (lambda: pt.Plane([0, 0, 0], [0, 0, 1], -1.0), "Plane: stiffness = -1 must be >= 0"),
        (lambda: pt.Sphere([0, 0, 0], 0.0, 1.0), "Sphere: radius = 0 must be > 0"),
        (lambda: pt.Sphere([0, 0, 0], 1.0, 1.0, damping=-2.0), "Sphere: damping = -2 must be >= 0"),
    ],
)
def test_terms_refuse(make, message):
    with pytest.raises(ValueError, match=message):
        make()


@pytest.mark.parametrize(
    "term, message",
    [
        (pt.Spring([[0, 4]], 1.0), r"Spring: pairs\[0, 1\] = 4 is out of range for a system of 4 particles"),
        (pt.BendSpring([[0, 1, -1]], 1.0), r"BendSpring: triples\[0, 2\] = -1 is out of range"),
        (pt.Drag([1.0, 2.0]), r"Drag: coefficient must be a scalar or have shape \(4,\)"),
        (pt.Drag(-1.0), "Drag: coefficient = -1 must be >= 0"),
    ],
)
def test_add_refuses_terms_that_do_not_fit_the_system(term, message):
    s = pt.ParticleSystem(X)
    with pytest.raises(ValueError, match=message):
        s.add(term)
    assert s.terms == []


def test_add_refuses_a_non_term():
    with pytest.raises(ValueError, match="expects a potentia.Term, got dict"):
        pt.ParticleSystem(X).add({})


@pytest.mark.parametrize(
    "dt, message",
    [(0.0, "dt = 0 must be > 0"), (-1e-3, "dt = -0.001 must be > 0"), (np.inf, "dt = inf is not finite")],
)
def test_simulator_refuses_bad_dt(dt, message):
    with pytest.raises(ValueError, match=message):
        pt.Simulator(pt.ParticleSystem(X), dt)


def test_simulator_refuses_unknown_integrator_and_lists_the_valid_ones():
    with pytest.raises(ValueError, match="unknown integrator 'leapfrog'; valid integrators: explicit_euler, "
                       "symplectic_euler, verlet, rk4, implicit_euler"):  # fmt: skip
        pt.Simulator(pt.ParticleSystem(X), 0.01, integrator="leapfrog")


def test_simulator_refuses_bad_options_and_counts():
    s = pt.ParticleSystem(X)
    with pytest.raises(
        ValueError, match="unknown solver 'qr'; valid solvers: auto, strands, general, banded, direct, cg"
    ):
        pt.Simulator(s, 0.01, solver="qr")
    with pytest.raises(ValueError, match=r"integrator 'rk4' does not accept the options \['definite'\]"):
        pt.Simulator(s, 0.01, integrator="rk4", definite=True)
    sim = pt.Simulator(s, 0.01)
    with pytest.raises(ValueError, match="steps must be an integer >= 0, got -1"):
        sim.run(-1)
    with pytest.raises(ValueError, match="record_every must be an integer >= 1, got 0"):
        sim.run(10, record_every=0)
