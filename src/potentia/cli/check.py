"""``potentia check``: every term's derivatives against central differences, at two states of a scene."""

from __future__ import annotations

import numpy as np

from ..diagnostics import check_derivatives
from ..runs import Failure
from ..scenes import load_scene
from .common import Command


def add_parser(command: Command) -> None:
    """Add the ``check`` command."""
    p = command(
        "check",
        "check every term's derivatives against central differences (exit 1 on a failure)",
        "  potentia check hair\n  potentia check my_scene.toml --seed 3\n",
    )
    p.add_argument("scene", help="a built-in scene name or a .toml file")
    p.add_argument("--seed", type=int, default=0, help="seed of the random perturbation (default: 0)")


def cmd_check(args) -> int:
    scene = load_scene(args.scene, {"seed": args.seed})  # validates the seed with the scene's
    s = scene.system
    rng = np.random.default_rng(scene.seed)
    extent = float(np.ptp(s.x, axis=0).max()) or 1.0
    perturbed = s.x + 1e-3 * extent * rng.standard_normal(s.x.shape)
    velocities = 0.1 * rng.standard_normal(s.x.shape)
    velocities[s.fixed] = 0.0
    ok, failed = True, []
    for title, x, v in (("initial state", None, None), ("perturbed state", perturbed, velocities)):
        try:
            report = check_derivatives(s, x=x, v=v, seed=scene.seed)
        except ValueError as exc:  # a term that cannot be evaluated at all there (an overflowing constant)
            raise Failure(f"{scene.name}, {title}: the derivatives cannot be checked: {exc}") from None
        print(f"{scene.name}, {title}:")
        print("  " + str(report).replace("\n", "\n  "))
        ok &= report.ok
        failed += [f"{r.term} ({title})" for r in report.rows if not r.ok]
    print("all terms pass" if ok else "some terms FAIL")
    if not ok:
        raise Failure(f"{scene.name}: derivative check failed for {', '.join(failed)}; the report is above")
    return 0
