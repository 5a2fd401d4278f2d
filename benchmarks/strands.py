"""The strand solver of implicit Euler, side by side with the general path (issue: a full head of hair).

    .venv/bin/python benchmarks/strands.py                    # every case, as JSON
    .venv/bin/python benchmarks/bench.py --cases hair-100k hair-16 hair-scene strand-scaling
    .venv/bin/python benchmarks/strands.py --yardstick none    # without the yardstick's runs

Each hair-system measurement runs in a fresh process, so that its peak
resident set (VmHWM) is its own: hair strands of P points from
``generators.hair`` (curl 4 mm, a sphere head collider, fixed roots) with
gravity and drag, implicit Euler at dt = 1/240 s. ``solver="strands"`` is the
strand solver; ``solver="general"`` is the path every implicit step took
before it (sparse assembly, then banded Cholesky, SuperLU or CG as "auto"
chose them). The first step (plan, compilation from the cache, sparsity
pattern) is timed apart; the step time is the median of the steps after it.

``hair-16``, ``hair-100k`` and ``hair-scene`` also run the strand solver of the yardstick
commit (``yardstick_tree.BASELINE``: today's kernels, before issue 24) in the same run, and
report the ratio; each case is held against its target of issue 24 (:data:`TARGETS`).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
DT = 1.0 / 240.0

import yardstick_tree  # noqa: E402

#: Issue 24's targets: steps per second of the strand solver (and, for hair-100k, KiB per particle at most).
TARGETS = {"hair-16": 40.0, "hair-100k": 2.5, "hair-scene": 1000.0}
HAIR_100K_KIB = 0.6
#: The yardstick's ``src`` (a commit's, or None for no yardstick runs), set by :func:`use_yardstick`.
YARDSTICK: list[Path | None] = [None]


def use_yardstick(rev: str | None) -> str | None:
    """Run the yardstick of commit ``rev`` beside each strand case (None or "none": no yardstick); why not, or None."""
    YARDSTICK[0] = None
    if rev is None or rev == "none":
        return None
    try:
        YARDSTICK[0] = yardstick_tree.tree(rev)
    except (RuntimeError, OSError) as e:
        return str(e)
    return None


def _peak_kib() -> int:
    """VmHWM, this process's peak resident set (ru_maxrss would carry a parent's over exec)."""
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            return int(line.split()[1])
    return 0


#: The strand models of :func:`child`: the generator's per-element springs (the note's §6 bend spring, the
#: yardstick of every earlier measurement), or human hair from its material on either model of ``pt.strands``.
MODELS = ("per-element", "bend-spring", "elastic-rod")


def child(strands: int, points: int, solver: str, steps: int, model: str = "per-element") -> dict:
    """One hair system stepped ``steps`` + 1 times in this process (see the module docstring)."""
    import potentia as pt
    from potentia.scenes import generators

    t = time.perf_counter()
    if model == "per-element":
        st = generators.hair(strands=strands, points=points, curl=0.004)
    else:
        st = generators.hair(strands=strands, points=points, curl=0.004, material=pt.StrandMaterial(),
                             strand_model=model)  # fmt: skip
    s = st.system()
    del st
    s.add(pt.Gravity())
    s.add(pt.Drag(2e-5))
    build = time.perf_counter() - t
    sim = pt.Simulator(s, DT, integrator="implicit_euler", solver=solver)
    t = time.perf_counter()
    sim.step()
    first = time.perf_counter() - t
    times = []
    for _ in range(steps):
        t = time.perf_counter()
        sim.step()
        times.append(time.perf_counter() - t)
    step = float(np.median(times))
    return {"strands": strands, "points": points, "particles": s.n, "solver": sim.integrator.last_solver, "model": model,
            "build_s": build, "first_step_s": first, "step_s": step, "steps_per_s": 1.0 / step,
            "us_per_particle_step": step / s.n * 1e6, "peak_kib_per_particle": _peak_kib() / s.n}  # fmt: skip


def measure(strands: int, points: int, solver: str, steps: int, model: str = "per-element",
            src: Path | None = None) -> dict:  # fmt: skip
    """:func:`child` in a fresh process (importing potentia from ``src`` when given: the yardstick's)."""
    cmd = [sys.executable, str(Path(__file__).resolve()), "--child", str(strands), str(points), solver, str(steps),
           model]  # fmt: skip
    res = subprocess.run(cmd, capture_output=True, text=True, check=True, env=yardstick_tree.environment(src))
    return json.loads(res.stdout.strip().splitlines()[-1])


def side_by_side(strands: int, points: int, steps: int, general_steps: int | None = None) -> dict:
    fast = measure(strands, points, "strands", steps)
    general = measure(strands, points, "general", steps if general_steps is None else general_steps)
    out = {"strands": fast, "general": general, "speedup": general["step_s"] / fast["step_s"],
           "memory_ratio": general["peak_kib_per_particle"] / fast["peak_kib_per_particle"]}  # fmt: skip
    if YARDSTICK[0] is not None:  # today's kernels in the same run, alternating with this tree's, best of two each
        yard = [measure(strands, points, "strands", steps, src=YARDSTICK[0])]
        ours = [fast, measure(strands, points, "strands", steps)]
        yard.append(measure(strands, points, "strands", steps, src=YARDSTICK[0]))
        best, yard_best = (min(rs, key=lambda r: r["step_s"]) for rs in (ours, yard))
        out.update(strands=best, yardstick=yard_best, ratio_to_yardstick=yard_best["step_s"] / best["step_s"])
    return out


def case_hair_100k() -> dict:
    """100,000 strands x 32 points (3.2M particles): one implicit step and its peak memory per particle."""
    return side_by_side(100_000, 32, steps=3, general_steps=1)


def case_hair_16() -> dict:
    """10,000 strands x 16 points."""
    return side_by_side(10_000, 16, steps=10)


def scene_child(solver: str, steps: int) -> dict:
    """The built-in ``hair`` scene (300 strands x 16 points) on ``solver``, warm, in this process: steps per second
    in the best of ten windows of ``steps`` / 10 steps (and their median)."""
    import potentia as pt
    from potentia.scenes import load_scene

    scene = load_scene("hair")
    sim = pt.Simulator(scene.system, scene.dt, integrator=scene.integrator, solver=solver)
    sim.step(20)  # warm: compilation from the cache, the plan or the sparsity pattern
    rates = []  # in ten windows: on a shared machine a burst of other work spoils a window, not the figure
    for _ in range(10):
        t = time.perf_counter()
        sim.step(max(1, steps // 10))
        rates.append(max(1, steps // 10) / (time.perf_counter() - t))
    return {"particles": scene.system.n, "steps_per_s": float(max(rates)), "median_steps_per_s": float(np.median(rates)),
            "solver": sim.integrator.last_solver}  # fmt: skip


def _scene(solver: str, steps: int, src: Path | None = None) -> dict:
    cmd = [sys.executable, str(Path(__file__).resolve()), "--scene-child", solver, str(steps)]
    res = subprocess.run(cmd, capture_output=True, text=True, check=True, env=yardstick_tree.environment(src))
    return json.loads(res.stdout.strip().splitlines()[-1])


def case_hair_scene(steps: int = 600) -> dict:
    """The built-in ``hair`` scene, warm, on the strand solver and the general path (and the yardstick's)."""
    out = {solver: _scene(solver, steps) for solver in ("strands", "general")}
    out["speedup"] = out["strands"]["steps_per_s"] / out["general"]["steps_per_s"]
    if YARDSTICK[0] is not None:  # alternating with this tree's, best of two each
        yard = [_scene("strands", steps, YARDSTICK[0])]
        ours = [out["strands"], _scene("strands", steps)]
        yard.append(_scene("strands", steps, YARDSTICK[0]))
        out["strands"], out["yardstick"] = (max(rs, key=lambda r: r["steps_per_s"]) for rs in (ours, yard))
        out["ratio_to_yardstick"] = out["strands"]["steps_per_s"] / out["yardstick"]["steps_per_s"]
    return out


def case_rod(strands: int, points: int, steps: int) -> dict:
    """Human hair on the strand solver, ElasticRod against the note's bend spring, measured alternately.

    Each model runs twice, in the order bend, rod, bend, rod, so that a change of the machine's load
    between two runs shows as a spread rather than as a ratio.
    """
    runs = {"bend-spring": [], "elastic-rod": []}
    for _ in range(2):
        for model in runs:
            runs[model].append(measure(strands, points, "strands", steps, model))
    best = {model: min(rs, key=lambda r: r["step_s"]) for model, rs in runs.items()}
    return {**best, "ratio": best["elastic-rod"]["step_s"] / best["bend-spring"]["step_s"],
            "spread": {m: [r["step_s"] for r in rs] for m, rs in runs.items()}}  # fmt: skip


def case_rod_100k() -> dict:
    """``hair-100k`` of human hair (100,000 strands x 32 points) with ElasticRod and with the bend spring."""
    return case_rod(100_000, 32, steps=3)


def case_curly_scene(steps: int = 240) -> dict:
    """The built-in ``curly`` scene (200 sag-free curls of 96 points), warm steps per second."""
    import potentia as pt
    from potentia.scenes import load_scene

    scene = load_scene("curly")
    sim = pt.Simulator(scene.system, scene.dt, integrator=scene.integrator)
    sim.step(10)
    t = time.perf_counter()
    sim.step(steps)
    return {"particles": scene.system.n, "steps_per_s": steps / (time.perf_counter() - t),
            "solver": sim.integrator.last_solver}  # fmt: skip


def case_scaling(largest: dict | None = None) -> dict:
    """Step cost against particle count, 10⁴ to 3.2·10⁶ (strands of 32 points), and its fitted exponent.

    ``largest`` (a :func:`case_hair_100k` result) supplies the 3.2M-particle row instead of measuring it again.
    """
    rows = {"strands": [], "general": []}
    for count in (312, 3125, 31250):
        for solver in rows:
            rows[solver].append(measure(count, 32, solver, 5))
    if largest is not None:
        rows["strands"].append(largest["strands"])
        rows["general"].append(largest["general"])
    else:
        rows["strands"].append(measure(100_000, 32, "strands", 3))
    fit = {}
    for solver, rs in rows.items():
        n = np.log([r["particles"] for r in rs])
        fit[solver] = float(np.polyfit(n, np.log([r["step_s"] for r in rs]), 1)[0])
    return {"rows": rows, "fitted_exponent": fit}


def target_line(name: str, steps_per_s: float, kib: float | None = None) -> str:
    """The case against its issue-24 target: met, or by how much it falls short."""
    goal = TARGETS[name]
    verdict = "met" if steps_per_s >= goal else f"short by {100 * (1 - steps_per_s / goal):.0f} %"
    text = f"  target >= {goal:g} steps/s: {steps_per_s:.2f} steps/s, {verdict}"
    if name == "hair-100k" and kib is not None:
        text += f"; memory {kib:.2f} KiB/particle (target <= {HAIR_100K_KIB}: {'met' if kib <= HAIR_100K_KIB else 'not met'})"
    return text


def table(name: str, r: dict) -> str:
    def row(label, m):
        return (f"  {label:<8} {m['step_s'] * 1e3:9.1f} ms/step  {m['steps_per_s']:8.2f} steps/s  "
                f"{m['us_per_particle_step']:6.3f} µs/particle-step  peak {m['peak_kib_per_particle']:.2f} KiB/particle "
                f"({m['solver']}; first step {m['first_step_s']:.1f} s)")  # fmt: skip

    if name in ("hair-100k", "hair-16"):
        s = r["strands"]
        lines = [f"{name}: {s['strands']} strands x {s['points']} points ({s['particles']} particles), implicit Euler, "
                 f"dt 1/240 s"]  # fmt: skip
        lines += [row("strands", s), row("general", r["general"])]
        lines.append(
            f"  strand solver / general path: {r['speedup']:.1f}x faster, {r['memory_ratio']:.1f}x less memory"
        )
        if "yardstick" in r:
            lines.append(row("yardstk", r["yardstick"]))
            lines.append(f"  strand solver / yardstick ({yardstick_tree.BASELINE}): {r['ratio_to_yardstick']:.2f}x")
        lines.append(target_line(name, s["steps_per_s"], s["peak_kib_per_particle"]))
        return "\n".join(lines)
    if name == "rod-100k":
        b, e = r["bend-spring"], r["elastic-rod"]
        return (f"rod-100k: {b['strands']} strands x {b['points']} points of human hair, strand solver: bend spring "
                f"{b['step_s']:.2f} s/step, ElasticRod {e['step_s']:.2f} s/step ({r['ratio']:.2f}x the time; "
                f"target <= 1.5x); peak {e['peak_kib_per_particle']:.2f} against {b['peak_kib_per_particle']:.2f} "
                f"KiB/particle")  # fmt: skip
    if name == "curly-scene":
        return f"curly-scene: built-in curly ({r['particles']} particles), warm: {r['steps_per_s']:.1f} steps/s"
    if name == "hair-scene":
        text = (f"hair-scene: built-in hair ({r['strands']['particles']} particles), warm: strands "
                f"{r['strands']['steps_per_s']:.0f} steps/s, general {r['general']['steps_per_s']:.0f} steps/s "
                f"({r['speedup']:.1f}x)")  # fmt: skip
        if "yardstick" in r:
            text += f", yardstick {r['yardstick']['steps_per_s']:.0f} steps/s ({r['ratio_to_yardstick']:.2f}x)"
        return text + "\n" + target_line(name, r["strands"]["steps_per_s"])
    if name == "strand-scaling":
        lines = ["strand-scaling: strands of 32 points, implicit Euler"]
        for solver, rs in r["rows"].items():
            for m in rs:
                lines.append(f"  {solver:<8} {m['particles']:>8} particles: {m['step_s'] * 1e3:9.1f} ms/step "
                             f"({m['us_per_particle_step']:.3f} µs/particle-step)")  # fmt: skip
        fe = r["fitted_exponent"]
        lines.append(f"  fitted exponent: strands {fe['strands']:.3f}, general {fe['general']:.3f}")
        return "\n".join(lines)
    return json.dumps(r)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--child", nargs=5, metavar=("STRANDS", "POINTS", "SOLVER", "STEPS", "MODEL"))
    ap.add_argument("--scene-child", nargs=2, metavar=("SOLVER", "STEPS"))
    ap.add_argument("--yardstick", default=yardstick_tree.BASELINE, help="commit of the yardstick, or none")
    args = ap.parse_args(argv)
    if args.child:
        strands, points, solver, steps, model = args.child
        print(json.dumps(child(int(strands), int(points), solver, int(steps), model)))
        return 0
    if args.scene_child:
        print(json.dumps(scene_child(args.scene_child[0], int(args.scene_child[1]))))
        return 0
    why = use_yardstick(args.yardstick)
    if why:
        print(f"no yardstick: {why}")
    results = {"hair-16": case_hair_16(), "hair-scene": case_hair_scene()}
    results["hair-100k"] = case_hair_100k()
    results["strand-scaling"] = case_scaling(results["hair-100k"])
    for name, r in results.items():
        print(table(name, r))
    print(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
