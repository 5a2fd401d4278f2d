"""The Lennard-Jones liquid: potentia's ``LennardJones`` against LAMMPS on the same atoms, JSON on stdout.

    .venv/bin/python benchmarks/lj.py                                  # 32,000 atoms; memory at 10⁶ atoms
    .venv/bin/python benchmarks/lj.py --steps 100 --rounds 3 --memory-cells 0   # no memory case
    .venv/bin/python benchmarks/lj.py --yardstick none                 # without today's kernels beside

LAMMPS's "in.lj" benchmark in reduced units (ε = σ = m = 1): 32,000 atoms on an fcc lattice
at ρ* = 0.8442 (20³ unit cells) with velocities at T* = 1.44, ``pair_style lj/cut 2.5``
(unshifted), ``neighbor 0.3 bin``, ``neigh_modify delay 0 every 1 check yes``, ``fix nve``,
``timestep 0.005``, on one MPI rank. potentia steps the same atoms (LAMMPS's positions and
velocities, taken from it after ``velocity``) with ``LennardJones(cutoff=2.5, skin=0.3)`` in a
periodic box and ``Simulator(s, 0.005, "verlet")``. Rounds alternate LAMMPS, potentia on one
Numba thread and potentia on two, each ``--steps`` steps continuing its own trajectory, after a
warm-up (compilation, LAMMPS's setup); steps per second are the medians over the rounds (the
best are given too: the machine is shared). The 2-thread speedup is the ratio of those medians,
and is also given round by round, and from 20 pairs of 10-step runs on 1 and 2 threads back
to back (``interleaved``), whose ratios the machine's drifts move least. Beside each round and
each pair, a probe of perfectly parallel arithmetic (:mod:`machine`) measures the 2-thread speedup
the machine itself gives at that moment, which on these shared machines falls to about 1.5 in some
periods. The share of neighbour builds is the time in
``LennardJones`` builds over the wall time of the timed steps. The memory per atom is the peak
resident set of a fresh process that builds and steps ``--memory-cells``³ × 4 atoms (63³ × 4 =
1,000,188) a few steps, over the atom count, in KiB.

LAMMPS comes from PyPI (``pip install lammps mpich``, the ``bench`` extra); its library needs
``libmpi.so.12``, which the mpich wheel installs under ``sys.prefix/lib``: it is loaded first,
with RTLD_GLOBAL. Without LAMMPS the potentia figures are measured alone on their own fcc
lattice, and the reason is reported.

**The yardstick.** The same atoms are also stepped by ``LennardJones`` of the yardstick commit
(``yardstick_tree.BASELINE``: the kernels before issue 24's), in a child process that imports
potentia from that commit's ``src`` (:mod:`yardstick_tree`) and steps on command, so that its
rounds alternate with the others in the same run; ``ratio_1_thread_to_yardstick`` is this tree's
steps per second over its own.

Targets (issue 24): one thread at least 1.2x LAMMPS's steps per second on one core, two threads
at least 1.8x one, builds at most 15 % of the step; at most 1 KiB per atom at 10⁶ atoms.
"""

from __future__ import annotations

import argparse
import ctypes
import json
import os
import re
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import machine  # noqa: E402
import yardstick_tree  # noqa: E402

DENSITY = 0.8442
TEMPERATURE = 1.44
CUTOFF = 2.5
SKIN = 0.3
DT = 0.005


def lattice(cells: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x, v, box) of cells³ fcc unit cells at ρ* and T* from the scenes' own generator (when LAMMPS is absent)."""
    from potentia.scenes import generators

    st = generators.lattice("fcc", cells=(cells,) * 3, density=DENSITY, temperature=TEMPERATURE, seed=87287)
    return st.positions, st.velocities, st.box


# -- LAMMPS ------------------------------------------------------------------------------------
def load_lammps():
    """``lammps.lammps``, with the mpich wheel's libmpi.so.12 loaded first; or raise with what failed."""
    candidates = [
        Path(sys.prefix) / "lib" / "libmpi.so.12",
        *Path(sys.prefix).glob("lib/python*/site-packages/**/libmpi.so.12"),
    ]
    found = [p for p in candidates if p.exists()]
    if found:
        ctypes.CDLL(str(found[0]), mode=ctypes.RTLD_GLOBAL)
    from lammps import lammps

    return lammps


