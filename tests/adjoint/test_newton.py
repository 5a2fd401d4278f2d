"""Converged backward Euler: the residual it reaches, its order, its failures, and the linearised step kept."""

from __future__ import annotations

import numpy as np
import pytest
from problems import chain, cluster, hair

import potentia as pt


def _residual(system, x0, v0, dt):
    """‖M (v1 − v0) − h f(x1, v1, t1)‖ / (‖M v0‖ + h ‖f(x0, v0, t1)‖) over the free particles, independently."""
    free = ~system.fixed
    m = system.masses[:, None]
    R = m * (system.v - v0) - dt * system.forces()
    scale = np.linalg.norm((m * v0)[free]) + dt * np.linalg.norm(system.forces(x0, v0)[free])
    return np.linalg.norm(R[free]) / scale


@pytest.mark.parametrize(("build", "tol"), [(chain, 1e-10), (cluster, 1e-10), (hair, 1e-6)])
@pytest.mark.parametrize("solver", ["auto", "general"])
def test_every_step_is_converged_to_newton_tol(build, tol, solver):
    sim, _, _ = build(solver=solver)
    sim.integrator.newton_tol = tol
    s = sim.system
    for _ in range(10):
        x0, v0 = s.get_state()
        sim.step()
        assert _residual(s, x0, v0, sim.dt) <= tol
        assert sim.integrator.last_residual <= tol


def test_the_error_against_a_fine_step_falls_at_first_order():
    def end(dt, steps):
        sim, _, _ = chain()
        sim.dt = dt
        sim.step(steps)
        return sim.system.x.copy()

    T, dt = 0.32, 0.02
    reference = end(dt / 64, 64 * 16)
    errors = [np.abs(end(dt / 2**k, 16 * 2**k) - reference).max() for k in range(3)]
    ratios = [errors[k] / errors[k + 1] for k in range(2)]
    assert T == pytest.approx(16 * dt)
    assert all(1.7 < r < 2.3 for r in ratios), ratios


def test_without_newton_tol_the_step_is_the_linearised_one_bit_for_bit():
    out = []
    for integrator in ("implicit_euler", pt.ImplicitEuler(), pt.ImplicitEuler(newton_tol=None, max_newton=3)):
        for build in (chain, hair):
            sim, _, _ = build()
            sim = pt.Simulator(sim.system, sim.dt, integrator=integrator)
            sim.step(5)
            out.append(sim.system.x.tobytes() + sim.system.v.tobytes())
    assert out[0::2] == [out[0]] * 3 and out[1::2] == [out[1]] * 3


def test_a_step_that_does_not_converge_is_a_simulation_error_naming_it():
    sim, _, _ = chain()
    sim.dt = 0.2
    sim.integrator.max_newton = 1
    with pytest.raises(pt.SimulationError, match=r"step 1 .*max_newton = 1") as info:
        sim.step()
    assert info.value.step == 1 and "\n" not in str(info.value)
    assert sim.step_count == 0


@pytest.mark.parametrize(("kwargs", "message"), [({"newton_tol": 0.0}, "newton_tol"), ({"newton_tol": "x"}, "newton_tol"),
                                                 ({"max_newton": 0}, "max_newton"), ({"max_newton": 2.5}, "max_newton")])  # fmt: skip
def test_bad_newton_settings_are_refused_naming_them(kwargs, message):
    with pytest.raises(ValueError, match=message):
        pt.ImplicitEuler(**kwargs)
