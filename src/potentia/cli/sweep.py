"""``potentia sweep``: a scene run many times on a Dask cluster, and ``potentia sweep --plot`` of the summary."""

from __future__ import annotations

import sys
from pathlib import Path

from .common import EXIT_INTERRUPTED, Command, Failure, UsageError

EPILOG = (
    "  potentia sweep rope --vary rope.stiffness=500,1000,2000 --out sweeps/stiffness\n"
    "  potentia sweep rope --vary rope.points=20,40 --vary simulation.dt=0.005,0.0025 --zip --out sweeps/res\n"
    "  potentia sweep hair --vary hair.curl=0.0,0.01 --seeds 4 --scheduler tcp://10.0.0.5:8786 --out /shared/s\n"
    "  potentia sweep --plot sweeps/stiffness rope.stiffness max_stretch   # sweeps/stiffness/plot_....png\n"
)


def add_parser(command: Command) -> None:
    """Add the ``sweep`` command; ``command(name, help, epilog)`` makes a subparser as the other commands do."""
    p = command("sweep", "run a scene many times, varying keys and seeds, on a Dask cluster, and summarise the runs",
                EPILOG)  # fmt: skip
    p.usage = ("potentia sweep SCENE --vary KEY=V1,V2,... [--vary KEY=...] [--zip] [--seeds N] --out DIR\n"
               "                      [--workers N | --scheduler ADDRESS] [--steps N | --duration S] "
               "[--no-preview] [--quiet]\n       potentia sweep --plot DIR KEY [METRIC]")  # fmt: skip
    p.add_argument("scene", nargs="?", help="a built-in scene name or a .toml file")
    p.add_argument("--vary", action="append", default=[], metavar="KEY=V1,V2,...",
                   help="a dotted key of the scene (rope.stiffness, simulation.dt, terms.0.stiffness) and the TOML "
                   "values it takes; several --vary form their grid")  # fmt: skip
    p.add_argument("--zip", action="store_true", help="pair the --vary values element by element instead")
    p.add_argument("--seeds", type=int, default=1, metavar="N", help="run every point with seeds 0..N-1 "
                   "([simulation] seed) (default: 1, seed 0)")  # fmt: skip
    p.add_argument("--out", type=Path, metavar="DIR", help="the sweep's folder, writable by every worker "
                   "(required): DIR/<member>/<scene>.h5, DIR/summary.csv, DIR/summary.parquet")  # fmt: skip
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, metavar="N", help="worker processes of the local cluster started "
                       "for the sweep (default: one per core)")  # fmt: skip
    where.add_argument("--scheduler", metavar="ADDRESS", help="run on an existing Dask cluster, e.g. "
                       "tcp://HOST:8786 (dask scheduler, dask-jobqueue, Kubernetes)")  # fmt: skip
    length = p.add_mutually_exclusive_group()
    length.add_argument("--steps", type=int, help="number of steps of every member (replaces the scene's)")
    length.add_argument("--duration", type=float, help="simulated seconds of every member (replaces the scene's)")
    p.add_argument("--no-preview", action="store_true", help="write no animations and no energy plots")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--plot", nargs="+", metavar=("DIR", "KEY"),
                   help="DIR KEY [METRIC]: draw METRIC (default: total_energy) of a finished sweep against its "
                   "varied KEY, as a PNG in DIR")  # fmt: skip


def cmd_sweep(args) -> int:
    """Run the sweep, or draw its plot; exit 0 when every member is done, 1 when some failed."""
    from ..sweep.members import SweepError

    try:
        return _plot(args) if args.plot is not None else _sweep(args)
    except SweepError as exc:
        raise UsageError(f"potentia sweep: {exc}") from None


def _plot(args) -> int:
    from ..sweep.cluster import require
    from ..sweep.members import SweepError
    from ..sweep.plot import DEFAULT_METRIC, plot

    given = [args.scene, *args.vary, args.out, args.workers, args.scheduler, args.steps, args.duration]
    if any(v not in (None, []) for v in given):
        raise SweepError("--plot DIR KEY [METRIC] takes no scene and no other options")
    if not 2 <= len(args.plot) <= 3:
        raise SweepError(f"--plot takes DIR KEY [METRIC], got {len(args.plot)} argument(s)")
    require(("pandas",))
    folder, key, *metric = args.plot
    print(f"wrote {plot(Path(folder), key, metric[0] if metric else DEFAULT_METRIC)}")
    return 0


def _sweep(args) -> int:
    from ..sweep.cluster import require
    from ..sweep.driver import sweep
    from ..sweep.members import SweepError, parse_vary

    if args.scene is None:
        raise SweepError("name a scene (a built-in name or a .toml file) to sweep, or --plot DIR KEY [METRIC]")
    if args.out is None:
        raise SweepError("--out DIR is required: the folder of the members and the summary")
    vary = {}
    for text in args.vary:
        key, values = parse_vary(text)
        if key in vary:
            raise SweepError(f"--vary {key} is given twice; list all its values in one --vary {key}=V1,V2,...")
        vary[key] = values
    require()

    def echo(line: str) -> None:
        print(line, file=sys.stderr, flush=True)

    try:
        df = sweep(args.scene, vary, seeds=args.seeds, out=args.out, zip=args.zip, steps=args.steps,
                   duration=args.duration, workers=args.workers, scheduler=args.scheduler,
                   preview=not args.no_preview, progress=not args.quiet and sys.stderr.isatty(),
                   echo=echo)  # fmt: skip
    except KeyboardInterrupt:
        print(f"potentia sweep: interrupted; the members not done resume from their files when the same command "
              f"runs again (summary so far: {args.out / 'summary.csv'})", file=sys.stderr)  # fmt: skip
        return EXIT_INTERRUPTED
    done = int((df["status"] == "done").sum())
    failed = df[df["status"] != "done"]
    print(f"sweep of {args.scene}: {len(df)} members, {done} done, {len(failed)} not done; wrote "
          f"{args.out / 'summary.csv'}, {args.out / 'summary.parquet'}")  # fmt: skip
    for _, row in failed.iterrows():
        print(f"  {row['status']}: {row['member']}: {row['reason']}")
    if len(failed):
        first = failed.iloc[0]
        raise Failure(f"{len(failed)} of {len(df)} members did not complete (first: {first['member']}: "
                      f"{first['reason']}); the others are done, see {args.out / 'summary.csv'}")  # fmt: skip
    return 0
