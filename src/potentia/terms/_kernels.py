"""Compiled element kernels: one implementation of each formula of the note.

Notation (note §4 and NOTES.md, "Second derivatives"). For an element
joining a point ``k`` and a point ``l``::

    d = p_k − p_l,   l = |d|,   u = d / l,   P = I3 − u uᵀ,   Δv = v_k − v_l

Every kernel loops over elements and gathers / scatters by index, so no
per-element temporary arrays are allocated. Kernels take the two end points
from separate arrays (``xa[ia]`` and ``xb[ib]``) so that the same formula
serves particle pairs (xa is xb) and particles against a fixed point (the
sphere collider, where xb holds the centre).

Degenerate geometry (NOTES.md, "Degenerate cases"): when ``l <=
COINCIDENT`` the direction u is undefined. The element then exerts no force
and contributes zero blocks: the force's average over all directions, and
the only choice that never produces a NaN.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: Separation (length units) at or below which two points count as coincident.
COINCIDENT = 1e-30


@njit(cache=True)
def element_lengths(xa, ia, xb, ib, out):
    """out[e] = l = |xa[ia[e]] − xb[ib[e]]|."""
    for e in range(ia.shape[0]):
        i, j = ia[e], ib[e]
        d0 = xa[i, 0] - xb[j, 0]
        d1 = xa[i, 1] - xb[j, 1]
        d2 = xa[i, 2] - xb[j, 2]
        out[e] = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)


@njit(cache=True)
def axial_forces(xa, va, ia, xb, vb, ib, dphi, kd, fa, fb):
    """Forces of a radial potential φ(l) plus axial damping (note §4, §5).

    f_k = −(φ'(l) + kd (u·Δv)) u,   f_l = −f_k

    For the rest-length spring φ = ks/2 (l − L)², this is the note's §5
    result f_i = −(δ_ki − δ_li) u (ks (l − L) + kd uᵀ(v_k − v_l)); for a
    power law φ = k l^α it is §4 with kd = 0.
    """
    for e in range(ia.shape[0]):
        i, j = ia[e], ib[e]
        d0 = xa[i, 0] - xb[j, 0]
        d1 = xa[i, 1] - xb[j, 1]
        d2 = xa[i, 2] - xb[j, 2]
        l = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        if l <= COINCIDENT:
            continue
        u0, u1, u2 = d0 / l, d1 / l, d2 / l
        s = dphi[e]
        if kd[e] != 0.0:
            s += kd[e] * (u0 * (va[i, 0] - vb[j, 0]) + u1 * (va[i, 1] - vb[j, 1]) + u2 * (va[i, 2] - vb[j, 2]))
        fa[i, 0] -= s * u0
        fa[i, 1] -= s * u1
        fa[i, 2] -= s * u2
        fb[j, 0] += s * u0
        fb[j, 1] += s * u1
        fb[j, 2] += s * u2


@njit(cache=True)
def axial_blocks(xa, va, ia, xb, vb, ib, dphi, d2phi, kd, definite, K, D):
    """Blocks B = ∂f_k/∂p_k (K) and ∂f_k/∂v_k (D) of :func:`axial_forces`.

    Elastic part (∂u/∂p_k = P / l, note §4)::

        ∂f_k/∂p_k = −[φ''(l) u uᵀ + (φ'(l) / l) P]

    Damping part (NOTES.md)::

        ∂f_k/∂v_k = −kd u uᵀ
        ∂f_k/∂p_k += −(kd / l) [(u·Δv) P + u Δvᵀ P]

    With ``definite`` the coefficients φ'' and φ'/l are clamped at 0 (for a
    spring, (1 − L/l) clamped at 0: Choi & Ko 2002) and the non-symmetric
    damping block is dropped (Baraff & Witkin 1998), so B is negative
    semi-definite. The other blocks of the element are ±B (PAIR_SIGNS).
    """
    u = np.empty(3)
    w = np.empty(3)
    for e in range(ia.shape[0]):
        i, j = ia[e], ib[e]
        l2 = 0.0
        for r in range(3):
            u[r] = xa[i, r] - xb[j, r]
            l2 += u[r] * u[r]
        l = math.sqrt(l2)
        if l <= COINCIDENT:
            K[e] = 0.0
            D[e] = 0.0
            continue
        udv = 0.0
        for r in range(3):
            u[r] /= l
            w[r] = va[i, r] - vb[j, r]
            udv += u[r] * w[r]
        for r in range(3):
            w[r] -= udv * u[r]  # w = P Δv  (= (Δvᵀ P)ᵀ, P symmetric)
        a = d2phi[e]
        b = dphi[e] / l
        c = kd[e] / l
        if definite:
            a = max(a, 0.0)
            b = max(b, 0.0)
            c = 0.0
        for r in range(3):
            for s in range(3):
                uu = u[r] * u[s]
                P = (1.0 if r == s else 0.0) - uu
                K[e, r, s] = -(a * uu + b * P) - c * (udv * P + u[r] * w[s])
                D[e, r, s] = -kd[e] * uu


@njit(cache=True)
def linear_pair_forces(x, v, ik, il, ks, kd, f):
    """Forces of the zero-rest-length damped spring C = p_k − p_l (note §5).

    f_k = −(ks (p_k − p_l) + kd (v_k − v_l)),   f_l = −f_k
    """
    for e in range(ik.shape[0]):
        i, j = ik[e], il[e]
        for r in range(3):
            fr = ks[e] * (x[i, r] - x[j, r]) + kd[e] * (v[i, r] - v[j, r])
            f[i, r] -= fr
            f[j, r] += fr


@njit(cache=True)
def _bend_frame(x, p, q, s, ah, bh):
    """Unit vectors â, b̂ (into ah, bh) of a = p_q − p_p, b = p_s − p_q; returns (|a|, |b|, â·b̂).

    Returns (0, 0, 1) when a segment is degenerate (length <= COINCIDENT).
    """
    la = lb = 0.0
    for r in range(3):
        ah[r] = x[q, r] - x[p, r]
        bh[r] = x[s, r] - x[q, r]
        la += ah[r] * ah[r]
        lb += bh[r] * bh[r]
    la, lb = math.sqrt(la), math.sqrt(lb)
    if la <= COINCIDENT or lb <= COINCIDENT:
        return 0.0, 0.0, 1.0
    c = 0.0
    for r in range(3):
        ah[r] /= la
        bh[r] /= lb
        c += ah[r] * bh[r]
    return la, lb, c


@njit(cache=True)
def bend_cosines(x, i0, i1, i2, out):
    """out[e] = cos θ = â·b̂ with a = p1 − p0, b = p2 − p1 (note §6); 1 when degenerate."""
    ah = np.empty(3)
    bh = np.empty(3)
    for e in range(i0.shape[0]):
        out[e] = _bend_frame(x, i0[e], i1[e], i2[e], ah, bh)[2]


@njit(cache=True)
def bend_forces(x, i0, i1, i2, k, f):
    """Forces of the hair bend spring U = k/2 (1 − â·b̂) (note §6)::

        f0 = −k / (2|a|) (b̂ − (â·b̂) â)
        f2 =  k / (2|b|) (â − (â·b̂) b̂)
        f1 = −f0 − f2

    Zero when a segment has zero length (NOTES.md).
    """
    ah = np.empty(3)
    bh = np.empty(3)
    for e in range(i0.shape[0]):
        p, q, s = i0[e], i1[e], i2[e]
        la, lb, c = _bend_frame(x, p, q, s, ah, bh)
        if la == 0.0:
            continue
        for r in range(3):
            f0 = -k[e] / (2.0 * la) * (bh[r] - c * ah[r])
            f2 = k[e] / (2.0 * lb) * (ah[r] - c * bh[r])
            f[p, r] += f0
            f[s, r] += f2
            f[q, r] -= f0 + f2


@njit(cache=True)
def bend_blocks(x, i0, i1, i2, k, K):
    """Blocks K[e, α, β] = ∂f_α/∂p_β (3x3 each) of the bend spring (note §6).

    With c = â·b̂, its gradients g_a = (b̂ − c â)/|a| and g_b = (â − c b̂)/|b|,
    and P_a = I − â âᵀ, P_b = I − b̂ b̂ᵀ, the Hessian of c is::

        H_aa = −(â g_aᵀ + g_a âᵀ)/|a| − c P_a/|a|²
        H_bb = −(b̂ g_bᵀ + g_b b̂ᵀ)/|b| − c P_b/|b|²
        H_ab = (I − â âᵀ − b̂ b̂ᵀ + c â b̂ᵀ) / (|a| |b|),   H_ba = H_abᵀ

    and with ∂a/∂p = (−I, I, 0), ∂b/∂p = (0, −I, I) (signs s_a, s_b)::

        K[α, β] = k/2 (s_aα s_aβ H_aa + s_aα s_bβ H_ab + s_bα s_aβ H_ba + s_bα s_bβ H_bb)
    """
    sa = (-1.0, 1.0, 0.0)
    sb = (0.0, -1.0, 1.0)
    ah = np.empty(3)
    bh = np.empty(3)
    ga = np.empty(3)
    gb = np.empty(3)
    Haa = np.empty((3, 3))
    Hbb = np.empty((3, 3))
    Hab = np.empty((3, 3))
    for e in range(i0.shape[0]):
        la, lb, c = _bend_frame(x, i0[e], i1[e], i2[e], ah, bh)
        if la == 0.0:
            K[e] = 0.0
            continue
        for r in range(3):
            ga[r] = (bh[r] - c * ah[r]) / la
            gb[r] = (ah[r] - c * bh[r]) / lb
        for r in range(3):
            for t in range(3):
                delta = 1.0 if r == t else 0.0
                Haa[r, t] = -(ah[r] * ga[t] + ga[r] * ah[t]) / la - c * (delta - ah[r] * ah[t]) / (la * la)
                Hbb[r, t] = -(bh[r] * gb[t] + gb[r] * bh[t]) / lb - c * (delta - bh[r] * bh[t]) / (lb * lb)
                Hab[r, t] = (delta - ah[r] * ah[t] - bh[r] * bh[t] + c * ah[r] * bh[t]) / (la * lb)
        h = 0.5 * k[e]
        for al in range(3):
            for be in range(3):
                for r in range(3):
                    for t in range(3):
                        K[e, al, be, r, t] = h * (
                            sa[al] * sa[be] * Haa[r, t]
                            + sa[al] * sb[be] * Hab[r, t]
                            + sb[al] * sa[be] * Hab[t, r]
                            + sb[al] * sb[be] * Hbb[r, t]
                        )


@njit(cache=True)
def bend_blocks_gauss_newton(x, i0, i1, i2, k, K):
    """Negative semi-definite blocks of the bend spring: its Gauss–Newton part.

    Since |â − b̂|² = 2 (1 − â·b̂), the bend energy is a sum of squares,
    U = k/4 |C|² with C = â − b̂. Its Jacobian, by ∂â/∂a = P_a/|a| (note §4), is
    G_0 = −P_a/|a|, G_2 = −P_b/|b|, G_1 = −G_0 − G_2 (∂C/∂p_α), and the
    Gauss–Newton approximation of ∂f/∂p drops the term in C::

        K[α, β] = −(k/2) G_αᵀ G_β

    negative semi-definite, and exact at a straight triple (C = 0).
    """
    G = np.empty((3, 3, 3))
    ah = np.empty(3)
    bh = np.empty(3)
    for e in range(i0.shape[0]):
        la, lb, _ = _bend_frame(x, i0[e], i1[e], i2[e], ah, bh)
        if la == 0.0:
            K[e] = 0.0
            continue
        for r in range(3):
            for t in range(3):
                delta = 1.0 if r == t else 0.0
                G[0, r, t] = -(delta - ah[r] * ah[t]) / la
                G[2, r, t] = -(delta - bh[r] * bh[t]) / lb
                G[1, r, t] = -G[0, r, t] - G[2, r, t]
        h = -0.5 * k[e]
        for al in range(3):
            for be in range(3):
                for r in range(3):
                    for t in range(3):
                        acc = 0.0
                        for j in range(3):
                            acc += G[al, j, r] * G[be, j, t]
                        K[e, al, be, r, t] = h * acc
