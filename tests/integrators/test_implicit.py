"""Baraff–Witkin implicit Euler on stiff systems, and its linear solvers."""

from __future__ import annotations

import numpy as np
import pytest

import potentia as pt
from potentia.integrators.implicit import ImplicitEuler

G = 9.81


def hanging_chain(n_springs=100, stiffness=1e6, mass=1e-3, spacing=0.01):
    """A vertical chain, top end fixed, hanging straight down at rest length."""
    n = n_springs + 1
    x = np.zeros((n, 3))
    x[:, 2] = -spacing * np.arange(n)
    s = pt.ParticleSystem(x, masses=mass, fixed=[0])
    pairs = np.stack([np.arange(n - 1), np.arange(1, n)], axis=1)
    spring = s.add(pt.Spring(pairs, stiffness))
    s.add(pt.Gravity((0.0, 0.0, -G)))
    return s, spring


def test_stiff_chain_is_stable_dissipative_and_settles_to_force_balance():
    s, spring = hanging_chain()
    traj = pt.Simulator(s, 1e-2, integrator="implicit_euler").run(1000)
    assert np.all(np.isfinite(traj.positions))
    E = traj.total_energy
    assert np.all(np.diff(E) <= 1e-12 * np.abs(E).max()), "energy rose from one step to the next"
    T = spring.tension(s.x)  # T[i]: spring between nodes i and i+1
    weight = s.masses[1] * G
    balance = T[:-1] - T[1:]  # interior nodes 1 … n−2: tension above minus tension below
    assert np.abs(balance - weight).max() <= 0.01 * weight
    assert T[-1] == pytest.approx(weight, rel=0.01)  # the bottom node hangs from one spring
    assert s.kinetic_energy() <= 1e-9 * abs(E[0])


def _sheet(n=12):
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    x = np.stack([i.ravel() * 0.1, j.ravel() * 0.1, np.zeros(n * n)], axis=1)
    idx = np.arange(n * n).reshape(n, n)
    pairs = np.concatenate(
        [
            np.stack([idx[:-1].ravel(), idx[1:].ravel()], 1),
            np.stack([idx[:, :-1].ravel(), idx[:, 1:].ravel()], 1),
            np.stack([idx[:-1, :-1].ravel(), idx[1:, 1:].ravel()], 1),
        ]
    )
    rng = np.random.default_rng(0)
    s = pt.ParticleSystem(x + 0.01 * rng.normal(size=x.shape), rng.normal(size=x.shape), masses=0.01,
                          fixed=idx[0])  # fmt: skip
    s.add(pt.Spring(pairs, 100.0, 0.1, rest_length=0.1))
    s.add(pt.Gravity())
    return s


@pytest.mark.parametrize("build", [lambda: hanging_chain(20)[0], _sheet])
def test_linear_solvers_agree(build):
    results = {}
    for solver in ("banded", "direct", "cg"):
        s = build()
        integrator = ImplicitEuler(solver=solver, rtol=1e-12)
        pt.Simulator(s, 1e-2, integrator=integrator).step(3)
        results[solver] = s.x.copy()
        assert integrator.last_solver in (solver, "direct")
    for solver in ("banded", "cg"):
        np.testing.assert_allclose(results[solver], results["direct"], rtol=0, atol=1e-9)


def test_auto_solver_picks_strands_for_chains_banded_for_small_sheets_and_direct_for_wider_ones():
    for system, expected in (
        (hanging_chain(20)[0], "strands"),  # one strand (integrators/strands.py)
        (_sheet(20), "banded"),  # N b² = 1200 · 65² < BANDED_WORK_LIMIT
        (_sheet(60), "direct"),  # N b² = 10800 · 185² above it, and N <= DIRECT_LIMIT
    ):
        integrator = ImplicitEuler()
        pt.Simulator(system, 1e-2, integrator=integrator).step()
        assert integrator.last_solver == expected


def test_exact_and_clamped_jacobians_differ_only_for_compressed_springs():
    def step(definite, rest):
        s = pt.ParticleSystem([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]], [[0.0, 0.0, 0.0], [0.0, 1.0, 0.0]], fixed=[0])
        s.add(pt.Spring([[0, 1]], 100.0, rest_length=rest))
        pt.Simulator(s, 0.05, integrator="implicit_euler", definite=definite).step()
        return s.x[1].copy()

    np.testing.assert_array_equal(step(True, 0.8), step(False, 0.8))  # stretched: identical blocks
    compressed = step(True, 1.2), step(False, 1.2)
    assert np.all(np.isfinite(compressed))
    assert np.abs(compressed[0] - compressed[1]).max() > 1e-6
