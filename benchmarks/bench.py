"""potentia's benchmark suite: each case measured side by side with its yardsticks.

    make bench                                  # every case, table + benchmarks/results.json
    .venv/bin/python benchmarks/bench.py --cases cloth-100 nbody --repeats 3

Times are medians over ``--repeats`` runs after a warm-up run, so JIT compilation
is excluded; compilation is measured separately (case ``startup``), cold (empty
Numba cache) and warm, in fresh processes. The machine is shared and noisy:
compare the ratios, which are measured in the same run.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import gradients as gradients_bench  # noqa: E402
import hair_interaction as hair_interaction_bench  # noqa: E402
import lj as lj_bench  # noqa: E402
import strand_kernels as strand_kernels_bench  # noqa: E402
import strands as strand_bench  # noqa: E402
import sweep as sweep_bench  # noqa: E402
import yardsticks  # noqa: E402

import potentia as pt  # noqa: E402
from potentia.scenes import generators  # noqa: E402


def median_time(fn, repeats: int) -> float:
    fn()  # warm-up: compilation, caches, sparsity patterns
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return float(np.median(times))


# -- scenes ------------------------------------------------------------------------------
def cloth_system(n: int) -> pt.ParticleSystem:
    """n x n sheet, left edge fixed; structural, shear and skip-one bend springs, gravity."""
    st = generators.cloth(width=1.0, height=1.0, nx=n, ny=n, mass=1e-3, stiffness=1e3, shear_stiffness=1e3,
                          bend_stiffness=1e3, damping=0.1, fixed="left-edge")  # fmt: skip
    s = st.system()
    s.add(pt.Gravity())
    return s


def spring_arrays(s: pt.ParticleSystem):
    springs = [t for t in s.terms if isinstance(t, pt.Spring)]
    i = np.concatenate([t.pairs[:, 0] for t in springs])
    j = np.concatenate([t.pairs[:, 1] for t in springs])
    ks = np.concatenate([t.stiffness for t in springs])
    kd = np.concatenate([t.damping for t in springs])
    L = np.concatenate([t.rest_length for t in springs])
    return i, j, ks, kd, L, s.inverse_masses, np.array([0.0, 0.0, -9.81])


def hair_system(strands: int, points: int = 32) -> pt.ParticleSystem:
    st = generators.hair(strands=strands, points=points, curl=0.004)
    s = st.system()
    s.add(pt.Gravity())
    return s


# -- cases -------------------------------------------------------------------------------
def case_cloth(n: int, steps: int, repeats: int) -> dict:
    h = 1e-4
    s = cloth_system(n)
    i, j, ks, kd, L, inv_m, g = spring_arrays(s)
    x0, v0 = s.x.copy(), s.v.copy()
    result = {"particles": s.n, "springs": len(i), "dt": h, "steps_per_run": steps}

    sim = pt.Simulator(s, h, integrator="symplectic_euler")
    result["potentia_steps_per_s"] = steps / median_time(lambda: sim.step(steps), repeats)

    x, v, f = x0.copy(), v0.copy(), np.empty_like(x0)

    def serial():
        for _ in range(steps):
            yardsticks.numba_serial_step(x, v, i, j, ks, kd, L, inv_m, g, h, f)

    result["numba_serial_steps_per_s"] = steps / median_time(serial, repeats)
    xn, vn = x0.copy(), v0.copy()
    np_steps = max(1, steps // 20)

    def numpy_run():
        for _ in range(np_steps):
            yardsticks.numpy_step(xn, vn, i, j, ks, kd, L, inv_m, g, h)

    result["numpy_steps_per_s"] = np_steps / median_time(numpy_run, max(1, repeats // 2))
    warp = yardsticks.warp_stepper(x0.copy(), v0.copy(), i, j, ks, kd, L, inv_m, g, h)
    if warp is not None:

        def warp_run():
            for _ in range(steps):
                warp()
            warp.positions()

        result["warp_cpu_steps_per_s"] = steps / median_time(warp_run, repeats)
    # the same physics: potentia against the serial loop after the same number of steps
    a = pt.ParticleSystem(x0, v0, masses=s.masses, fixed=s.fixed)
    for t in s.terms:
        a.add(t)
    pt.Simulator(a, h, integrator="symplectic_euler").step(10)
    xb, vb = x0.copy(), v0.copy()
    for _ in range(10):
        yardsticks.numba_serial_step(xb, vb, i, j, ks, kd, L, inv_m, g, h, f)
    result["max_position_difference_vs_serial_m"] = float(np.abs(a.x - xb).max())
    p = result["potentia_steps_per_s"]
    result["ratio_vs_numba_serial"] = p / result["numba_serial_steps_per_s"]
    result["ratio_vs_numpy"] = p / result["numpy_steps_per_s"]
    if "warp_cpu_steps_per_s" in result:
        result["ratio_vs_warp_cpu"] = p / result["warp_cpu_steps_per_s"]
    result["springs_per_s"] = p * len(i)
    return result


def implicit_costs(s: pt.ParticleSystem, repeats: int) -> dict:
    integrator = pt.integrators.ImplicitEuler()
    sim = pt.Simulator(s, 1.0 / 240.0, integrator=integrator)
    step = median_time(sim.step, repeats)
    evaluation = median_time(lambda: (s.forces(), s.jacobians(definite=True)), repeats)
    out = {"particles": s.n, "step_s": step, "forces_and_jacobians_s": evaluation,
           "step_over_evaluation": step / evaluation, "solver": integrator.last_solver}  # fmt: skip
    if integrator.last_solver == "cg":
        out["cg_iterations"] = integrator.last_iterations
    return out


def case_hair_10k(repeats: int) -> dict:
    s = hair_system(10_000)
    out = implicit_costs(s, repeats)
    # the linear solve alone, on the step's own matrix
    integ = pt.integrators.ImplicitEuler()
    K, D = s.jacobians(definite=True)
    A, diag, band = integ._matrix(np.repeat(s.masses, 3), K, D, 1 / 240, s.fixed)
    b = np.where(np.repeat(s.fixed, 3), 0.0, 1.0)
    out["solve_s"] = median_time(lambda: integ.solve(A, b, diagonal=diag, half_bandwidth=band), repeats)
    out["solve_method"] = integ.last_solver
    return out


def case_sheet(repeats: int) -> dict:
    """A crumpled 316 x 316 sheet (structural, shear, bend springs), one implicit step."""
    st = generators.cloth(width=3.16, height=3.16, nx=316, ny=316, mass=1e-4, stiffness=20.0, shear_stiffness=20.0,
                          bend_stiffness=20.0, damping=0.01, fixed="top-edge")  # fmt: skip
    rng = np.random.default_rng(1)
    st.positions = st.positions + 1e-3 * rng.standard_normal(st.positions.shape)  # full 3x3 blocks
    s = st.system()
    s.add(pt.Gravity())
    return implicit_costs(s, repeats)


def case_scaling(repeats: int, largest: int) -> dict:
    rows = []
    for strands in (312, 3125, 31250)[:largest]:
        rows.append(implicit_costs(hair_system(strands), repeats))
    n = np.array([r["particles"] for r in rows], dtype=float)
    fit = {}
    for key in ("step_s", "forces_and_jacobians_s"):
        fit[key] = float(np.polyfit(np.log(n), np.log([r[key] for r in rows]), 1)[0])
    return {"rows": rows, "fitted_exponent": fit}


def case_nbody(repeats: int) -> dict:
    """AllPairsPowerLaw (each pair once, parallel) beside PowerLaw on an explicit (n², 2) pair list."""
    rows = []
    for n in (1000, 10_000):
        rng = np.random.default_rng(0)
        x = rng.normal(size=(n, 3))
        pairs = n * (n - 1) // 2
        s = pt.ParticleSystem(x, masses=1.0)
        s.add(pt.AllPairsPowerLaw(-1.0, -1.0))
        t = median_time(s.forces, repeats)
        i, j = np.triu_indices(n, k=1)
        listed = pt.ParticleSystem(x, masses=1.0)
        listed.add(pt.PowerLaw(np.stack([i, j], 1), -1.0, k=-1.0))
        del i, j
        t_list = median_time(listed.forces, repeats)
        rows.append({"bodies": n, "pairs": pairs, "force_evaluations_per_s": 1 / t, "pairs_per_s": pairs / t,
                     "pair_list_pairs_per_s": pairs / t_list})  # fmt: skip
    return {"rows": rows}


MEMORY_PROBE = """
import sys
sys.path.insert(0, {here!r})
import numpy as np, potentia as pt
from bench import cloth_system, hair_system

