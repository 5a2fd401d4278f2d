"""Simulator and Trajectory: fixed particles, records, non-finite states."""

from __future__ import annotations

import numpy as np
import pytest

import potentia as pt


def cloth(n=5):
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    x = np.stack([i.ravel() * 0.1, np.zeros(n * n), -j.ravel() * 0.1], axis=1)
    idx = np.arange(n * n).reshape(n, n)
    pairs = np.concatenate(
        [
            np.stack([idx[:-1].ravel(), idx[1:].ravel()], 1),
            np.stack([idx[:, :-1].ravel(), idx[:, 1:].ravel()], 1),
        ]
    )
    rng = np.random.default_rng(1)
    s = pt.ParticleSystem(x, rng.normal(size=x.shape), masses=0.01, fixed=[0, n * (n - 1)])
    s.add(pt.Spring(pairs, 50.0, 0.05))
    s.add(pt.BendSpring(np.stack([idx[:, :-2].ravel(), idx[:, 1:-1].ravel(), idx[:, 2:].ravel()], 1), 0.01))
    s.add(pt.Gravity())
    s.add(pt.Drag(0.001))
    s.add(pt.Plane([0, 0, -0.3], [0, 0, 1], 1e3, 1.0))
    return s


@pytest.mark.parametrize("integrator", list(pt.INTEGRATORS))
def test_fixed_particles_never_move(integrator):
    s = cloth()
    x0 = s.x.copy()
    assert np.all(s.v[s.fixed] == 0.0)  # a fixed particle's velocity is zero by definition
    traj = pt.Simulator(s, 1e-3, integrator=integrator).run(100, record_every=10)
    assert np.array_equal(traj.positions[:, s.fixed], np.broadcast_to(x0[s.fixed], (11, 2, 3)))
    assert np.all(traj.velocities[:, s.fixed] == 0.0)
    assert np.abs(traj.positions[-1, ~s.fixed] - x0[~s.fixed]).max() > 1e-4  # the others do move


def test_trajectory_records_the_initial_state_and_every_kth_step():
    s = cloth()
    x0 = s.x.copy()
    sim = pt.Simulator(s, 2e-3, integrator="symplectic_euler")
    traj = sim.run(25, record_every=10)
    assert len(traj) == 4 and traj.positions.shape == (4, s.n, 3)
    assert traj.steps.tolist() == [0, 10, 20, 25]  # the final state is always recorded
    np.testing.assert_allclose(traj.times, [0.0, 0.02, 0.04, 0.05], rtol=1e-15)
    assert np.array_equal(traj.positions[0], x0)
    assert np.array_equal(traj.positions[-1], s.x)
    assert sim.step_count == 25
    assert traj.kinetic_energy[1] == pytest.approx(0.5 * np.sum(s.masses[:, None] * traj.velocities[1] ** 2), rel=1e-14)


def test_step_and_run_continue_the_same_simulation_bit_for_bit():
    a, b = cloth(), cloth()
    sim_a = pt.Simulator(a, 1e-3, integrator="implicit_euler")
    sim_a.run(20)
    sim_b = pt.Simulator(b, 1e-3, integrator="implicit_euler")
    sim_b.step(7)
    sim_b.step(13)
    assert np.array_equal(a.x, b.x) and np.array_equal(a.v, b.v)


def test_blow_up_raises_simulation_error_naming_the_step_and_keeps_the_last_finite_state():
    s = pt.ParticleSystem([[0.0, 0.0, 0.0], [1.5, 0.0, 0.0]])
    s.add(pt.Spring([[0, 1]], 1e4, rest_length=1.0))
    sim = pt.Simulator(s, 0.5, integrator="explicit_euler")
    with pytest.raises(
        pt.SimulationError, match=r"step \d+ \(t = .*\) made the state non-finite.*smaller dt.*implicit_euler"
    ) as err:
        sim.step(2000)
    assert err.value.step == sim.step_count + 1
    assert np.all(np.isfinite(s.x)) and np.all(np.isfinite(s.v))


def test_state_assignment_validates_and_keeps_the_flat_view():
    s = cloth()
    p = s.x.reshape(-1)
    assert np.shares_memory(p, s.x)
    s.x = s.x + 1.0
    assert np.shares_memory(p, s.x)
    with pytest.raises(ValueError, match=r"x must have shape \(25, 3\)"):
        s.x = np.zeros((3, 3))
    s.v = np.ones((s.n, 3))
    assert np.all(s.v[s.fixed] == 0.0)
