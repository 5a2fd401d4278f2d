"""Compiled symmetric block-band matrices, several side by side: accumulation, Cholesky and solves, by 3x3 blocks.

A symmetric matrix of P x P particle blocks (3x3 each) whose particle p couples
only particles p − q … p + q (q = 2 for a strand with bend triples) is held as
the blocks on and below its diagonal, row by row::

    L[p, t, :, :, j] = A_j[p, p − q + t]     (3, 3),  t = 0 … q,  L[p, q] the diagonal block

for ``LANES`` matrices A_j of the same shape at once, one per lane j: the
strand solver (``integrators/strands.py``) gives each lane a strand of its
own (structure of arrays). Every kernel below runs the arithmetic of one
matrix with the lane index innermost, on contiguous memory and without
branches, so the compiler turns it into vector instructions that work on
several strands at once; each lane's numbers are those of a matrix on its
own, whatever the other lanes hold. The kernels always run every lane (a
lane without a strand holds the identity), so that every group takes the
same vector code and a strand's result is the same bits in any group and
on any thread. The Cholesky factor A = G Gᵀ (G block lower
triangular with lower triangular diagonal blocks, of the same band)
overwrites L in place. For q = 2 the factorisation costs about 120
multiply-adds per particle and lane.
"""

from __future__ import annotations

import math

from numba import njit

from ..terms._kernels import CONTRACT

#: Matrices side by side: eight AVX-512 registers of 8 float64 lanes. A compile-time constant, so that every lane
#: loop has a known trip count; LLVM vectorises loops of 32 or more (8 it unrolls into scalar code instead).
LANES = 64


@njit(cache=True, inline="always", fastmath=CONTRACT)
def add_block(L, q, r, c, B, scale):
    """A[r, c] += scale · B for particle blocks r >= c (block r < c: its partner A[c, r] = Bᵀ is stored instead).

    ``L`` is one lane's band, ``L[..., j]`` of the layout above (or any (P, q + 1, 3, 3) array).
    """
    if r < c:
        return
    t = c - r + q
    for a in range(3):
        for b in range(3):
            L[r, t, a, b] += scale * B[a, b]


@njit(cache=True, fastmath=CONTRACT, error_model="numpy")
def symv(L, q, P, x, y):
    """y[:3P, j] = A_j x[:3P, j] for every lane j of the symmetric block bands held in L."""
    for i in range(3 * P):
        for j in range(LANES):
            y[i, j] = 0.0
    for p in range(P):
        for t in range(max(0, q - p), q + 1):
            c = p - q + t
            B = L[p, t]
            for a in range(3):
                for j in range(LANES):
                    acc = 0.0  # accumulated term by term from 0: one multiply-add each, in a fixed order
                    acc += B[a, 0, j] * x[3 * c, j]
                    acc += B[a, 1, j] * x[3 * c + 1, j]
                    acc += B[a, 2, j] * x[3 * c + 2, j]
                    y[3 * p + a, j] += acc
            if c < p:  # the block above the diagonal, A[c, p] = A[p, c]ᵀ
                for b in range(3):
                    for j in range(LANES):
                        acc = 0.0
                        acc += B[0, b, j] * x[3 * p, j]
                        acc += B[1, b, j] * x[3 * p + 1, j]
                        acc += B[2, b, j] * x[3 * p + 2, j]
                        y[3 * c + b, j] += acc


