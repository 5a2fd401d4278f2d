"""Time one implicit Euler step on 100,000-particle chain- and sheet-structured systems.

    .venv/bin/python benchmarks/implicit_step.py

Prints the median over repeated steps (after a warm-up step that compiles the
kernels and caches the sparsity pattern), split into force evaluation,
Jacobian assembly and the whole step, with the solver ``auto`` chose.
"""

from __future__ import annotations

import time

import numpy as np

import potentia as pt
from potentia.integrators.implicit import ImplicitEuler


def hair(strands=3125, points=32, length=0.3):
    """Straight strands hanging from roots on a 1 m square, roots and next points fixed."""
    rng = np.random.default_rng(0)
    roots = np.c_[rng.random((strands, 2)), np.zeros(strands)]
    seg = length / (points - 1)
    x = (roots[:, None, :] + seg * np.arange(points)[None, :, None] * np.array([1.0, 0.0, 0.0])).reshape(
        -1, 3
    )
    idx = np.arange(strands * points).reshape(strands, points)
    fixed = idx[:, :2].ravel()
    s = pt.ParticleSystem(x, masses=1e-4, fixed=fixed)
    s.add(pt.Spring(np.stack([idx[:, :-1].ravel(), idx[:, 1:].ravel()], 1), 50.0, 0.01))
    s.add(pt.BendSpring(np.stack([idx[:, :-2].ravel(), idx[:, 1:-1].ravel(), idx[:, 2:].ravel()], 1), 1e-3))
    s.add(pt.Gravity())
    return s


def sheet(n=316, spacing=0.01):
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    x = np.stack([i.ravel() * spacing, j.ravel() * spacing, np.zeros(n * n)], axis=1)
    idx = np.arange(n * n).reshape(n, n)

    def link(a, b):
        return np.stack([a.ravel(), b.ravel()], 1)

    structural = np.concatenate([link(idx[:-1], idx[1:]), link(idx[:, :-1], idx[:, 1:])])
    shear = np.concatenate([link(idx[:-1, :-1], idx[1:, 1:]), link(idx[1:, :-1], idx[:-1, 1:])])
    bend = np.concatenate([link(idx[:-2], idx[2:]), link(idx[:, :-2], idx[:, 2:])])
    rng = np.random.default_rng(1)
    rest = x.copy()
    x = x + 0.1 * spacing * rng.standard_normal(x.shape)  # crumpled: full 3x3 blocks, as in a real drape
    springs = np.concatenate([structural, shear, bend])
    s = pt.ParticleSystem(x, masses=1e-4, fixed=idx[0])
    s.add(pt.Spring(springs, 20.0, 0.01, rest_length=np.linalg.norm(rest[springs[:, 0]] - rest[springs[:, 1]], axis=1)))
    s.add(pt.Gravity())
    return s


def median_time(fn, repeats):
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return float(np.median(times))


def main():
    dt = 1.0 / 240.0
    print(f"{'system':<34} {'particles':>9} {'forces':>8} {'jacobians':>9} {'step':>8}  solver")
    for name, build in (
        ("hair: 3125 strands x 32 points", hair),
        ("sheet: 316 x 316, 3 spring kinds", sheet),
    ):
        s = build()
        integrator = ImplicitEuler()
        sim = pt.Simulator(s, dt, integrator=integrator)
        sim.step()  # warm-up: JIT compilation, sparsity pattern
        t_f = median_time(s.forces, 5)
        t_j = median_time(lambda s=s: s.jacobians(definite=True), 3)
        t_s = median_time(sim.step, 3)
        solver = integrator.last_solver
        if solver == "cg":
            solver += f" ({integrator.last_iterations} iterations)"
        print(f"{name:<34} {s.n:>9} {t_f * 1e3:>6.1f}ms {t_j * 1e3:>7.1f}ms {t_s * 1e3:>6.0f}ms  {solver}")


if __name__ == "__main__":
    main()
