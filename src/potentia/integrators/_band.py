"""Compiled symmetric block-band matrices: accumulation, Cholesky and solves, by 3x3 blocks.

A symmetric matrix of P x P particle blocks (3x3 each) whose particle p couples
only particles p − q … p + q (q = 2 for a strand with bend triples) is held as
the blocks on and below its diagonal, row by row::

    L[p, t] = A[p, p − q + t]     (3, 3),  t = 0 … q,  L[p, q] the diagonal block

so a block row is contiguous. The Cholesky factor A = G Gᵀ (G block lower
triangular with lower triangular diagonal blocks, of the same band) overwrites
it in place. Working by 3x3 blocks keeps every inner loop at a fixed length of
3, which the compiler unrolls: for q = 2 the factorisation costs about 120
multiply-adds per particle, independent of one another within a block. These
are the kernels of the strand solver (``integrators/strands.py``), called
serially per strand on small arrays that stay in cache, so each strand's
result is the same bits on any thread.
"""

from __future__ import annotations

import math

from numba import njit

from ..terms._kernels import CONTRACT


@njit(cache=True, inline="always", fastmath=CONTRACT)
def add_block(L, q, r, c, B, scale):
    """A[r, c] += scale · B for particle blocks r >= c (block r < c: its partner A[c, r] = Bᵀ is stored instead)."""
    if r < c:
        return
    t = c - r + q
    for a in range(3):
        for b in range(3):
            L[r, t, a, b] += scale * B[a, b]


@njit(cache=True, fastmath=CONTRACT)
def symv(L, q, P, x, o, y):
    """y[:3P] = A x[o : o + 3P] for the symmetric block band A held in L."""
    for i in range(3 * P):
        y[i] = 0.0
    for p in range(P):
        for t in range(max(0, q - p), q + 1):
            c = p - q + t
            for a in range(3):
                s = 0.0
                for b in range(3):
                    s += L[p, t, a, b] * x[o + 3 * c + b]
                y[3 * p + a] += s
            if c < p:  # the block above the diagonal, A[c, p] = A[p, c]ᵀ
                for b in range(3):
                    s = 0.0
                    for a in range(3):
                        s += L[p, t, a, b] * x[o + 3 * p + a]
                    y[3 * c + b] += s


@njit(cache=True, inline="always", fastmath=CONTRACT)
def _minus_products(L, p, tp, c, tq, s):
    """s − G[p, ·] G[c, ·]ᵀ for the blocks L[p, tp] and L[c, tq], s a 9-tuple by rows."""
    A, B = L[p, tp], L[c, tq]
    a00, a01, a02 = A[0, 0], A[0, 1], A[0, 2]
    a10, a11, a12 = A[1, 0], A[1, 1], A[1, 2]
    a20, a21, a22 = A[2, 0], A[2, 1], A[2, 2]
    b00, b01, b02 = B[0, 0], B[0, 1], B[0, 2]
    b10, b11, b12 = B[1, 0], B[1, 1], B[1, 2]
    b20, b21, b22 = B[2, 0], B[2, 1], B[2, 2]
    return (
        s[0] - (a00 * b00 + a01 * b01 + a02 * b02),
        s[1] - (a00 * b10 + a01 * b11 + a02 * b12),
        s[2] - (a00 * b20 + a01 * b21 + a02 * b22),
        s[3] - (a10 * b00 + a11 * b01 + a12 * b02),
        s[4] - (a10 * b10 + a11 * b11 + a12 * b12),
        s[5] - (a10 * b20 + a11 * b21 + a12 * b22),
        s[6] - (a20 * b00 + a21 * b01 + a22 * b02),
        s[7] - (a20 * b10 + a21 * b11 + a22 * b12),
        s[8] - (a20 * b20 + a21 * b21 + a22 * b22),
    )  # fmt: skip


