"""Where a strand-solver step goes: its pieces timed alone, on one thread, per particle.

    .venv/bin/python benchmarks/strand_kernels.py [--strands 10000] [--points 32]

Each piece is the element or band kernel the strand pass calls, looped over a
hair system's elements in a small compiled function (so the data a piece
touches is the pass's own), and timed as the minimum of several runs: the
element kernels strand by strand (a group that is not uniform), and the band
kernels on ``_band.LANES`` strands at once. The last lines are the whole pass
with every strand's elements taken one by one, then with uniform groups on the
lanes (``_strand_lanes``), on one thread and on every thread. Figures are
nanoseconds per particle, to compare with the whole step's.
"""

from __future__ import annotations

import argparse
import time

import numba
import numpy as np
from numba import njit

import potentia as pt
from potentia.integrators import _band
from potentia.integrators import strands as strand_module
from potentia.integrators.strands import StrandPlan
from potentia.scenes import generators
from potentia.terms import _bend_kernels as bk
from potentia.terms import _kernels as kern


@njit
def _springs(x, v, pk, pl, p0, p1, kd, f, tK, tD):
    for e in range(pk.shape[0]):
        i, j = pk[e], pl[e]
        frame = kern.axial_frame(x, v, i, x, v, j, kern.OPEN_SPACE)
        F0, F1, F2 = kern.axial_force_at(frame, kern.SPRING, p0[e], p1[e], kd[e])
        f[i, 0] -= F0
        f[j, 0] += F0
        kern.axial_blocks_at(frame, kern.SPRING, p0[e], p1[e], kd[e], True, tK, tD, e % 64)


@njit
def _bends(x, i0, i1, i2, k, c0, s0, f, t9):
    for e in range(i0.shape[0]):
        frame = bk.bend_frame(x, i0[e], i1[e], i2[e], kern.OPEN_SPACE)
        bk.bend_forces_at(frame, i0[e], i1[e], i2[e], k[e], c0[e], s0[e], f)
        bk.bend_blocks_gauss_newton_at(frame, k[e], c0[e], s0[e], t9, e % 64)


@njit
def _add_blocks(L, t9, m, P):
    for e in range(m):
        r = e % (P - 2)
        for al in range(3):
            for be in range(3):
                _band.add_block(L, 2, r + al, r + be, t9[e % 64, al, be], 1.0)


@njit
def _factor_and_solve(A, L, y, inv, work, first, groups, P):
    for _ in range(groups):
        for p in range(P):
            for t in range(3):
                for a in range(3):
                    for b in range(3):
                        for j in range(_band.LANES):
                            L[p, t, a, b, j] = A[p, t, a, b, j]
        _band.cholesky(L, 2, P, inv, work, first)
        _band.cholesky_solve(L, 2, P, inv, y)


@njit
def _symv(L, x, y, groups, P):
    for _ in range(groups):
        _band.symv(L, 2, P, x, y)


def best(fn, repeats=7) -> float:
    fn()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def profile(S: int, P: int) -> dict:
    """Nanoseconds per particle of each piece of a step of S strands x P points (see the module docstring)."""
    st = generators.hair(strands=S, points=P, curl=0.004)
    s = st.system()
    s.add(pt.Gravity())
    s.add(pt.Drag(2e-5))
    springs, bends = s.terms[0], s.terms[1]
    x, v, n = s.x, s.v, s.n
    f = np.zeros_like(x)
    tK, tD, t9 = np.zeros((64, 3, 3)), np.zeros((64, 3, 3)), np.zeros((64, 3, 3, 3, 3))
    W = _band.LANES
    A = np.zeros((P, 3, 3, 3, W))
    rng = np.random.default_rng(0)
    for p in range(P):  # definite bands: the diagonal blocks dominate
        A[p, 2] = 10.0 * np.eye(3)[:, :, None]
        A[p, :2] = 0.1 * rng.standard_normal((2, 3, 3, W))
    L, y, inv, u = A.copy(), np.ones((3 * P, W)), np.zeros((3 * P, W)), np.ones((3 * P, W))
    work, first, groups = np.zeros((9, W)), np.zeros(W, dtype=np.int64), -(-S // W)
    Ls = np.zeros((P, 3, 3, 3))  # one strand's band, for add_block
    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    rows = {
        "spring: frame, force and blocks": best(
            lambda: _springs(x, v, springs._k, springs._l, springs._p0, springs._p1, springs.damping, f, tK, tD)
        ),
        "bend: frame, force and Gauss-Newton blocks": best(
            lambda: _bends(x, *bends._i, bends.stiffness, bends._cos0, bends._sin0, f, t9)
        ),
        "9 add_block per bend triple": best(lambda: _add_blocks(Ls, t9, bends.size, P)),
        f"block Cholesky and solve, {W} lanes (q = 2)": best(
            lambda: _factor_and_solve(A, L, y, inv, work, first, groups, P)
        ),
        f"K v0 (symv), {W} lanes": best(lambda: _symv(A, u, y, groups, P)),
    }
    uniform = strand_module.uniform_groups
    strand_module.uniform_groups = lambda offsets, order, groups, families: np.zeros(len(groups) - 1, dtype=bool)
    try:
        apart = StrandPlan(s, True)  # no uniform group: every strand's elements one by one
    finally:
        strand_module.uniform_groups = uniform
    rows["the whole pass, strand by strand, 1 thread"] = best(lambda: apart.step(s, 1 / 240))
    plan = StrandPlan(s, True)
    rows["the whole pass, on lanes, 1 thread"] = best(lambda: plan.step(s, 1 / 240))
    numba.set_num_threads(threads)
    rows[f"the whole pass, on lanes, {threads} threads"] = best(lambda: plan.step(s, 1 / 240))
    return {"strands": S, "points": P, "particles": n, "ns_per_particle": {k: t / n * 1e9 for k, t in rows.items()}}


def table(r: dict) -> str:
    lines = [f"strand-kernels: {r['strands']} strands x {r['points']} points ({r['particles']} particles), "
             "ns per particle:"]  # fmt: skip
    lines += [f"  {label:<44} {t:7.0f}" for label, t in r["ns_per_particle"].items()]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--strands", type=int, default=10_000)
    ap.add_argument("--points", type=int, default=32)
    args = ap.parse_args(argv)
    print(table(profile(args.strands, args.points)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
