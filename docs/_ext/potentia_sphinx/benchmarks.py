"""``.. potentia-benchmarks::``: the benchmark tables, generated from ``benchmarks/results.json``.

``make bench`` (``benchmarks/bench.py``) writes that file: a ``meta`` record of the machine and versions,
``results`` by case, and ``meta_strand_cases`` where the strand-solver cases were measured in a later run.
Without an argument the directive writes every case, each under a title; with case names, those cases'
tables only; ``machine`` is the machines and versions the results were measured with. A case that this
module has no table for is shown as the list of its measured values, so a new case appears without a
change here.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

from . import GeneratedDirective
from ._rst import escape, list_table, literal, title

#: The results file, from the repository root.
RESULTS = Path(__file__).resolve().parents[3] / "benchmarks" / "results.json"
#: The cases measured by ``benchmarks/strands.py``, whose machine record is ``meta_strand_cases``.
STRAND_CASES = ("hair-100k", "hair-16", "hair-scene", "strand-scaling", "rod-100k", "curly-scene")

#: What each case measures (``benchmarks/bench.py`` and ``benchmarks/strands.py`` build them).
DESCRIPTIONS = {
    "cloth-100": "A 100 × 100 cloth (left edge fixed; structural, shear and skip-one springs, gravity), symplectic "
    "Euler at dt = 10⁻⁴ s, float64, beside three yardsticks that step the same springs: a plain serial Numba loop, "
    "NumPy vectorised (a bincount scatter) and NVIDIA Warp's CPU backend in float32.",
    "cloth-1000": "The same cloth at 1000 × 1000 particles, memory-bound.",
    "hair-10k": "10,000 strands of 32 points (generators.hair, curl 4 mm, a head, gravity), one implicit Euler step "
    "at dt = 1/240 s on the general path, beside one evaluation of the forces and Jacobians.",
    "sheet-100k": "A crumpled 316 × 316 sheet (structural, shear and bend springs), one implicit Euler step on the "
    "general path.",
    "scaling": "Hair of 32-point strands at three sizes, one implicit step on the general path.",
    "nbody": "AllPairsPowerLaw (α = −1), each of the n(n − 1)/2 pairs once, in parallel, beside PowerLaw on an "
    "explicit list of the same pairs.",
    "memory": "Peak resident set (VmHWM) of a fresh process that builds the system and takes 3 steps.",
    "startup": "``potentia run rope --steps 10`` in a fresh process, with an empty Numba cache (compilation) and "
    "with a warm one.",
    "hair-100k": "100,000 strands of 32 points (3.2 million particles), one implicit step at dt = 1/240 s: the strand "
    "solver beside the general path, each in a fresh process.",
    "hair-16": "10,000 strands of 16 points: the strand solver beside the general path.",
    "hair-scene": "The built-in ``hair`` scene, warm: the strand solver beside the general path.",
    "strand-scaling": "Strands of 32 points from 10⁴ to 3.2 · 10⁶ particles: the strand solver beside the general "
    "path.",
}


def num(value: float, digits: int = 3) -> str:
    """``value`` to ``digits`` significant digits, with thousands separators (1,960; 16.4; 0.313)."""
    if value == 0:
        return "0"
    if abs(value) >= 10**digits:
        return f"{round(value):,}"
    text = f"{value:.{digits}g}"
    if "e" in text:  # below 10^-4
        return text
    whole, _, frac = text.partition(".")
    return f"{int(whole):,}" + (f".{frac}" if frac else "")


def ms(seconds: float) -> str:
    return num(seconds * 1e3)


def _cloth(r: dict) -> list[str]:
    p = r["potentia_steps_per_s"]
    rows = [["potentia", num(p), "1"]]
    for key, label in (("numba_serial_steps_per_s", "plain serial Numba loop"),
                       ("warp_cpu_steps_per_s", "Warp CPU backend, float32"),
                       ("numpy_steps_per_s", "NumPy vectorised (bincount)")):  # fmt: skip
        if key in r:
            rows.append([label, num(r[key]), num(p / r[key])])
    return [f"{r['particles']:,} particles, {r['springs']:,} springs, dt = {r['dt']:g} s; potentia steps "
            f"{num(r['springs_per_s'] / 1e6)} million springs per second, and its positions match the serial "
            f"loop's to {r['max_position_difference_vs_serial_m']:.1e} m after 10 steps.", ""] + list_table(
        ["implementation", "steps/s", "potentia / this"], rows)  # fmt: skip


def _implicit(r: dict) -> list[str]:
    solver = r["solver"] + (f", {r['cg_iterations']} iterations" if "cg_iterations" in r else "")
    rows = [["one implicit step", ms(r["step_s"]), literal(solver)],
            ["forces and Jacobians, one evaluation", ms(r["forces_and_jacobians_s"]), ""]]  # fmt: skip
    if "solve_s" in r:
        rows.append(["the linear solve alone", ms(r["solve_s"]), literal(r["solve_method"])])
    return [f"{r['particles']:,} particles; the step costs {num(r['step_over_evaluation'], 2)} evaluations.", ""] + (
        list_table(["what", "time (ms)", "solver"], rows))  # fmt: skip


def _scaling(r: dict) -> list[str]:
    rows = [[f"{row['particles']:,}", ms(row["step_s"]), ms(row["forces_and_jacobians_s"]),
             num(row["step_over_evaluation"], 2), literal(row["solver"])] for row in r["rows"]]  # fmt: skip
    fit = r["fitted_exponent"]
    return list_table(["particles", "step (ms)", "forces and Jacobians (ms)", "step / evaluation", "solver"], rows) + [
        f"Fitted exponent of time against particles: {fit['step_s']:.2f} for the step, "
        f"{fit['forces_and_jacobians_s']:.2f} for the evaluation (1 is linear).", ""]  # fmt: skip


def _nbody(r: dict) -> list[str]:
    rows = [[f"{row['bodies']:,}", f"{row['pairs']:,}", num(row["force_evaluations_per_s"]),
             num(row["pairs_per_s"] / 1e6), num(row["pair_list_pairs_per_s"] / 1e6)] for row in r["rows"]]  # fmt: skip
    return list_table(["bodies", "pairs", "evaluations/s", "million pairs/s", "PowerLaw on a pair list "
                       "(million pairs/s)"], rows)  # fmt: skip


def _memory(r: dict) -> list[str]:
    rows = [[name, f"{row['particles']:,}", num(row["peak_rss_mib"]), num(row["peak_bytes_per_particle"] / 1024),
             num(row["bytes_per_particle_above_import"] / 1024)] for name, row in r.items()]  # fmt: skip
    return list_table(["system", "particles", "peak (MiB)", "KiB per particle", "KiB per particle above the "
                       "import"], rows)  # fmt: skip


def _startup(r: dict) -> list[str]:
    return list_table(["Numba cache", "wall time (s)"], [["empty (every kernel compiles)", num(r["cold_cache_s"])],
                                                          ["warm", num(r["warm_cache_s"])]])  # fmt: skip


_PATHS = (("strands", "strand solver"), ("general", "general path"))


def _strands(r: dict) -> list[str]:
    rows = []
    for key, label in _PATHS:
        row = r[key]
        if "step_s" in row:
            rows.append([label, literal(row["solver"]), num(row["step_s"]), num(row["steps_per_s"]),
                         num(row["us_per_particle_step"]), num(row["peak_kib_per_particle"]),
                         num(row["first_step_s"])])  # fmt: skip
        else:
            rows.append([label, literal(row["solver"]), "", num(row["steps_per_s"]), "", "", ""])
    header = ["path", "solver", "step (s)", "steps/s", "µs per particle-step", "peak KiB per particle",
              "first step (s)"]  # fmt: skip
    if all(not cell for row in rows for cell in row[4:]):
        header, rows = header[:2] + header[3:4], [row[:2] + row[3:4] for row in rows]
    first = r["strands"]
    size = f"{first['particles']:,} particles" + (
        f" ({first['strands']:,} strands of {first['points']} points)" if "strands" in first else "")  # fmt: skip
    more = f", {num(r['memory_ratio'], 2)}× less memory" if "memory_ratio" in r else ""
    return [f"{size}: the strand solver is {num(r['speedup'], 2)}× faster{more}.", ""] + list_table(header, rows)


def _strand_scaling(r: dict) -> list[str]:
    rows = []
    for s, g in zip(r["rows"]["strands"], r["rows"]["general"], strict=True):
        rows.append([f"{s['particles']:,}", ms(s["step_s"]), num(s["us_per_particle_step"]), ms(g["step_s"]),
                     literal(g["solver"]), num(g["step_s"] / s["step_s"], 2)])  # fmt: skip
    fit = r["fitted_exponent"]
    return list_table(["particles", "strand solver (ms)", "µs per particle-step", "general path (ms)",
                       "general solver", "ratio"], rows) + [  # fmt: skip
        f"Fitted exponent of time against particles: {fit['strands']:.2f} for the strand solver, "
        f"{fit['general']:.2f} for the general path.", ""]  # fmt: skip


def _values(r, prefix: str = "") -> list[tuple[str, str]]:
    if isinstance(r, dict):
        return [pair for key, value in r.items() for pair in _values(value, f"{prefix}{key}.")]
    if isinstance(r, list):
        return [pair for i, value in enumerate(r) for pair in _values(value, f"{prefix}{i}.")]
    return [(prefix.rstrip("."), num(r) if isinstance(r, float) else str(r))]


def _generic(r: dict) -> list[str]:
    return list_table(["value", "measured"], [[literal(k), escape(v)] for k, v in _values(r)])


#: The table of each case; any other case is listed value by value.
TABLES: dict[str, Callable[[dict], list[str]]] = {
    "cloth-100": _cloth, "cloth-1000": _cloth, "hair-10k": _implicit, "sheet-100k": _implicit,
    "scaling": _scaling, "nbody": _nbody, "memory": _memory, "startup": _startup, "hair-100k": _strands,
    "hair-16": _strands, "hair-scene": _strands, "strand-scaling": _strand_scaling,
}  # fmt: skip


def machine_lines(data: dict) -> list[str]:
    """The machines and versions the results were measured with."""
    out = []
    for key, what in (("meta", "the cases below"), ("meta_strand_cases", "the strand-solver cases ("
                      + ", ".join(c for c in STRAND_CASES if c in data["results"]) + ")")):  # fmt: skip
        m = data.get(key)
        if m:
            out.append(f"* {what}: {m['machine']} with {m['cpus']} CPUs, Python {m['python']}, NumPy "
                       f"{m['numpy']}, potentia {m['potentia']}, measured {m['date']}")  # fmt: skip
    return [*out, ""]


def case_lines(name: str, data: dict) -> list[str]:
    result = data["results"][name]
    return TABLES.get(name, _generic)(result)


def benchmarks_rst(names: list[str] | None = None, underline: str = "~", path: Path = RESULTS) -> list[str]:
    """The tables of the given cases (all, each titled, when None), as reStructuredText lines."""
    data = json.loads(Path(path).read_text())
    known = list(data["results"])
    if names is not None:
        out = []
        for name in names:
            if name == "machine":
                out += machine_lines(data)
            elif name in known:
                out += case_lines(name, data)
            else:
                raise ValueError(f"potentia-benchmarks: no case {name!r} in {path.name}; it has {', '.join(known)}")
        return out
    out = []
    for name in known:
        out += title(name, underline)
        if name in DESCRIPTIONS:
            out += [DESCRIPTIONS[name], ""]
        out += case_lines(name, data)
    return out


class BenchmarksDirective(GeneratedDirective):
    """``.. potentia-benchmarks:: [machine | CASE ...]``: benchmark tables (all, titled, by default)."""

    generate = staticmethod(benchmarks_rst)

    def depends_on(self) -> list[str]:
        return [str(RESULTS)]
