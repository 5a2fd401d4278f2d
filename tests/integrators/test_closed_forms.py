"""Integrators against closed-form solutions (NOTES.md, "Validation problems")."""

from __future__ import annotations

import numpy as np
import pytest

import potentia as pt

M1, M2, K, L = 1.0, 3.0, 10.0, 1.0
MU = M1 * M2 / (M1 + M2)
OMEGA = np.sqrt(K / MU)
PERIOD = 2 * np.pi / OMEGA


def oscillator(damping=0.0, stretch=0.1):
    s = pt.ParticleSystem([[0.0, 0.0, 0.0], [L + stretch, 0.0, 0.0]], masses=[M1, M2])
    s.add(pt.Spring([[0, 1]], K, damping, rest_length=L))
    return s


def upward_zero_crossings(t, y):
    i = np.flatnonzero((y[:-1] < 0) & (y[1:] >= 0))
    return t[i] - y[i] * (t[i + 1] - t[i]) / (y[i + 1] - y[i])


def test_two_body_oscillator_period_with_verlet():
    """T = 2π √(μ/k) within 0.1% at dt = T/1000."""
    sim = pt.Simulator(oscillator(), PERIOD / 1000, integrator="verlet")
    traj = sim.run(10_000)
    stretch = traj.positions[:, 1, 0] - traj.positions[:, 0, 0] - L
    periods = np.diff(upward_zero_crossings(traj.times, stretch))
    assert len(periods) >= 8
    assert periods.mean() == pytest.approx(PERIOD, rel=1e-3)


def test_damped_oscillator_decays_at_the_analytic_rate():
    """Amplitude ∝ exp(−ζ ω t), ζ = c / (2 √(k μ)), within 1%."""
    zeta = 0.05
    c = zeta * 2 * np.sqrt(K * MU)
    sim = pt.Simulator(oscillator(damping=c), PERIOD / 1000, integrator="rk4")
    traj = sim.run(8_000)
    y = traj.positions[:, 1, 0] - traj.positions[:, 0, 0] - L
    i = np.flatnonzero((y[1:-1] > y[:-2]) & (y[1:-1] >= y[2:])) + 1  # local maxima
    # parabolic refinement of each peak
    a, b, cc = y[i - 1], y[i], y[i + 1]
    shift = 0.5 * (a - cc) / (a - 2 * b + cc)
    peaks = b - 0.25 * (a - cc) * shift
    times = traj.times[i] + shift * sim.dt
    rate = -np.polyfit(times, np.log(peaks), 1)[0]
    assert len(peaks) >= 6
    assert rate == pytest.approx(zeta * OMEGA, rel=1e-2)


def kepler(e=0.1, a=1.0, G=1.0, m1=1.0, m2=1e-3):
    """Two bodies at periapsis in the centre-of-mass frame."""
    M = m1 + m2
    r = a * (1 - e)
    speed = np.sqrt(G * M * (1 + e) / r)  # relative speed at periapsis
    x = np.array([[-m2 / M * r, 0, 0], [m1 / M * r, 0, 0]])
    v = np.array([[0, -m2 / M * speed, 0], [0, m1 / M * speed, 0]])
    s = pt.ParticleSystem(x, v, masses=[m1, m2])
    s.add(pt.PowerLaw([[0, 1]], exponent=-1, k=-G * m1 * m2))
    return s, 2 * np.pi * np.sqrt(a**3 / (G * M))


def angular_momentum(traj, masses):
    return np.einsum("i,fij->fj", masses, np.cross(traj.positions, traj.velocities))


def test_kepler_orbit_with_verlet_conserves_energy_and_angular_momentum():
    s, T = kepler()
    traj = pt.Simulator(s, T / 5000, integrator="verlet").run(50_000, record_every=10)
    rel = traj.positions[:, 1] - traj.positions[:, 0]
    angle = np.unwrap(np.arctan2(rel[:, 1], rel[:, 0]))
    turns = np.interp(2 * np.pi * np.arange(1, 10), angle, traj.times)
    assert np.diff(turns).mean() == pytest.approx(T, rel=1e-3)  # Kepler's third law
    E = traj.total_energy
    assert np.abs(E - E[0]).max() / abs(E[0]) < 1e-5
    Lz = angular_momentum(traj, s.masses)
    assert np.abs(Lz - Lz[0]).max() / np.linalg.norm(Lz[0]) < 1e-9


def test_explicit_euler_gains_energy_on_the_kepler_orbit():
    """The known behaviour: forward Euler spirals outwards."""
    s, T = kepler()
    traj = pt.Simulator(s, T / 5000, integrator="explicit_euler").run(10_000, record_every=100)
    E = traj.total_energy
    assert E[-1] > E[0] + 1e-3 * abs(E[0])
    assert np.all(np.diff(E) > 0)


@pytest.mark.parametrize("name, order", [("symplectic_euler", 1), ("verlet", 2)])
def test_symplectic_integrators_keep_oscillator_energy_bounded(name, order):
    dt = PERIOD / 50
    traj = pt.Simulator(oscillator(), dt, integrator=name).run(5_000)
    E = traj.total_energy
    error = np.abs(E - E[0]) / E[0]
    assert error.max() < (OMEGA * dt) ** order  # the modified-energy offset, O(h^order)
    # bounded and oscillating: the last periods are no worse than the first ones
    assert error[-500:].max() < 1.5 * error[:500].max()


def test_rk4_drifts_slowly_and_explicit_euler_gains_on_the_oscillator():
    dt = PERIOD / 50
    E_rk4 = pt.Simulator(oscillator(), dt, integrator="rk4").run(5_000).total_energy
    drift = (E_rk4[-1] - E_rk4[0]) / E_rk4[0]
    assert -1e-3 < drift < 0  # slow, dissipative drift
    E_fe = pt.Simulator(oscillator(), dt, integrator="explicit_euler").run(200).total_energy
    assert np.all(np.diff(E_fe) > 0)


def test_implicit_euler_loses_energy_monotonically_and_is_stable_at_any_step():
    for dt in (PERIOD / 50, PERIOD, 100 * PERIOD):
        E = pt.Simulator(oscillator(), dt, integrator="implicit_euler").run(200).total_energy
        assert np.all(np.diff(E) <= 1e-14 * E[0])
        assert E[-1] < E[0]