def peak_kib():  # VmHWM: this process's peak resident set (ru_maxrss would carry the parent's over exec)
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            return int(line.split()[1])

before = peak_kib()
s = {build}
sim = pt.Simulator(s, {dt}, integrator={integrator!r})
sim.step(3)
print(s.n, before, peak_kib())
"""


def case_memory() -> dict:
    out = {}
    for name, build, dt, integrator in (("hair-10k", "hair_system(10_000)", 1 / 240, "implicit_euler"),
                                        ("cloth-1000", "cloth_system(1000)", 1e-4, "symplectic_euler")):  # fmt: skip
        code = MEMORY_PROBE.format(here=str(HERE), build=build, dt=dt, integrator=integrator)
        res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
        n, before, after = map(int, res.stdout.split())
        out[name] = {"particles": n, "peak_rss_mib": after / 1024, "peak_bytes_per_particle": after * 1024 / n,
                     "bytes_per_particle_above_import": (after - before) * 1024 / n}  # fmt: skip
    return out


STARTUP = [sys.executable, "-m", "potentia", "run", "rope", "--steps", "10", "--quiet", "--no-preview", "--force"]


def case_startup() -> dict:
    out = {}
    with tempfile.TemporaryDirectory() as cache, tempfile.TemporaryDirectory() as work:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        for label in ("cold_cache_s", "warm_cache_s"):
            t = time.perf_counter()
            subprocess.run([*STARTUP, "--out", work], env=env, check=True, capture_output=True)
            out[label] = time.perf_counter() - t
    return out


# -- driver ------------------------------------------------------------------------------
def table(results: dict) -> str:
    lines = []
    for name, r in results.items():
        if name.startswith("cloth"):
            lines.append(
                f"{name}: {r['particles']} particles, {r['springs']} springs, symplectic Euler, dt {r['dt']:g} s"
            )
            for key, label in (("potentia_steps_per_s", "potentia"), ("numba_serial_steps_per_s", "plain serial Numba"),
                               ("numpy_steps_per_s", "NumPy vectorised"), ("warp_cpu_steps_per_s", "Warp CPU (float32)")):  # fmt: skip
                if key in r:
                    ratio = r["potentia_steps_per_s"] / r[key]
                    lines.append(f"  {label:<22} {r[key]:>10,.1f} steps/s   potentia / this = {ratio:6.2f}")
            lines.append(f"  potentia: {r['springs_per_s'] / 1e6:.0f} M springs/s; positions match the serial loop "
                         f"to {r['max_position_difference_vs_serial_m']:.1e} m after 10 steps")  # fmt: skip
        elif name == "hair-10k":
            lines.append(f"hair-10k: {r['particles']} particles, implicit Euler dt 1/240 s")
            lines.append(f"  step {r['step_s'] * 1e3:.0f} ms, forces + Jacobians {r['forces_and_jacobians_s'] * 1e3:.0f} ms "
                         f"(ratio {r['step_over_evaluation']:.1f}), linear solve {r['solve_s'] * 1e3:.0f} ms "
                         f"({r['solve_method']})")  # fmt: skip
        elif name == "sheet-100k":
            lines.append(f"sheet-100k: {r['particles']} particles, crumpled, implicit Euler dt 1/240 s")
            cg = f", {r['cg_iterations']} CG iterations" if "cg_iterations" in r else ""
            lines.append(f"  step {r['step_s'] * 1e3:.0f} ms ({r['solver']}{cg}), forces + Jacobians "
                         f"{r['forces_and_jacobians_s'] * 1e3:.0f} ms")  # fmt: skip
        elif name == "scaling":
            lines.append("scaling: hair strands of 32 points, implicit Euler")
            for row in r["rows"]:
                lines.append(f"  {row['particles']:>8} particles: step {row['step_s'] * 1e3:9.1f} ms, "
                             f"forces + Jacobians {row['forces_and_jacobians_s'] * 1e3:8.1f} ms ({row['solver']})")  # fmt: skip
            fe = r["fitted_exponent"]
            lines.append(
                f"  fitted exponent: step {fe['step_s']:.2f}, forces + Jacobians {fe['forces_and_jacobians_s']:.2f}"
            )
        elif name == "nbody":
            lines.append("nbody: AllPairsPowerLaw(α = −1), each pair once; yardstick: the n(n−1)/2 pair count")
            for row in r["rows"]:
                lines.append(f"  {row['bodies']:>6} bodies: {row['force_evaluations_per_s']:10.2f} evaluations/s, "
                             f"{row['pairs_per_s'] / 1e6:7.1f} M pairs/s (PowerLaw on a pair list: "
                             f"{row['pair_list_pairs_per_s'] / 1e6:.1f} M pairs/s)")  # fmt: skip
        elif name == "memory":
            lines.append("memory: peak resident set")
            for k, row in r.items():
                lines.append(f"  {k}: {row['particles']} particles, {row['peak_rss_mib']:.0f} MiB, "
                             f"{row['peak_bytes_per_particle'] / 1024:.2f} KiB/particle "
                             f"({row['bytes_per_particle_above_import'] / 1024:.2f} above the import)")  # fmt: skip
        elif name == "startup":
            lines.append(f"startup: potentia run rope --steps 10: {r['cold_cache_s']:.1f} s with an empty JIT cache "
                         f"(compilation), {r['warm_cache_s']:.1f} s with a warm one")  # fmt: skip
    return "\n".join(lines)


STRAND_CASES = ("hair-100k", "hair-16", "hair-scene", "strand-scaling", "rod-100k", "curly-scene")
ALL = ("cloth-100", "cloth-1000", "hair-10k", "sheet-100k", "scaling", "nbody", "memory", "startup", *STRAND_CASES,
       "hair-interaction", "sweep", "lj-32k", "strand-kernels", "gradients")  # fmt: skip


#: Issue 24's lj-32k targets: 1 thread against LAMMPS on 1 core, 2 threads against 1, the builds' share of the step.
LJ_TARGETS = {"ratio_1_thread_to_lammps": 1.2, "speedup_2_threads": 1.8}
LJ_BUILD_SHARE = 0.15


def lj_targets(r: dict) -> str:
    """lj-32k against issue 24's targets: each met, or by how much it falls short."""
    lines = []
    for key, goal in LJ_TARGETS.items():
        if key not in r:
            lines.append(f"  {key}: not measured ({r.get('lammps_error', 'one thread only')})")
            continue
        got = r[key]
        verdict = "met" if got >= goal else f"short by {100 * (1 - got / goal):.1f} %"
        lines.append(f"  {key} >= {goal}: {got:.2f}, {verdict}")
    if "speedup_2_threads_by_round" in r:
        rounds = ", ".join(f"{q:.2f}" for q in r["speedup_2_threads_by_round"])
        lines.append(f"  speedup_2_threads round by round: {rounds} (median {r['speedup_2_threads_paired']:.2f})")
    if r.get("machine_speedup_by_round"):
        probes = ", ".join(f"{q:.2f}" for q in r["machine_speedup_by_round"])
        lines.append(f"  the machine's own 2-thread speedup beside each round (benchmarks/machine.py): {probes}")
    if "interleaved" in r:
        q = r["interleaved"]
        lines.append(f"  speedup_2_threads in {q['pairs']} pairs of {q['steps_per_run']}-step runs back to back: "
                     f"{q['speedup_2_threads']:.2f} (quartiles {q['quartiles'][0]:.2f}, {q['quartiles'][1]:.2f})")  # fmt: skip
        if "machine_speedup" in q:
            scales = f"{q['where_machine_scales']:.2f}" if "where_machine_scales" in q else "none"
            lines.append(f"  the machine's own 2-thread speedup at those moments (a probe of perfectly parallel "
                         f"arithmetic): {q['machine_speedup']:.2f}; lj-32k over it: {q['relative_to_machine']:.2f}; "
                         f"lj-32k in the {q['pairs_where_machine_scales']} pairs where the machine gave two whole "
                         f"cores (probe >= 1.8): {scales}; the latency-bound probe's speedup: "
                         f"{q['machine_speedup_latency_bound']:.2f}")  # fmt: skip
    for key in ("ratio_1_thread_to_yardstick", "ratio_2_threads_to_yardstick"):
        if key in r:
            lines.append(f"  {key} (today's kernels, commit {r['yardstick']['commit']}): {r[key]:.2f}")
    share = r.get("potentia_1_thread", {}).get("build_share")
    if share is not None:
        verdict = "met" if share <= LJ_BUILD_SHARE else "not met"
        lines.append(f"  neighbour builds <= {100 * LJ_BUILD_SHARE:.0f} % of the step: {100 * share:.1f} %, {verdict}")
    return "\n".join(lines)


