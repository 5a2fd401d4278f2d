"""The cost of :class:`~potentia.terms.hair_interaction.HairInteraction` inside an implicit hair step.

    .venv/bin/python benchmarks/hair_interaction.py                   # 10,000 strands of 16 points, JSON
    .venv/bin/python benchmarks/hair_interaction.py --cell-size 0.02 --strands 1000

Two copies of one hair system (``generators.hair`` of human hair, ``pt.StrandMaterial()``,
with a sphere head, gravity and drag) are stepped side by side in this process with
implicit Euler at dt = 1/240 s on the strand solver, one of them with the grid interaction
(friction and repulsion both on). Steps of the two alternate, round by round, so that both
see the same machine; the step time is the median of the timed steps, after two warm-up
steps (compilation from the cache, the strand plan). The term's share is the time spent in
its ``add_forces`` and ``add_jacobians(definite=True)`` during the timed steps of the copy
with the term, over that copy's step time; it is also timed alone, at the final state (its
``add_forces`` on a fresh state, then ``add_jacobians``). The target: a share of at most 25 %.
The rest of the step's growth is the strand solver's generic path for a term's own blocks.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numba
import numpy as np

DT = 1.0 / 240.0
GRAVITY = 9.81


def build(strands: int, points: int, term=None):
    """The hair system: strands, head, gravity, drag (1e-6 kg/s per particle), and ``term`` if given."""
    import potentia as pt
    from potentia.scenes import generators

    s = generators.hair(strands=strands, points=points, material=pt.StrandMaterial()).system()
    s.add(pt.Gravity())
    s.add(pt.Drag(1e-6))
    if term is not None:
        s.add(term)
    return s


class _Timed:
    """Wraps a term's add_forces and add_jacobians (as instance attributes) to sum the time spent in them."""

    def __init__(self, term) -> None:
        self.seconds = 0.0
        forces, jacobians = term.add_forces, term.add_jacobians

        def add_forces(x, v, f):
            t = time.perf_counter()
            forces(x, v, f)
            self.seconds += time.perf_counter() - t

        def add_jacobians(x, v, jac, definite):
            t = time.perf_counter()
            jacobians(x, v, jac, definite)
            self.seconds += time.perf_counter() - t

        term.add_forces, term.add_jacobians = add_forces, add_jacobians


def measure(strands: int, points: int, cell_size: float, friction: float, steps: int, rounds: int) -> dict:
    import warnings

    import potentia as pt
    from potentia.assembly import JacobianAccumulator
    from potentia.terms.hair_interaction import HairInteraction

    load = os.getloadavg()[0]
    probe = HairInteraction(cell_size, friction, 0.0)
    build(strands, points, probe)  # the default rest density of this hair
    rho0 = probe.rest_density
    repulsion = GRAVITY * cell_size**4 / rho0  # at 2 ρ0 a node pushes a particle with about its weight
    term = HairInteraction(cell_size, friction, repulsion)
    base, with_term = build(strands, points), build(strands, points, term)
    timer = _Timed(term)
    sims = {name: pt.Simulator(s, DT, "implicit_euler", solver="strands") for name, s in
            (("base", base), ("with", with_term))}  # fmt: skip
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the strand solver must take the term as it is
        for sim in sims.values():
            sim.step(2)
        times = {"base": [], "with": []}
        timer.seconds = 0.0
        for _ in range(rounds):
            for name, sim in sims.items():
                for _ in range(steps):
                    t = time.perf_counter()
                    sim.step()
                    times[name].append(time.perf_counter() - t)
    in_steps = timer.seconds / len(times["with"])
    # the term alone at the final state: forces on a fresh grid, then the definite blocks
    x, v = with_term.x.copy(), with_term.v.copy()
    alone, forces_only = [], []
    f = np.zeros_like(x)
    for _ in range(5 * rounds):
        t = time.perf_counter()  # add_forces builds the grid afresh; add_jacobians finds its blocks made
        term.add_forces(x, v, f)
        t1 = time.perf_counter()
        term.add_jacobians(x, v, JacobianAccumulator(with_term.n), True)
        t2 = time.perf_counter()
        forces_only.append(t1 - t)
        alone.append(t2 - t)
    g = term._grid
    base_step, with_step = float(np.median(times["base"])), float(np.median(times["with"]))
    return {
        "strands": strands,
        "points": points,
        "particles": with_term.n,
        "threads": numba.get_num_threads(),
        "cell_size_m": cell_size,
        "grid_cells": [int(c) for c in g.cd],
        "grid_nodes": int(np.prod(g.cd + 1)),
        "friction_per_s": friction,
        "repulsion": repulsion,
        "rest_density_kg_m3": rho0,
        "timed_steps": len(times["with"]),
        "step_s_without_term": base_step,
        "step_s_with_term": with_step,
        "step_ratio": with_step / base_step,
        "term_s_per_step": in_steps,
        "term_share_of_step": in_steps / with_step,
        # the rest of the difference: the strand solver's path for a term's own blocks (gathering them, adding
        # them into the bands) and its forces
        "other_added_s_per_step": with_step - base_step - in_steps,
        "term_alone_s": float(np.median(alone)),
        "term_alone_add_forces_s": float(np.median(forces_only)),
        "term_alone_share_of_step": float(np.median(alone)) / with_step,
        "solver": sims["with"].integrator.last_solver,
        "load_average_1min": [load, os.getloadavg()[0]],  # before and after: the machine is shared
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--strands", type=int, default=10000)
    ap.add_argument("--points", type=int, default=16)
    ap.add_argument("--cell-size", type=float, default=0.01, help="grid spacing h (m)")
    ap.add_argument("--friction", type=float, default=10.0, help="μ (1/s)")
    ap.add_argument("--steps", type=int, default=5, help="steps per system per round")
    ap.add_argument("--rounds", type=int, default=4)
    a = ap.parse_args()
    print(json.dumps(measure(a.strands, a.points, a.cell_size, a.friction, a.steps, a.rounds), indent=2))


if __name__ == "__main__":
    main()
