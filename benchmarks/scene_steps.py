"""Steps per second of a built-in scene with its own integrator, warm: ``python benchmarks/scene_steps.py [THREADS] [SCENE]``.

Best of 3 rounds of 100 steps after 5 warm-up steps (compilation excluded). Run it with ``PYTHONPATH=TREE/src`` for
two trees alternately to compare them side by side.
"""

from __future__ import annotations

import sys
import time

import numba

import potentia as pt
from potentia.scenes import load_scene


def main(threads: int = 1, name: str = "hair") -> None:
    numba.set_num_threads(threads)
    scene = load_scene(name)
    sim = pt.Simulator(scene.system, scene.dt, scene.integrator)
    sim.step(5)
    best = float("inf")
    for _ in range(3):
        t = time.perf_counter()
        sim.step(100)
        best = min(best, time.perf_counter() - t)
    print(f"{pt.__file__.split('/src/')[0]}: {name}, {scene.system.n} particles, {threads} thread(s): "
          f"{100 / best:,.0f} steps/s")  # fmt: skip


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 1, sys.argv[2] if len(sys.argv) > 2 else "hair")