def hair_interaction_table(r: dict) -> str:
    return (f"hair-interaction: {r['strands']} strands x {r['points']} points, grid h = {r['cell_size_m']:g} m: "
            f"step {r['step_s_without_term'] * 1e3:.0f} ms without the term, {r['step_s_with_term'] * 1e3:.0f} ms "
            f"with it; the term {r['term_s_per_step'] * 1e3:.0f} ms, {100 * r['term_share_of_step']:.1f} % of the "
            "step (target <= 25 %)")  # fmt: skip


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cases", nargs="+", choices=ALL, default=list(ALL))
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--out", type=Path, default=HERE / "results.json")
    ap.add_argument("--yardstick", default=strand_bench.yardstick_tree.BASELINE,
                    help="commit whose strand solver and LennardJones run beside this tree's (issue 24's yardstick), "
                         "or none")  # fmt: skip
    args = ap.parse_args(argv)
    if any(c in args.cases for c in ("hair-16", "hair-100k", "hair-scene")):
        why = strand_bench.use_yardstick(args.yardstick)
        if why:
            print(f"no yardstick: {why}")
    results = {}
    for case in args.cases:
        t = time.perf_counter()
        if case == "cloth-100":
            results[case] = case_cloth(100, 200, args.repeats)
        elif case == "cloth-1000":
            results[case] = case_cloth(1000, 5, max(3, args.repeats // 2))
        elif case == "hair-10k":
            results[case] = case_hair_10k(args.repeats)
        elif case == "sheet-100k":
            results[case] = case_sheet(args.repeats)
        elif case == "scaling":
            results[case] = case_scaling(max(3, args.repeats // 2), 3)
        elif case == "nbody":
            results[case] = case_nbody(args.repeats)
        elif case == "memory":
            results[case] = case_memory()
        elif case == "startup":
            results[case] = case_startup()
        elif case == "hair-100k":
            results[case] = strand_bench.case_hair_100k()
        elif case == "hair-16":
            results[case] = strand_bench.case_hair_16()
        elif case == "hair-scene":
            results[case] = strand_bench.case_hair_scene()
        elif case == "strand-scaling":
            results[case] = strand_bench.case_scaling(results.get("hair-100k"))
        elif case == "rod-100k":  # ElasticRod against the bend spring, both on human hair, side by side
            results[case] = strand_bench.case_rod_100k()
        elif case == "curly-scene":
            results[case] = strand_bench.case_curly_scene()
        elif case == "hair-interaction":
            results[case] = hair_interaction_bench.measure(10_000, 16, 0.01, 10.0, steps=5, rounds=4)
        elif case == "sweep":
            results[case] = sweep_bench.case_sweep()
        elif case == "lj-32k":  # the lj scene's atoms, side by side with LAMMPS; and 10⁶ atoms' memory
            results[case] = {"lj": lj_bench.speed(20, 100, 5, 20, args.yardstick), "memory": lj_bench.memory(63, 3)}
        elif case == "strand-kernels":  # what bounds hair-16: its pieces timed alone, per particle
            results[case] = strand_kernels_bench.profile(10_000, 16)
        elif case == "gradients":  # issue 25: the adjoint against the forward run, and Newton's cost per iteration
            results[case] = gradients_bench.case_gradients()
        if case in STRAND_CASES:
            text = strand_bench.table(case, results[case])
        elif case == "strand-kernels":
            text = strand_kernels_bench.table(results[case])
        elif case == "hair-interaction":
            text = hair_interaction_table(results[case])
        elif case == "sweep":
            text = sweep_bench.table(results[case])
        elif case == "lj-32k":
            text = "lj-32k: " + json.dumps(results[case]) + "\n" + lj_targets(results[case]["lj"])
        elif case == "gradients":
            text = gradients_bench.table(results[case])
        else:
            text = table({case: results[case]})
        print(text, f"\n  [{time.perf_counter() - t:.0f} s]", flush=True)
    meta = {"machine": platform.machine(), "cpus": os.cpu_count(), "python": platform.python_version(),
            "potentia": pt.__version__, "numpy": np.__version__, "date": time.strftime("%Y-%m-%d %H:%M")}  # fmt: skip
    args.out.write_text(json.dumps({"meta": meta, "results": results}, indent=2))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
