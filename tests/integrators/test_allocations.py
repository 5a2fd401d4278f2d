"""Explicit integrators allocate nothing proportional to the scene once running."""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest

import potentia as pt
from potentia.scenes import generators


def scene():
    st = generators.cloth(nx=100, ny=100, fixed="top-edge")
    s = st.system()
    for t in (pt.Gravity(), pt.Drag(0.01), pt.Plane([0, 0, -2.0], [0, 0, 1], 100.0, 0.1),
              pt.BendSpring(np.stack([np.arange(0, 38), np.arange(1, 39), np.arange(2, 40)], 1), 1e-3),
              pt.ZeroLengthSpring([[0, 45]], 1.0, 0.1), pt.Sphere([0.5, 0.5, -0.5], 0.2, 100.0, 0.1)):  # fmt: skip
        s.add(t)
    return s


@pytest.mark.parametrize("integrator", ["explicit_euler", "symplectic_euler", "verlet", "rk4"])
def test_steady_state_steps_allocate_nothing_proportional_to_the_system(integrator):
    s = scene()
    sim = pt.Simulator(s, 1e-4, integrator=integrator)
    sim.step(3)  # warm-up: compilation and the integrator's buffers
    tracemalloc.start()
    sim.step(20)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    state_bytes = s.x.nbytes  # 240 kB: one (n, 3) temporary would exceed the bound, a few Python objects do not
    assert peak < 0.05 * state_bytes, f"{peak} bytes allocated during 20 steps (state: {state_bytes} bytes)"