class Lammps:
    """LAMMPS's in.lj on one rank, driven through its Python module; timings from its own log."""

    SCRIPT = f"""units lj
atom_style atomic
lattice fcc {DENSITY}
region box block 0 {{cells}} 0 {{cells}} 0 {{cells}}
create_box 1 box
create_atoms 1 box
mass 1 1.0
velocity all create {TEMPERATURE} 87287 loop geom
pair_style lj/cut {CUTOFF}
pair_coeff 1 1 1.0 1.0 {CUTOFF}
neighbor {SKIN} bin
neigh_modify delay 0 every 1 check yes
fix 1 all nve
timestep {DT}"""

    def __init__(self, cells: int) -> None:
        lammps = load_lammps()
        self.log = Path(tempfile.mkdtemp()) / "log.lammps"
        self.lmp = lammps(cmdargs=["-screen", "none", "-log", str(self.log), "-nocite"])
        for line in self.SCRIPT.format(cells=cells).splitlines():
            self.lmp.command(line)
        self.version = self.lmp.version()
        self.started = False
        self.builds = 0  # LAMMPS's count of builds, which runs with "pre no" do not reset

    def atoms(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(positions, velocities, box edges) of the atoms, ordered by atom id."""
        n = self.lmp.extract_global("nlocal")  # (the arrays may hold ghost atoms after it)
        ids = np.array(self.lmp.numpy.extract_atom("id")[:n], dtype=np.int64)
        order = np.argsort(ids)
        x = np.array(self.lmp.numpy.extract_atom("x")[:n], dtype=np.float64)[order]
        v = np.array(self.lmp.numpy.extract_atom("v")[:n], dtype=np.float64)[order]
        lo, hi = self.lmp.extract_box()[:2]
        return np.ascontiguousarray(x), np.ascontiguousarray(v), np.array(hi) - np.array(lo)

    def forces_and_energy(self) -> tuple[np.ndarray, float]:
        """LAMMPS's forces (ordered by atom id) and total potential energy at the current state (``run 0``)."""
        self.lmp.command("run 0")
        n = self.lmp.extract_global("nlocal")
        ids = np.array(self.lmp.numpy.extract_atom("id")[:n], dtype=np.int64)
        f = np.array(self.lmp.numpy.extract_atom("f")[:n], dtype=np.float64)[np.argsort(ids)]
        return f, float(self.lmp.get_thermo("pe")) * len(ids)  # lj units: thermo is per atom

    def run(self, steps: int) -> dict:
        """Take ``steps`` steps; wall time, and LAMMPS's loop time, pair and neighbour times and builds."""
        command = f"run {steps}" if not self.started else f"run {steps} pre no post yes"
        t = time.perf_counter()
        self.lmp.command(command)
        wall = time.perf_counter() - t
        self.started = True
        text = self.log.read_text().split("Loop time")[-1]
        out = {"wall_s": wall, "steps": steps}
        m = re.search(r"^\s*of ([0-9.eE+-]+) on (\d+) procs", text, re.M)
        if m:
            out["loop_s"] = float(m.group(1))
        for section in ("Pair", "Neigh"):
            m = re.search(rf"^{section}\s*\|\s*([0-9.eE+-]+)", text, re.M)
            if m:
                out[f"{section.lower()}_s"] = float(m.group(1))
        m = re.search(r"Neighbor list builds = (\d+)", text)
        if m:
            count = int(m.group(1))
            out["builds"] = count - self.builds if command.endswith("post yes") else count
            self.builds = count
        m = re.search(r"(\d+) MPI tasks x (\d+) OpenMP threads", text)
        if m:
            out["ranks"], out["omp_threads"] = int(m.group(1)), int(m.group(2))
        return out


# -- potentia -----------------------------------------------------------------------------------
def potentia_system(x: np.ndarray, v: np.ndarray, box: np.ndarray):
    import potentia as pt
    from potentia.terms.cutoff import LennardJones

    s = pt.ParticleSystem(x, v, box=box)
    lj = s.add(LennardJones(epsilon=1.0, sigma=1.0, cutoff=CUTOFF, skin=SKIN))
    return s, lj, pt.Simulator(s, DT, "verlet")


def potentia_run(sim, lj, steps: int, threads: int) -> dict:
    import numba

    numba.set_num_threads(threads)
    b0, s0 = lj.builds, lj.build_seconds
    t = time.perf_counter()
    sim.step(steps)
    wall = time.perf_counter() - t
    return {"wall_s": wall, "steps": steps, "builds": lj.builds - b0, "build_s": lj.build_seconds - s0}


class Yardstick:
    """The yardstick commit's ``LennardJones`` on the same atoms, in a child process that steps on command.

    The child (``--yardstick-child``) imports potentia from ``src`` (:func:`yardstick_tree.environment`),
    builds the system from the atoms written to a temporary ``.npz`` file, takes ``warmup`` steps
    (compilation, or its Numba cache), and then answers each line ``steps threads`` on its stdin
    with one JSON line of :func:`potentia_run`, continuing its own trajectory.
    """

    def __init__(self, src: Path, x: np.ndarray, v: np.ndarray, box: np.ndarray, warmup: int) -> None:
        self.atoms = Path(tempfile.mkdtemp()) / "atoms.npz"
        np.savez(self.atoms, x=x, v=v, box=box)
        self.errors = self.atoms.with_name("stderr.txt").open("w+")  # a file, not a pipe that could fill and block
        cmd = [sys.executable, str(Path(__file__).resolve()), "--yardstick-child", str(self.atoms), "--warmup",
               str(warmup)]  # fmt: skip
        self.proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self.errors, text=True,
                                     env=yardstick_tree.environment(src))  # fmt: skip
        self.info = self._read()

    def _read(self) -> dict:
        line = self.proc.stdout.readline()
        if not line:
            self.errors.seek(0)
            raise RuntimeError(f"the yardstick's child exited: {self.errors.read().strip()[-400:]}")
        return json.loads(line)

    def run(self, steps: int, threads: int) -> dict:
        self.proc.stdin.write(f"{steps} {threads}\n")
        self.proc.stdin.flush()
        return self._read()

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.stdin.close()
            self.proc.wait(timeout=60)
        self.errors.close()
        for path in (self.atoms, self.atoms.with_name("stderr.txt")):
            path.unlink(missing_ok=True)
        self.atoms.parent.rmdir()