@njit(cache=True, fastmath=CONTRACT, error_model="numpy")
def cholesky(L, q, P, inv, s, first):
    """Factor every A_j = G_j G_jᵀ in place, block row by block row; first[j] the first unknown whose pivot is not > 0.

    For each block (p, c), c = p − q … p, with S = A[p, c] − Σ_k G[p, k] G[c, k]ᵀ::

        G[p, c] = S G[c, c]⁻ᵀ      (c < p)
        G[p, p] = chol(S)           (the 3x3 Cholesky factor)

    ``inv`` (3P, LANES) receives the reciprocals of G's diagonal, so that the
    triangular solves multiply instead of divide; ``s`` (9, LANES) is work
    space. ``first[j]`` is −1 where A_j is positive definite; elsewhere the
    factorisation runs on through NaNs, and lane j's factor is not to be used.
    """
    for j in range(LANES):
        first[j] = -1
    for p in range(P):
        for c in range(max(0, p - q), p + 1):
            B = L[p, c - p + q]
            for a in range(3):
                for b in range(3):
                    for j in range(LANES):
                        s[3 * a + b, j] = B[a, b, j]
            for k in range(max(0, p - q), c):
                X, Y = L[p, k - p + q], L[c, k - c + q]
                for a in range(3):
                    for b in range(3):
                        for j in range(LANES):
                            s[3 * a + b, j] = s[3 * a + b, j] - (
                                X[a, 0, j] * Y[b, 0, j] + X[a, 1, j] * Y[b, 1, j] + X[a, 2, j] * Y[b, 2, j]
                            )
            if c < p:  # G[p, c] = S G[c, c]⁻ᵀ: each row x solves x G[c, c]ᵀ = S[a]
                g = L[c, q]
                for a in range(3):
                    for j in range(LANES):
                        x0 = s[3 * a, j] * inv[3 * c, j]
                        x1 = (s[3 * a + 1, j] - x0 * g[1, 0, j]) * inv[3 * c + 1, j]
                        x2 = (s[3 * a + 2, j] - x0 * g[2, 0, j] - x1 * g[2, 1, j]) * inv[3 * c + 2, j]
                        B[a, 0, j] = x0
                        B[a, 1, j] = x1
                        B[a, 2, j] = x2
                continue
            for j in range(LANES):
                d0 = s[0, j]
                g00 = math.sqrt(d0)
                i0 = 1.0 / g00
                g10 = s[3, j] * i0
                g20 = s[6, j] * i0
                d1 = s[4, j] - g10 * g10
                g11 = math.sqrt(d1)
                i1 = 1.0 / g11
                g21 = (s[7, j] - g20 * g10) * i1
                d2 = s[8, j] - g20 * g20 - g21 * g21
                g22 = math.sqrt(d2)
                B[0, 0, j], B[0, 1, j], B[0, 2, j] = g00, 0.0, 0.0
                B[1, 0, j], B[1, 1, j], B[1, 2, j] = g10, g11, 0.0
                B[2, 0, j], B[2, 1, j], B[2, 2, j] = g20, g21, g22
                inv[3 * p, j], inv[3 * p + 1, j], inv[3 * p + 2, j] = i0, i1, 1.0 / g22
                s[0, j], s[4, j], s[8, j] = d0, d1, d2  # the pivots, for the check below
            for j in range(LANES):  # the first pivot of each lane that is not > 0 (NaN and inf included)
                if first[j] < 0:
                    for a in range(3):
                        d = s[4 * a, j]
                        if not (d > 0.0 and math.isfinite(d)):
                            first[j] = 3 * p + a
                            break


@njit(cache=True, fastmath=CONTRACT, error_model="numpy")
def cholesky_solve(L, q, P, inv, b):
    """Solve G_j G_jᵀ y = b[:, j] in place (b[:3P, j] becomes y) with the factors and reciprocals of
    :func:`cholesky`."""
    for p in range(P):  # G z = b: z_p = G[p, p]⁻¹ (b_p − Σ_k G[p, k] z_k)
        for k in range(max(0, p - q), p):
            B = L[p, k - p + q]
            for j in range(LANES):
                z0, z1, z2 = b[3 * k, j], b[3 * k + 1, j], b[3 * k + 2, j]
                b[3 * p, j] -= B[0, 0, j] * z0 + B[0, 1, j] * z1 + B[0, 2, j] * z2
                b[3 * p + 1, j] -= B[1, 0, j] * z0 + B[1, 1, j] * z1 + B[1, 2, j] * z2
                b[3 * p + 2, j] -= B[2, 0, j] * z0 + B[2, 1, j] * z1 + B[2, 2, j] * z2
        g = L[p, q]
        for j in range(LANES):
            r0 = b[3 * p, j] * inv[3 * p, j]
            r1 = (b[3 * p + 1, j] - g[1, 0, j] * r0) * inv[3 * p + 1, j]
            r2 = (b[3 * p + 2, j] - g[2, 0, j] * r0 - g[2, 1, j] * r1) * inv[3 * p + 2, j]
            b[3 * p, j], b[3 * p + 1, j], b[3 * p + 2, j] = r0, r1, r2
    # The back substitution has the forward one's shape with Gᵀ for G: the transposed blocks, in reverse order.
    for p in range(P - 1, -1, -1):  # Gᵀ y = z: y_p = G[p, p]⁻ᵀ (z_p − Σ_k G[k, p]ᵀ y_k)
        for k in range(p + 1, min(P, p + q + 1)):
            B = L[k, p - k + q]
            for j in range(LANES):
                y0, y1, y2 = b[3 * k, j], b[3 * k + 1, j], b[3 * k + 2, j]
                b[3 * p, j] -= B[0, 0, j] * y0 + B[1, 0, j] * y1 + B[2, 0, j] * y2
                b[3 * p + 1, j] -= B[0, 1, j] * y0 + B[1, 1, j] * y1 + B[2, 1, j] * y2
                b[3 * p + 2, j] -= B[0, 2, j] * y0 + B[1, 2, j] * y1 + B[2, 2, j] * y2
        g = L[p, q]
        for j in range(LANES):
            r2 = b[3 * p + 2, j] * inv[3 * p + 2, j]
            r1 = (b[3 * p + 1, j] - g[2, 1, j] * r2) * inv[3 * p + 1, j]
            r0 = (b[3 * p, j] - g[1, 0, j] * r1 - g[2, 0, j] * r2) * inv[3 * p, j]
            b[3 * p, j], b[3 * p + 1, j], b[3 * p + 2, j] = r0, r1, r2
