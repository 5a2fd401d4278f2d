"""The default main job: a bundle of hair falling onto a head under gravity.

    python -m potentia.demo [--out DIR] [--duration SECONDS]

Builds :func:`potentia.scenes.hair`, checks every term's derivatives at the
initial state, runs implicit Euler, prints what it did and writes the
trajectory to ``DIR/hair_demo.npz``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from . import Simulator, __version__, check_derivatives
from .scenes import hair


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m potentia.demo", description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=Path("out"), help="output folder (default: out)")
    parser.add_argument("--duration", type=float, default=2.0, help="simulated seconds (default: 2)")
    parser.add_argument("--dt", type=float, default=1.0 / 240.0, help="time step in seconds (default: 1/240)")
    args = parser.parse_args(argv)
    if not (args.duration > 0 and args.dt > 0):
        parser.error("--duration and --dt must be > 0")

    scene = hair()
    s = scene.system
    print(f"potentia {__version__}: hair demo")
    print(f"  {scene.strands.shape[0]} strands x {scene.strands.shape[1]} points = {s.n} particles "
          f"({int(s.fixed.sum())} fixed at the roots)")  # fmt: skip
    for t in s.terms:
        print(f"  term {t!r}")
    print("derivative check at the initial state (perturbed, so that the springs are loaded):")
    rng = np.random.default_rng(0)
    report = check_derivatives(s, x=s.x + 1e-3 * rng.standard_normal(s.x.shape))
    print("  " + str(report).replace("\n", "\n  "))

    steps = int(round(args.duration / args.dt))
    sim = Simulator(s, args.dt, integrator="implicit_euler")
    start = time.perf_counter()
    traj = sim.run(steps, record_every=max(1, steps // 120))
    wall = time.perf_counter() - start
    E = traj.total_energy
    tips = traj.positions[:, scene.strands[:, -1]]
    print(f"ran {steps} implicit Euler steps of {args.dt:.4g} s ({sim.time:.3g} s simulated) "
          f"in {wall:.2f} s wall time ({steps / wall:.0f} steps/s)")  # fmt: skip
    print(f"  energy: {E[0]:.4g} J -> {E[-1]:.4g} J (dissipated {E[0] - E[-1]:.3g} J)")
    print(f"  mean tip height: {tips[0, :, 2].mean():.3f} m -> {tips[-1, :, 2].mean():.3f} m")
    inside = scene.head.radius - np.linalg.norm(traj.positions[-1], axis=1)
    print(f"  deepest penetration into the head: {max(inside.max(), 0.0) * 1e3:.2f} mm")

    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "hair_demo.npz"
    np.savez_compressed(
        path,
        times=traj.times,
        positions=traj.positions,
        velocities=traj.velocities,
        kinetic_energy=traj.kinetic_energy,
        potential_energy=traj.potential_energy,
        strands=scene.strands,
    )
    print(f"wrote {path} ({len(traj)} frames)")
    return 0 if report.ok else 1


if __name__ == "__main__":
    sys.exit(main())