def yardstick_child(atoms: str, warmup: int) -> None:
    """In this process (potentia from the yardstick's ``src``): step the atoms on command (see :class:`Yardstick`)."""
    import potentia as pt

    data = np.load(atoms)
    s, lj, sim = potentia_system(data["x"], data["v"], data["box"])
    sim.step(warmup)
    print(json.dumps({"potentia_src": str(Path(pt.__file__).resolve().parent.parent)}), flush=True)
    for line in sys.stdin:
        steps, threads = (int(w) for w in line.split())
        print(json.dumps(potentia_run(sim, lj, steps, threads)), flush=True)


def yardstick_src(rev: str | None) -> tuple[Path | None, str | None]:
    """(the ``src`` of commit ``rev``, None), or (None, why not); ``rev`` None or "none": no yardstick."""
    if rev is None or rev == "none":
        return None, "not asked for"
    try:
        return yardstick_tree.tree(rev), None
    except (RuntimeError, OSError, subprocess.CalledProcessError) as e:
        return None, str(e)


def summary(runs: list[dict]) -> dict:
    rates = [r["steps"] / r["wall_s"] for r in runs]
    out = {"steps_per_s": float(np.median(rates)), "best_steps_per_s": float(max(rates)), "rounds": len(runs),
           "steps_per_round": runs[0]["steps"], "steps_per_s_by_round": [float(r) for r in rates]}  # fmt: skip
    if "build_s" in runs[0]:
        out["build_share"] = float(np.median([r["build_s"] / r["wall_s"] for r in runs]))
        out["builds_per_step"] = float(sum(r["builds"] for r in runs) / sum(r["steps"] for r in runs))
        out["ms_per_build"] = float(1e3 * sum(r["build_s"] for r in runs) / max(1, sum(r["builds"] for r in runs)))
    elif "loop_s" in runs[0]:
        out["loop_steps_per_s"] = float(np.median([r["steps"] / r["loop_s"] for r in runs]))
        if "neigh_s" in runs[0]:
            out["neigh_share"] = float(np.median([r["neigh_s"] / r["loop_s"] for r in runs]))
        if "builds" in runs[0]:
            out["builds_per_step"] = float(sum(r["builds"] for r in runs) / sum(r["steps"] for r in runs))
        for key in ("ranks", "omp_threads"):
            if key in runs[0]:
                out[key] = runs[0][key]
    return out


