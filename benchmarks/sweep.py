"""potentia sweep on local Dask workers, side by side with the same members run as sequential `potentia run`s.

    .venv/bin/python benchmarks/sweep.py                        # 8 rope members, 2 workers, table + JSON
    .venv/bin/python benchmarks/sweep.py --members 8 --steps 3000 --workers 2 --rounds 2

Each member is the built-in rope with its own stiffness. Three ways to run them, in each round:

- sequential: one ``potentia run`` process per member, one after the other (each pays its own start:
  imports and the Numba cache), as a shell loop would;
- sweep: one ``potentia sweep --workers N`` process, which starts its LocalCluster, runs the members and
  stops it: the throughput ratio is sequential / sweep, both end to end;
- warm: ``potentia.sweep.sweep`` on a LocalCluster already started and warmed (imports, JIT cache). The
  same members with ``steps=0`` (scene built, file created, first frame written, summary) measure the
  overhead per member beyond its own run: wall time x workers / members.

The machine is shared: ``ceiling`` runs two ``potentia run`` processes at once beside one alone, which
says how much of a second core this machine gave during the measurement (2.0: all of it).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
BIN = Path(sys.executable).parent
_WALL = re.compile(r"steps of [^ ]+ s with \w+ in ([0-9.]+) s wall time")


def _stiffness(members: int) -> list[float]:
    return [500.0 + 250.0 * i for i in range(members)]


def sequential(folder: Path, members: int, steps: int) -> dict:
    """Each member's scene run by its own ``potentia run`` process, one after the other."""
    from potentia.scenes import load_scene
    from potentia.sweep.members import expand

    base = load_scene("rope")
    runs = expand(base.text, base.label, {"rope.stiffness": _stiffness(members)})
    own = {}
    t0 = time.perf_counter()
    for member in runs:
        scene = folder / f"{member.name}.toml"
        scene.write_text(member.text)
        out = subprocess.run([str(BIN / "potentia"), "run", str(scene), "--steps", str(steps), "--out",
                              str(folder / member.name), "--no-preview", "--quiet"], capture_output=True, text=True,
                             check=True)  # fmt: skip
        own[member.name] = float(_WALL.search(out.stdout).group(1))
    return {"wall_s": time.perf_counter() - t0, "own_run_s": own}


def sweep_command(folder: Path, members: int, steps: int, workers: int) -> dict:
    """One ``potentia sweep --workers N`` process, end to end (its cluster's start and stop included)."""
    values = ",".join(map(str, _stiffness(members)))
    t0 = time.perf_counter()
    subprocess.run([str(BIN / "potentia"), "sweep", "rope", "--vary", f"rope.stiffness={values}", "--steps", str(steps),
                    "--workers", str(workers), "--out", str(folder), "--no-preview", "--quiet"], capture_output=True,
                   text=True, check=True)  # fmt: skip
    wall = time.perf_counter() - t0
    import pandas as pd

    df = pd.read_csv(folder / "summary.csv")
    return {"wall_s": wall, "member_wall_s": dict(zip(df["member"], df["wall_time"], strict=True))}


def warm_sweep(folder: Path, members: int, steps: int, client) -> dict:
    """``potentia.sweep.sweep`` on a started and warmed cluster: the members' time alone."""
    from potentia.sweep import sweep

    t0 = time.perf_counter()
    df = sweep("rope", {"rope.stiffness": _stiffness(members)}, out=folder, client=client, steps=steps,
               preview=False, progress=False)  # fmt: skip
    return {"wall_s": time.perf_counter() - t0, "member_wall_s": dict(zip(df["member"], df["wall_time"], strict=True))}


