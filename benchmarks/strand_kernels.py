"""Where a strand-solver step goes: its pieces timed alone, on one thread, per particle.

    .venv/bin/python benchmarks/strand_kernels.py [--strands 10000] [--points 32]

Each piece is the element or band kernel the strand pass calls, looped over a
hair system's elements in a small compiled function (so the data a piece
touches is the pass's own), and timed as the minimum of several runs; the
last line is the whole pass on one thread and on every thread. Figures are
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
def _factor_and_solve(A, L, y, inv, strands, P):
    for _ in range(strands):
        for p in range(P):
            for t in range(3):
                for a in range(3):
                    for b in range(3):
                        L[p, t, a, b] = A[p, t, a, b]
        _band.cholesky(L, 2, P, inv)
        _band.cholesky_solve(L, 2, P, inv, y)


@njit
def _symv(L, x, y, strands, P):
    for s in range(strands):
        _band.symv(L, 2, P, x, 3 * P * s, y)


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
    A = np.zeros((P, 3, 3, 3))
    rng = np.random.default_rng(0)
    for p in range(P):  # a definite band: the diagonal blocks dominate
        A[p, 2] = 10.0 * np.eye(3)
        A[p, :2] = 0.1 * rng.standard_normal((2, 3, 3))
    L, y, inv = A.copy(), np.ones(3 * P), np.zeros(3 * P)
    vflat = v.reshape(-1)
    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    rows = {
        "spring: frame, force and blocks": best(
            lambda: _springs(x, v, springs._k, springs._l, springs._p0, springs._p1, springs.damping, f, tK, tD)
        ),
        "bend: frame, force and Gauss-Newton blocks": best(
            lambda: _bends(x, *bends._i, bends.stiffness, bends._cos0, bends._sin0, f, t9)
        ),
        "9 add_block per bend triple": best(lambda: _add_blocks(L, t9, bends.size, P)),
        "block Cholesky and solve (q = 2)": best(lambda: _factor_and_solve(A, L, y, inv, S, P)),
        "K v0 (symv)": best(lambda: _symv(A, vflat, y, S, P)),
    }
    plan = StrandPlan(s, True)
    rows["the whole pass, 1 thread"] = best(lambda: plan.step(s, 1 / 240))
    numba.set_num_threads(threads)
    rows[f"the whole pass, {threads} threads"] = best(lambda: plan.step(s, 1 / 240))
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