def speed(cells: int, steps: int, rounds: int, warmup: int, yardstick: str | None = yardstick_tree.BASELINE) -> dict:
    """Steps per second of LAMMPS, this tree (1 and 2 threads) and the ``yardstick`` commit, rounds alternating."""
    import numba

    threads = numba.get_num_threads()
    result: dict = {"atoms": 4 * cells**3, "density": DENSITY, "temperature": TEMPERATURE, "cutoff": CUTOFF,
                    "skin": SKIN, "dt": DT, "numba_threading_layer": None}  # fmt: skip
    try:
        lmp = Lammps(cells)
        x, v, box = lmp.atoms()
        result["lammps_version"] = lmp.version
        result["same_atoms"] = "LAMMPS's positions and velocities after `velocity all create 1.44 87287 loop geom`"
    except Exception as exc:  # noqa: BLE001 - any failure to load or run LAMMPS is reported, not fatal
        lmp = None
        result["lammps_error"] = f"{type(exc).__name__}: {exc}"
        x, v, box = lattice(cells)
    s, lj, sim = potentia_system(x, v, box)
    sim.step(warmup)  # compilation (or the Numba cache), the first builds
    if lmp is not None:
        lmp.run(warmup)
        # the same energy and forces: potentia at LAMMPS's atoms after the warm-up (off the lattice, where all vanish)
        f_lammps, U_lammps = lmp.forces_and_energy()
        check, _, _ = potentia_system(*lmp.atoms())
        f = check.forces()
        result["agreement_with_lammps"] = {
            "energy_relative": abs(check.potential_energy() / U_lammps - 1.0),
            "force_max_abs_over_max": float(np.abs(f - f_lammps).max() / np.abs(f_lammps).max()),
        }
        del check, f, f_lammps
    yard = None
    src, why = yardstick_src(yardstick)
    if src is not None:
        try:
            yard = Yardstick(src, x, v, box, warmup)
            result["yardstick"] = {"commit": yardstick, **yard.info}
        except (RuntimeError, OSError, ValueError) as exc:
            why = str(exc)
    if yard is None:
        result["yardstick_error"] = why
    runs: dict[str, list] = {"lammps": [], "potentia_1_thread": [], "potentia_2_threads": [],
                             "yardstick_1_thread": [], "yardstick_2_threads": []}  # fmt: skip
    probes: list[float] = []  # the machine's own 2-thread speedup, probed before and after each round's potentia runs
    if threads >= 2:
        machine.warm()
    try:
        for _ in range(rounds):
            if lmp is not None:
                runs["lammps"].append(lmp.run(steps))
            if threads >= 2:
                probes.append(machine.speedup())
            runs["potentia_1_thread"].append(potentia_run(sim, lj, steps, 1))
            if yard is not None:
                runs["yardstick_1_thread"].append(yard.run(steps, 1))
            if threads >= 2:
                runs["potentia_2_threads"].append(potentia_run(sim, lj, steps, 2))
                probes[-1] = 0.5 * (probes[-1] + machine.speedup())
                if yard is not None:
                    runs["yardstick_2_threads"].append(yard.run(steps, 2))
    finally:
        numba.set_num_threads(threads)
        if yard is not None:
            yard.close()
    result["numba_threading_layer"] = numba.threading_layer()
    for key, rs in runs.items():
        if rs:
            result[key] = summary(rs)
    one = result["potentia_1_thread"]["steps_per_s"]
    if "lammps" in result:
        result["ratio_1_thread_to_lammps"] = one / result["lammps"]["steps_per_s"]
        result["ratio_1_thread_to_lammps_best"] = (result["potentia_1_thread"]["best_steps_per_s"]
                                                   / result["lammps"]["best_steps_per_s"])  # fmt: skip
    for k in ("1_thread", "2_threads"):
        if f"yardstick_{k}" in result and f"potentia_{k}" in result:
            result[f"ratio_{k}_to_yardstick"] = (result[f"potentia_{k}"]["steps_per_s"]
                                                 / result[f"yardstick_{k}"]["steps_per_s"])  # fmt: skip
    if "potentia_2_threads" in result:
        result["speedup_2_threads"] = result["potentia_2_threads"]["steps_per_s"] / one
        result["speedup_2_threads_best"] = (result["potentia_2_threads"]["best_steps_per_s"]
                                            / result["potentia_1_thread"]["best_steps_per_s"])  # fmt: skip
        # each round's two runs are seconds apart: their ratio is less exposed to the machine's slower drifts
        pairs = zip(result["potentia_2_threads"]["steps_per_s_by_round"],
                    result["potentia_1_thread"]["steps_per_s_by_round"], strict=True)  # fmt: skip
        result["speedup_2_threads_by_round"] = [two / one_ for two, one_ in pairs]
        result["speedup_2_threads_paired"] = float(np.median(result["speedup_2_threads_by_round"]))
        result["machine_speedup_by_round"] = [round(q, 3) for q in probes]
    if threads >= 2:
        result["interleaved"] = interleaved(sim, lj, pairs=20, steps=10)
    result["kernels"] = kernels(s, lj, rounds=max(5, rounds), threads=threads)
    T = float(np.einsum("ij,ij->", s.v, s.v) / (3 * (s.n - 1)))
    result["temperature_at_end"] = T
    return result


