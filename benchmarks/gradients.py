"""Exact gradients through converged implicit steps (issue 25), side by side with the forward run.

    .venv/bin/python benchmarks/gradients.py            # as JSON
    .venv/bin/python benchmarks/bench.py --cases gradients

Hair of 1,000 strands x 32 points (``generators.hair``, curl 4 mm, fixed roots, gravity and drag, but
not the sphere head: strands coming to rest on it make Newton's exact iteration stall at this step, a
limit of ``newton_tol`` today) at dt = 1/240 s with ``ImplicitEuler(newton_tol=1e-6, max_newton=40)``. Each measurement runs in a fresh
process, so that its peak resident set (VmHWM) is its own:

* ``forward``: 200 converged steps;
* ``gradient``: :func:`potentia.gradients` of a PositionLoss at 20 instants over the same 200 steps,
  with respect to the initial positions and the stretch springs' stiffness, keeping every state;
* ``gradient-checkpointed``: the same with ``checkpoint_every=14`` (about √200).

Each reports its wall time and two peaks: tracemalloc's (what NumPy and Python allocated during the
run, in a second run with tracing on, so that tracing does not slow the timed one) and VmHWM. And a
Newton step's cost per iteration against one linearised step, on the same hair.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

DT = 1.0 / 240.0
STEPS = 200
EVERY = 10
CHECKPOINT = 14
#: The relative residual of the converged steps (the gradients are about this accurate).
NEWTON_TOL = 1e-6


def _peak_kib() -> int:
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            return int(line.split()[1])
    return 0


def _simulator(strands: int, points: int, newton_tol: float | None = NEWTON_TOL):
    import potentia as pt
    from potentia.scenes import generators

    st = generators.hair(strands=strands, points=points, curl=0.004)
    st.terms = [t for t in st.terms if not isinstance(t, pt.Sphere)]  # no head: see the module docstring
    s = st.system()
    s.add(pt.Gravity())
    s.add(pt.Drag(2e-5))
    return pt.Simulator(s, DT, integrator=pt.ImplicitEuler(newton_tol=newton_tol, max_newton=40))


def child(mode: str, strands: int, points: int, steps: int) -> dict:
    """One measurement in this process (see the module docstring)."""
    import potentia as pt

    warm = _simulator(4, points)  # compilation from the cache, outside the measurement
    warm.step(2)
    pt.gradients(warm, 2, pt.PositionLoss(warm.system.x[None].copy(), every=2), ["positions"])

    def run(sim):
        if mode == "forward":
            sim.step(steps)
            return
        targets = np.repeat(sim.system.x[None], steps // EVERY, axis=0)
        spring = next(t for t in sim.system.terms if isinstance(t, pt.Spring))
        pt.gradients(sim, steps, pt.PositionLoss(targets, EVERY), ["positions", (spring, "stiffness")],
                     checkpoint_every=CHECKPOINT if mode == "gradient-checkpointed" else None)  # fmt: skip

    sim = _simulator(strands, points)
    t = time.perf_counter()
    run(sim)
    wall = time.perf_counter() - t
    rss = _peak_kib()
    sim = _simulator(strands, points)
    tracemalloc.start()
    run(sim)
    _, traced = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return {"mode": mode, "particles": sim.system.n, "steps": steps, "wall_s": wall,
            "traced_peak_mib": traced / 2**20, "vmhwm_mib": rss / 1024}  # fmt: skip


def newton_cost(strands: int, points: int, steps: int = 20) -> dict:
    """Seconds per linearised step and per Newton iteration (the linearised predictor counted as one)."""
    lin = _simulator(strands, points, newton_tol=None)
    new = _simulator(strands, points)
    lin.step(2)
    new.step(2)
    t = time.perf_counter()
    lin.step(steps)
    linear = (time.perf_counter() - t) / steps
    iterations = 0
    t = time.perf_counter()
    for _ in range(steps):
        new.step()
        iterations += 1 + new.integrator.last_newton_iterations
    newton = (time.perf_counter() - t) / steps
    per = newton / (iterations / steps)
    return {"linearised_step_s": linear, "newton_step_s": newton, "iterations_per_step": iterations / steps,
            "newton_s_per_iteration": per, "iteration_over_linearised": per / linear,
            "solver": new.integrator.last_solver}  # fmt: skip


def measure(mode: str, strands: int, points: int, steps: int) -> dict:
    cmd = [sys.executable, str(Path(__file__).resolve()), "--child", mode, str(strands), str(points), str(steps)]
    res = subprocess.run(cmd, capture_output=True, text=True, check=True)
    return json.loads(res.stdout.strip().splitlines()[-1])


def case_gradients(strands: int = 1000, points: int = 32, steps: int = STEPS) -> dict:
    """The gradient's cost and memory against the forward run's, and Newton's cost per iteration."""
    runs = {mode: measure(mode, strands, points, steps) for mode in ("forward", "gradient", "gradient-checkpointed")}
    f = runs["forward"]
    return {**runs,
            "time_ratio": runs["gradient"]["wall_s"] / f["wall_s"],
            "time_ratio_checkpointed": runs["gradient-checkpointed"]["wall_s"] / f["wall_s"],
            "traced_memory_ratio_checkpointed": runs["gradient-checkpointed"]["traced_peak_mib"] / f["traced_peak_mib"],
            "rss_ratio_checkpointed": runs["gradient-checkpointed"]["vmhwm_mib"] / f["vmhwm_mib"],
            "newton": newton_cost(strands, points)}  # fmt: skip


def table(r: dict) -> str:
    f, g, c, nw = r["forward"], r["gradient"], r["gradient-checkpointed"], r["newton"]
    return (f"gradients: {f['particles']} particles, {f['steps']} steps: forward {f['wall_s']:.1f} s, gradient "
            f"{g['wall_s']:.1f} s ({r['time_ratio']:.2f}x; target <= 3x), checkpointed {c['wall_s']:.1f} s "
            f"({r['time_ratio_checkpointed']:.2f}x); peak traced memory forward {f['traced_peak_mib']:.0f} MiB, "
            f"all states {g['traced_peak_mib']:.0f} MiB, checkpointed {c['traced_peak_mib']:.0f} MiB "
            f"({r['traced_memory_ratio_checkpointed']:.2f}x; target < 2x), VmHWM {f['vmhwm_mib']:.0f} / "
            f"{c['vmhwm_mib']:.0f} MiB ({r['rss_ratio_checkpointed']:.2f}x); Newton {nw['iterations_per_step']:.1f} "
            f"iterations a step, each {nw['iteration_over_linearised']:.2f}x a linearised step "
            f"({nw['solver']})")  # fmt: skip


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--child", nargs=4, metavar=("MODE", "STRANDS", "POINTS", "STEPS"))
    ap.add_argument("--strands", type=int, default=1000)
    ap.add_argument("--steps", type=int, default=STEPS)
    args = ap.parse_args()
    if args.child:
        mode, strands, points, steps = args.child
        print(json.dumps(child(mode, int(strands), int(points), int(steps))))
    else:
        result = case_gradients(args.strands, 32, args.steps)
        print(table(result))
        print(json.dumps(result))
