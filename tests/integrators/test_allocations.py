"""Explicit integrators allocate nothing proportional to the scene once running, in Python or in compiled code.

Two measures, each shown to fail by the last tests, on terms whose compiled kernels allocate:

- tracemalloc's peak: the bytes of NumPy's arrays and of compiled code's arrays alive at once (Numba's
  runtime allocates through CPython's raw allocator, which tracemalloc traces, on every thread). It
  stays below 5 % of the state's bytes: no (n, 3) temporary is made.
- Numba's runtime statistics: the number of allocations compiled code makes, whatever their size and
  however briefly they live (many small arrays never raise the peak). Parallel kernels allocate a few
  small scheduling arrays per call; the count per step is the same for a larger system: no allocation
  per particle.
"""

from __future__ import annotations

import tracemalloc
from contextlib import contextmanager

import numpy as np
import pytest
from numba import njit
from numba.core.runtime import _nrt_python as nrt

import potentia as pt
from potentia.scenes import generators

#: Two cloth sizes, both above the simulator's threshold for every thread (the same kernels, the same threads).
SIDES = (100, 140)


def scene(side=SIDES[0]):
    st = generators.cloth(nx=side, ny=side, fixed="top-edge")
    s = st.system()
    for t in (pt.Gravity(), pt.Drag(0.01), pt.Plane([0, 0, -2.0], [0, 0, 1], 100.0, 0.1),
              pt.BendSpring(np.stack([np.arange(0, 38), np.arange(1, 39), np.arange(2, 40)], 1), 1e-3),
              pt.ZeroLengthSpring([[0, 45]], 1.0, 0.1), pt.Sphere([0.5, 0.5, -0.5], 0.2, 100.0, 0.1)):  # fmt: skip
        s.add(t)
    return s


@contextmanager
def allocations():
    """Measures a block: ``compiled``, the allocations made by compiled code; ``peak``, tracemalloc's peak bytes."""
    seen = {}
    enabled = nrt.memsys_stats_enabled()
    nrt.memsys_enable_stats()
    before = nrt.memsys_get_stats_alloc()
    tracemalloc.start()
    try:
        yield seen
    finally:
        _, seen["peak"] = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        seen["compiled"] = nrt.memsys_get_stats_alloc() - before
        if not enabled:
            nrt.memsys_disable_stats()


def steady_state(s, integrator, steps=20):
    sim = pt.Simulator(s, 1e-4, integrator=integrator)
    sim.step(3)  # warm-up: compilation and the integrator's buffers
    with sim.stepping(), allocations() as seen:
        sim.step(steps)
    return seen


def check(integrator, extra=()):
    """The two measures' failures for 20 steady-state steps of the two cloth sizes with the terms ``extra``."""
    systems, seen = [], []
    for side in SIDES:
        s = scene(side)
        for term in extra:
            s.add(term)
        systems.append(s)
        seen.append(steady_state(s, integrator))
    failures = []
    state_bytes = systems[0].x.nbytes  # 240 kB: one (n, 3) temporary exceeds the bound, a few Python objects do not
    if seen[0]["peak"] >= 0.05 * state_bytes:
        failures.append(f"{seen[0]['peak']} bytes allocated at once during 20 steps ({state_bytes=})")
    if seen[0]["compiled"] != seen[1]["compiled"]:
        failures.append(f"compiled code made {seen[0]['compiled']} and {seen[1]['compiled']} allocations during "
                        f"20 steps of {systems[0].n} and {systems[1].n} particles")  # fmt: skip
    return failures


@pytest.mark.parametrize("integrator", ["explicit_euler", "symplectic_euler", "verlet", "rk4"])
def test_steady_state_steps_allocate_nothing_proportional_to_the_system(integrator):
    assert check(integrator) == []


@njit(cache=True)
def _pull_with_a_work_array(x, f, k):
    work = np.empty_like(x)  # the (n, 3) temporary a kernel should not make on every call
    for i in range(x.shape[0]):
        for r in range(3):
            work[i, r] = -k * x[i, r]
    for i in range(x.shape[0]):
        for r in range(3):
            f[i, r] += work[i, r]


@njit(cache=True)
def _pull_with_an_array_per_particle(x, f, k):
    for i in range(x.shape[0]):
        pull = np.empty(3)  # a small array per particle: the peak stays small, the count grows with n
        for r in range(3):
            pull[r] = -k * x[i, r]
        for r in range(3):
            f[i, r] += pull[r]


class Pull(pt.Term):
    """A zero-length spring of every particle to the origin, its forces from one of the kernels above."""

    def __init__(self, k, kernel):
        self.k, self.kernel = k, kernel

    def energy(self, x, v):
        return 0.5 * self.k * float(np.sum(x * x))

    def add_forces(self, x, v, f):
        self.kernel(x, f, self.k)


def test_the_peak_sees_a_compiled_kernel_that_makes_a_temporary_on_every_step():
    (failure,) = check("verlet", [Pull(1e-3, _pull_with_a_work_array)])
    assert "bytes allocated at once" in failure


def test_the_count_sees_a_compiled_kernel_that_allocates_per_particle():
    (failure,) = check("verlet", [Pull(1e-3, _pull_with_an_array_per_particle)])
    assert "allocations during 20 steps" in failure