def interleaved(sim, lj, pairs: int, steps: int) -> dict:
    """The 2-thread speedup from ``pairs`` pairs of short runs (``steps`` steps on 1 thread, then on 2), back to back.

    Each pair's two runs are a fraction of a second apart, so that the machine's slower
    drifts in speed (it is shared) cancel in their ratio; the median of the ratios. Each pair
    is bracketed by two probes of what the machine gives a second thread at that moment
    (:mod:`machine`): ``machine_speedup`` is the median of the probes' mean speedups,
    ``relative_to_machine`` the median of each pair's speedup over its probes', and
    ``where_machine_scales`` the median speedup of the pairs whose two probes both reached
    ``machine.TWO_CORES`` (the machine gave two whole cores then), with their count;
    ``machine_speedup_latency_bound`` is the median of the latency probe, taken after each pair.
    """
    import numba

    threads = numba.get_num_threads()
    machine.warm()
    ratios, probes, chains = [], [], []
    try:
        for _ in range(pairs):
            before = machine.speedup()
            one, two = potentia_run(sim, lj, steps, 1), potentia_run(sim, lj, steps, 2)
            after = machine.speedup()
            ratios.append(one["wall_s"] / two["wall_s"])
            probes.append((before, after))
            chains.append(machine.speedup(latency=True))
    finally:
        numba.set_num_threads(threads)
    ratios, probes = np.array(ratios), np.array(probes)
    whole = (probes >= machine.TWO_CORES).all(axis=1)
    out = {"pairs": pairs, "steps_per_run": steps, "speedup_2_threads": float(np.median(ratios)),
           "quartiles": [float(q) for q in np.percentile(ratios, [25, 75])],
           "speedups_by_pair": [round(float(r), 3) for r in ratios],
           "machine_speedups_by_pair": [[round(float(q), 3) for q in p] for p in probes],
           "machine_speedup": float(np.median(probes.mean(axis=1))),
           "relative_to_machine": float(np.median(ratios / probes.mean(axis=1))),
           "pairs_where_machine_scales": int(whole.sum()),
           "machine_speedup_latency_bound": float(np.median(chains))}  # fmt: skip
    if whole.any():
        out["where_machine_scales"] = float(np.median(ratios[whole]))
    return out