@njit(cache=True, fastmath=CONTRACT)
def cholesky(L, q, P, inv):
    """Factor A = G Gᵀ in place, block row by block row; the first unknown whose pivot is not > 0, or −1.

    For each block (p, c), c = p − q … p, with S = A[p, c] − Σ_k G[p, k] G[c, k]ᵀ::

        G[p, c] = S G[c, c]⁻ᵀ      (c < p)
        G[p, p] = chol(S)           (the 3x3 Cholesky factor)

    ``inv`` (3P,) receives the reciprocals of G's diagonal, so that the
    triangular solves multiply instead of divide.
    """
    for p in range(P):
        for c in range(max(0, p - q), p + 1):
            tc = c - p + q
            B = L[p, tc]
            s = (B[0, 0], B[0, 1], B[0, 2], B[1, 0], B[1, 1], B[1, 2], B[2, 0], B[2, 1], B[2, 2])
            for k in range(max(0, p - q), c):
                s = _minus_products(L, p, k - p + q, c, k - c + q, s)
            if c < p:  # G[p, c] = S G[c, c]⁻ᵀ: each row x solves x G[c, c]ᵀ = S[a]
                g = L[c, q]
                i0, i1, i2 = inv[3 * c], inv[3 * c + 1], inv[3 * c + 2]
                for a in range(3):
                    x0 = s[3 * a] * i0
                    x1 = (s[3 * a + 1] - x0 * g[1, 0]) * i1
                    x2 = (s[3 * a + 2] - x0 * g[2, 0] - x1 * g[2, 1]) * i2
                    B[a, 0] = x0
                    B[a, 1] = x1
                    B[a, 2] = x2
            else:
                d0 = s[0]
                if not (d0 > 0.0 and math.isfinite(d0)):
                    return 3 * p
                g00 = math.sqrt(d0)
                i0 = 1.0 / g00
                g10 = s[3] * i0
                g20 = s[6] * i0
                d1 = s[4] - g10 * g10
                if not (d1 > 0.0 and math.isfinite(d1)):
                    return 3 * p + 1
                g11 = math.sqrt(d1)
                i1 = 1.0 / g11
                g21 = (s[7] - g20 * g10) * i1
                d2 = s[8] - g20 * g20 - g21 * g21
                if not (d2 > 0.0 and math.isfinite(d2)):
                    return 3 * p + 2
                g22 = math.sqrt(d2)
                B[0, 0], B[0, 1], B[0, 2] = g00, 0.0, 0.0
                B[1, 0], B[1, 1], B[1, 2] = g10, g11, 0.0
                B[2, 0], B[2, 1], B[2, 2] = g20, g21, g22
                inv[3 * p], inv[3 * p + 1], inv[3 * p + 2] = i0, i1, 1.0 / g22
    return -1


@njit(cache=True, fastmath=CONTRACT)
def cholesky_solve(L, q, P, inv, b):
    """Solve G Gᵀ y = b in place (b[:3P] becomes y) with the factor and reciprocals of :func:`cholesky`."""
    for p in range(P):  # G z = b: z_p = G[p, p]⁻¹ (b_p − Σ_k G[p, k] z_k)
        r0, r1, r2 = b[3 * p], b[3 * p + 1], b[3 * p + 2]
        for k in range(max(0, p - q), p):
            B = L[p, k - p + q]
            z0, z1, z2 = b[3 * k], b[3 * k + 1], b[3 * k + 2]
            r0 -= B[0, 0] * z0 + B[0, 1] * z1 + B[0, 2] * z2
            r1 -= B[1, 0] * z0 + B[1, 1] * z1 + B[1, 2] * z2
            r2 -= B[2, 0] * z0 + B[2, 1] * z1 + B[2, 2] * z2
        g = L[p, q]
        r0 = r0 * inv[3 * p]
        r1 = (r1 - g[1, 0] * r0) * inv[3 * p + 1]
        r2 = (r2 - g[2, 0] * r0 - g[2, 1] * r1) * inv[3 * p + 2]
        b[3 * p], b[3 * p + 1], b[3 * p + 2] = r0, r1, r2
    # The back substitution has the forward one's shape with Gᵀ for G: the transposed blocks, in reverse order.
    for p in range(P - 1, -1, -1):  # Gᵀ y = z: y_p = G[p, p]⁻ᵀ (z_p − Σ_k G[k, p]ᵀ y_k)
        r0, r1, r2 = b[3 * p], b[3 * p + 1], b[3 * p + 2]
        for k in range(p + 1, min(P, p + q + 1)):
            B = L[k, p - k + q]
            y0, y1, y2 = b[3 * k], b[3 * k + 1], b[3 * k + 2]
            r0 -= B[0, 0] * y0 + B[1, 0] * y1 + B[2, 0] * y2
            r1 -= B[0, 1] * y0 + B[1, 1] * y1 + B[2, 1] * y2
            r2 -= B[0, 2] * y0 + B[1, 2] * y1 + B[2, 2] * y2
        g = L[p, q]
        r2 = r2 * inv[3 * p + 2]
        r1 = (r1 - g[2, 1] * r2) * inv[3 * p + 1]
        r0 = (r0 - g[1, 0] * r1 - g[2, 0] * r2) * inv[3 * p]
        b[3 * p], b[3 * p + 1], b[3 * p + 2] = r0, r1, r2
