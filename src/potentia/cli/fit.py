"""``potentia fit``: the material fields and term parameters of a scene fitted to a recorded motion, as a table."""

from __future__ import annotations

import sys
import tomllib
from pathlib import Path

from ..fitting.simulation import NEWTON_TOL
from .common import Command, Failure, UsageError

EPILOG = (
    "  potentia fit strand.toml --data recorded.h5 --vary material.young_modulus --vary material.damping_ratio\n"
    "  potentia fit strand.toml --data recorded.h5 --vary material.young_modulus=1e9 --max-simulations 50\n"
    "  potentia fit hair --data out/hair.h5 --vary hair.material.bend_damping=0.01 --frames 20\n"
    "  potentia fit bob.toml --data out/bob.h5 --vary terms.0.stiffness=10 --vary terms.0.damping=1\n"
)


def add_parser(command: Command) -> None:
    """Add the ``fit`` command.

    Parameters
    ----------
    command : callable
        ``command(name, help, epilog)``: a subparser, as :func:`potentia.cli.build_parser` makes them.
    """
    p = command("fit", "fit a scene's material and term parameters to a recorded motion (L-BFGS-B, exact gradients)",
                EPILOG)  # fmt: skip
    p.add_argument("scene", help="a built-in scene name or a .toml file; its [simulation] dt is the fit's step")
    p.add_argument("--data", type=Path, metavar="FILE", help="the recorded trajectory (H5MD, as potentia run "
                   "writes it) whose first frame is the scene's initial state (required)")  # fmt: skip
    p.add_argument("--vary", action="append", default=[], metavar="KEY[=START]",
                   help="a key to fit: material.young_modulus, material.damping_ratio, ... (or "
                   "hair.material.FIELD, rope.material.FIELD), or terms.N.NAME (a parameter of [[terms]] #N+1), "
                   "starting from START (default: the scene's value)")  # fmt: skip
    p.add_argument("--frames", type=int, metavar="N", help="fit the first N recorded frames (default: all)")
    p.add_argument("--max-simulations", type=int, default=100, metavar="N",
                   help="the most simulations (forward run and adjoint) the fit may take (default: 100)")  # fmt: skip
    p.add_argument("--newton-tol", type=float, metavar="TOL",
                   help="relative residual of each converged backward-Euler step (default: the scene's "
                   f"[simulation] newton_tol, else {NEWTON_TOL:g})")  # fmt: skip
    p.add_argument("--quiet", action="store_true", help="no line per simulation on stderr")


def _vary(text: str) -> tuple[str, float | None]:
    key, sep, value = text.partition("=")
    key = key.strip()
    if not key:
        raise UsageError(f"potentia fit: --vary {text!r}: expected KEY or KEY=START (for example --vary "
                         "material.young_modulus=1e9)")  # fmt: skip
    if not sep:
        return key, None
    try:
        start = tomllib.loads(f"v = {value.strip()}")["v"] if value.strip() else None
    except tomllib.TOMLDecodeError:
        start = None
    if isinstance(start, bool) or not isinstance(start, int | float):
        raise UsageError(f"potentia fit: --vary {key}: the starting value {value!r} is not a number")
    return key, float(start)


def cmd_fit(args) -> int:
    """Run the fit and print its table.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line.

    Returns
    -------
    int
        0 when the fit converged.

    Raises
    ------
    UsageError
        For bad input (exit code 2), naming the argument.
    Failure
        When a simulation fails or the fit stops before converging (exit code 1, after its table).
    """
    from ..errors import SimulationError
    from ..fitting.scene import SceneFitError, fit_scene

    if args.data is None:
        raise UsageError("potentia fit: --data FILE is required: the recorded trajectory to fit")
    if not args.vary:
        raise UsageError("potentia fit: --vary KEY is required: the key(s) to fit, e.g. --vary "
                         "material.young_modulus")  # fmt: skip
    if args.frames is not None and args.frames < 1:
        raise UsageError(f"potentia fit: --frames must be >= 1, got {args.frames}")
    if args.max_simulations < 2:
        raise UsageError(f"potentia fit: --max-simulations must be >= 2, got {args.max_simulations}")
    if args.newton_tol is not None and not 0 < args.newton_tol < 1:
        raise UsageError(f"potentia fit: --newton-tol must be in (0, 1), got {args.newton_tol:g}")
    vary: dict[str, float | None] = {}
    for text in args.vary:
        key, start = _vary(text)
        if key in vary:
            raise UsageError(f"potentia fit: --vary {key} is given twice")
        vary[key] = start

    def echo(simulation: int, values: dict, loss: float) -> None:
        shown = ", ".join(f"{k.rsplit('.', 1)[1]} = {v:.6g}" for k, v in values.items())
        outcome = "failed" if loss != loss else f"loss {loss:.6g} m²"  # NaN: the simulation failed
        print(f"  simulation {simulation}: {shown}: {outcome}", file=sys.stderr, flush=True)

    try:
        result, units = fit_scene(args.scene, args.data, vary, frames=args.frames, newton_tol=args.newton_tol,
                                  max_simulations=args.max_simulations,
                                  callback=None if args.quiet else echo)  # fmt: skip
    except SimulationError as exc:
        raise Failure(f"potentia fit: {exc}") from None
    except SceneFitError as exc:
        where = {"data": "--data: ", "vary": "--vary ", "frames": "--frames: "}.get(exc.argument, "")
        raise UsageError(f"potentia fit: {where}{exc}") from None
    print(result.table(units))
    if not result.converged:
        raise Failure(f"the fit stopped before converging ({result.message}); the table shows where it was")
    return 0