def kernels(s, lj, rounds: int, threads: int) -> dict:
    """The term's force evaluation and list build alone at the final state, best of ``rounds``, 1 and 2 threads.

    Less exposed to the machine's other load than whole steps (one or two parallel
    regions each, not a dozen): what the kernels themselves gain from a second thread.
    """
    import numba

    lst = lj._list
    out: dict = {}
    times = {(what, k): [] for what in ("forces", "build") for k in (1, 2)}
    try:
        for _ in range(rounds):
            for k in (1, 2) if threads >= 2 else (1,):
                numba.set_num_threads(k)
                t = time.perf_counter()
                lj._evaluate(lst, energy=False)
                times["forces", k].append(time.perf_counter() - t)
                t = time.perf_counter()
                lst.build(s.x)
                times["build", k].append(time.perf_counter() - t)
    finally:
        numba.set_num_threads(threads)
    for (what, k), ts in times.items():
        if ts:
            out[f"{what}_ms_{k}_thread{'s' if k > 1 else ''}"] = 1e3 * min(ts)
    for what in ("forces", "build"):
        if times[what, 2]:
            out[f"{what}_speedup_2_threads"] = min(times[what, 1]) / min(times[what, 2])
    out["list_pairs_per_atom"] = lst.size / s.n
    out["slabs"] = lst.grid.slabs
    return out


# -- memory -------------------------------------------------------------------------------------
def memory_child(cells: int, steps: int) -> dict:
    """In this (fresh) process: the peak resident set of building and stepping 4 cells³ atoms."""
    import numba  # noqa: F401 - counted in the import baseline

    import potentia as pt  # noqa: F401

    base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux
    x, v, box = lattice(cells)
    n = len(x)
    s, lj, sim = potentia_system(x, v, box)
    del x, v
    t = time.perf_counter()
    sim.step(steps)
    wall = time.perf_counter() - t
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return {"atoms": n, "steps": steps, "peak_rss_mib": peak / 1024, "import_rss_mib": base / 1024,
            "kib_per_atom": peak / n, "kib_per_atom_above_import": (peak - base) / n,
            "list_pairs_per_atom": lj._list.size / n,
            "list_capacity_per_atom": lj._list.nbr.shape[0] / n, "builds": lj.builds,
            "seconds_per_step": wall / steps}  # fmt: skip


def memory(cells: int, steps: int) -> dict:
    code = [sys.executable, str(Path(__file__).resolve()), "--memory-child", str(cells), "--memory-steps", str(steps)]
    res = subprocess.run(code, capture_output=True, text=True, check=False, env=dict(os.environ))
    if res.returncode != 0:
        return {"error": res.stderr.strip().splitlines()[-1] if res.stderr.strip() else f"exit {res.returncode}"}
    return json.loads(res.stdout)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cells", type=int, default=20, help="fcc unit cells per edge (20: 32,000 atoms)")
    ap.add_argument("--steps", type=int, default=100, help="steps per timed round")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--warmup", type=int, default=20)
    ap.add_argument("--memory-cells", type=int, default=63, help="63: 1,000,188 atoms; 0: skip")
    ap.add_argument("--memory-steps", type=int, default=3)
    ap.add_argument("--yardstick", default=yardstick_tree.BASELINE,
                    help="commit whose LennardJones steps the same atoms beside this tree's (issue 24), or none")  # fmt: skip
    ap.add_argument("--memory-child", type=int, default=0, help=argparse.SUPPRESS)
    ap.add_argument("--yardstick-child", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.memory_child:
        print(json.dumps(memory_child(args.memory_child, args.memory_steps)))
        return 0
    if args.yardstick_child:
        yardstick_child(args.yardstick_child, args.warmup)
        return 0
    result = {"lj": speed(args.cells, args.steps, args.rounds, args.warmup, args.yardstick)}
    if args.memory_cells:
        result["memory"] = memory(args.memory_cells, args.memory_steps)
    result["cpus"] = os.cpu_count()
    result["load_average"] = os.getloadavg()
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
