"""One threading policy (potentia._threads): set once per run, the caller's settings restored, nothing at import."""

from __future__ import annotations

import subprocess
import sys

import numba
import pytest

import potentia as pt
from potentia import _threads
from potentia.scenes import load_scene


@pytest.fixture
def limits(monkeypatch):
    """Counts the BLAS limits the policy applies."""
    seen = {"n": 0}
    controller = _threads._blas()
    real = type(controller).limit

    def limit(self, *args, **kwargs):
        seen["n"] += 1
        return real(self, *args, **kwargs)

    monkeypatch.setattr(type(controller), "limit", limit)
    return seen


def test_a_run_sets_the_policy_once_and_restores_the_callers_threads(limits):
    sim = pt.Simulator(load_scene("rope").system, 0.005)
    sim.run(12, record_every=4)
    assert limits["n"] == 1
    with sim.stepping():
        for _ in range(5):
            sim.step()
    assert limits["n"] == 2
    sim.step()  # alone: applies it itself
    assert limits["n"] == 3


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs two threads")
def test_small_systems_step_on_one_thread_and_the_callers_count_comes_back():
    rope = load_scene("rope").system  # 40 particles
    seen = []

    class Probe(pt.Term):
        def energy(self, x, v):
            return 0.0

        def add_forces(self, x, v, f):
            seen.append(numba.get_num_threads())

    rope.add(Probe())
    sim = pt.Simulator(rope, 0.005, "verlet")
    numba.set_num_threads(2)
    with sim.stepping():
        sim.step(2)
        assert numba.get_num_threads() == 1
    assert numba.get_num_threads() == 2
    assert set(seen) == {1}
    assert _threads.kernel_threads(_threads.PARALLEL_MIN_PARTICLES) == 2
    assert _threads.kernel_threads(10, least=5) == 2 and _threads.kernel_threads(10) == 1


def test_importing_potentia_makes_no_thread_pool_controller():
    code = "import potentia, potentia.simulator, potentia._threads as t; print(t._controller is None)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "True"