def ceiling(folder: Path, steps: int) -> dict:
    """Two ``potentia run`` processes at once, beside one alone: the parallelism the machine gives now."""
    from potentia.scenes import load_scene
    from potentia.sweep.members import expand

    base = load_scene("rope")
    (member,) = expand(base.text, base.label, {"rope.stiffness": [1000.0]})
    scene = folder / "ceiling.toml"
    scene.write_text(member.text)

    def run(i):
        return subprocess.Popen([str(BIN / "potentia"), "run", str(scene), "--steps", str(steps), "--out",
                                 str(folder / f"c{i}"), "--no-preview", "--quiet", "--force"], stdout=subprocess.PIPE,
                                text=True)  # fmt: skip

    alone = float(_WALL.search(run(0).communicate()[0]).group(1))
    pair = [run(1), run(2)]
    both = [float(_WALL.search(p.communicate()[0]).group(1)) for p in pair]
    return {"alone_s": alone, "pair_s": both, "parallelism": 2 * alone / max(both)}


def case_sweep(members: int = 8, steps: int = 3000, workers: int = 2, rounds: int = 1) -> dict:
    """The three ways side by side, ``rounds`` times; medians, and every round's figures."""
    from distributed import Client, LocalCluster

    rows = []
    t0 = time.perf_counter()
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0",
                           silence_logs=logging.ERROR)  # fmt: skip
    client = Client(cluster, set_as_default=False)
    try:
        with tempfile.TemporaryDirectory() as tmp:
            from potentia.sweep import sweep

            sweep("rope", {"rope.stiffness": _stiffness(workers)}, out=Path(tmp) / "warm-up", client=client, steps=10,
                  preview=False, progress=False)  # fmt: skip
            start = time.perf_counter() - t0
            for r in range(rounds):
                base = Path(tmp) / f"round{r}"
                for name in ("sequential", "sweep", "warm", "empty", "ceiling"):
                    (base / name).mkdir(parents=True)
                seq = sequential(base / "sequential", members, steps)
                cli = sweep_command(base / "sweep", members, steps, workers)
                warm = warm_sweep(base / "warm", members, steps, client)
                empty = warm_sweep(base / "empty", members, 0, client)
                top = ceiling(base / "ceiling", steps)
                own = sum(seq["own_run_s"].values())
                rows.append({
                    "sequential_s": seq["wall_s"], "sweep_s": cli["wall_s"], "warm_sweep_s": warm["wall_s"],
                    "own_runs_s": own, "throughput_ratio": seq["wall_s"] / cli["wall_s"],
                    "warm_throughput_ratio": seq["wall_s"] / warm["wall_s"],
                    "overhead_per_member_s": empty["wall_s"] * workers / members,
                    "member_wall_s": statistics.mean(warm["member_wall_s"].values()),
                    "own_run_s": own / members, "parallelism": top["parallelism"],
                })  # fmt: skip
    finally:
        client.close()
        cluster.close()
    medians = {k: statistics.median(r[k] for r in rows) for k in rows[0]}
    return {"members": members, "steps": steps, "workers": workers, "cpus": os.cpu_count(),
            "cluster_start_and_warm_up_s": start, "median": medians, "rounds": rows}  # fmt: skip


def table(r: dict) -> str:
    m = r["median"]
    return "\n".join([
        f"sweep: {r['members']} rope members x {r['steps']} steps, {r['workers']} local workers ({r['cpus']} CPUs), "
        f"median of {len(r['rounds'])} round(s)",
        f"  sequential potentia run: {m['sequential_s']:.1f} s (their own runs: {m['own_run_s']:.2f} s each)",
        f"  potentia sweep, end to end: {m['sweep_s']:.1f} s -> throughput {m['throughput_ratio']:.2f}x",
        f"  sweep on a warm cluster: {m['warm_sweep_s']:.1f} s -> throughput {m['warm_throughput_ratio']:.2f}x "
        f"(a member's wall time on its worker: {m['member_wall_s']:.2f} s)",
        f"  overhead per member beyond its own run: {m['overhead_per_member_s']:.3f} s",
        f"  parallelism the machine gave (two potentia runs at once): {m['parallelism']:.2f} of 2",
        f"  cluster start and warm-up (once): {r['cluster_start_and_warm_up_s']:.1f} s",
    ])  # fmt: skip


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--members", type=int, default=8)
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--rounds", type=int, default=1)
    args = ap.parse_args(argv)
    r = case_sweep(args.members, args.steps, args.workers, args.rounds)
    print(table(r))
    print(json.dumps(r, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
