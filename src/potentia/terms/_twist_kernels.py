"""Compiled kernels of the twist quadruple of :class:`~potentia.ElasticRod`: one implementation of each formula.

Notation. For four consecutive points (p0, p1, p2, p3) of a strand::

    e_k = p_{k+1} − p_k,   l_k = |e_k|,   t_k = e_k / l_k        (k = 0, 1, 2)

with e_k a minimum-image separation (``_kernels.separation``) in a periodic box.
The curvature binormals at p1 and p2 are a = t0 × t1 and b = t1 × t2 (|a| = sin θ1,
|b| = sin θ2); both are perpendicular to t1, and the signed angle ψ from a to b
about t1 is the discrete torsion of the curve at the edge e1 (the dihedral angle
between the planes of the two bends). The two invariants::

    C = a·b = (t0·t1)(t1·t2) − t0·t2 = |a||b| cos ψ
    S = (a × b)·t1 = t0·(t1 × t2)   = |a||b| sin ψ

are polynomials in the unit tangents, smooth everywhere (also where a bend is
straight and ψ has no meaning). The twist energy of a rest dihedral ψ0 is::

    U = K/2 r²,   r = Im((C + iS) e^{−iψ0}) = S cos ψ0 − C sin ψ0 = |a||b| sin(ψ − ψ0)

so that U ≈ K |a|²|b|² (ψ − ψ0)² / 2 near rest.

Derivatives, by the chain rule through the unit vectors (note §4: ∂t/∂e = P/l with
P = I − t tᵀ, and its second derivative: see the Theory page, :doc:`/theory/bending`)::

    g_k = ∂r/∂t_k:  cos ψ0 ∂S/∂t_k − sin ψ0 ∂C/∂t_k,
        ∂S/∂t0 = t1 × t2,  ∂S/∂t1 = t2 × t0,  ∂S/∂t2 = t0 × t1,
        ∂C/∂t0 = (t1·t2) t1 − t2,  ∂C/∂t1 = (t1·t2) t0 + (t0·t1) t2,  ∂C/∂t2 = (t0·t1) t1 − t0
    G_k = ∂r/∂e_k = P_k g_k / l_k
    ∂r/∂p0 = −G0,  ∂r/∂p1 = G0 − G1,  ∂r/∂p2 = G1 − G2,  ∂r/∂p3 = G2

    ∂²r/∂e_j∂e_k = P_j R_jk P_k / (l_j l_k) + δ_jk N_k,
        R_jk = ∂²r/∂t_j∂t_k  (R_01 = −c [t2]× − s (t1 t2ᵀ + (t1·t2) I),  R_02 = c [t1]× − s (t1 t1ᵀ − I),
                              R_12 = −c [t0]× − s (t0 t1ᵀ + (t0·t1) I),  R_11 = −s (t0 t2ᵀ + t2 t0ᵀ),
                              R_00 = R_22 = 0,  R_kj = R_jkᵀ;  c = cos ψ0, s = sin ψ0)
        N_k = −((t_k·g_k) P_k + t_k w_kᵀ + w_k t_kᵀ) / l_k²,   w_k = P_k g_k

The force on particle α is f_α = −K r ∂r/∂p_α; its exact Jacobian blocks are
−K (∇_α r ∇_β rᵀ + r ∇²_αβ r), and the negative semi-definite (Gauss–Newton)
blocks −K ∇_α r ∇_β rᵀ, exact at rest (r = 0). A quadruple with a segment of
zero length (<= COINCIDENT) exerts no force. Force kernels are parallel and
deterministic over ``_kernels.partition``'s element blocks, as the bend kernels are.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ._kernels import COINCIDENT, CONTRACT, separation

_ZERO3 = (0.0, 0.0, 0.0)


@njit(cache=True, inline="always")
def _unit(d):
    n = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
    if n <= COINCIDENT:
        return 0.0, _ZERO3
    return n, (d[0] / n, d[1] / n, d[2] / n)


@njit(cache=True, inline="always")
def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit(cache=True, inline="always")
def _cross(a, b):
    return a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]


@njit(cache=True, inline="always")
def twist_frame(x, p0, p1, p2, p3, box):
    """(l0, l1, l2, t0, t1, t2) of the quadruple's segments e_k = p_{k+1} − p_k; all zero if one is degenerate."""
    return twist_frame_of(separation(x, p1, x, p0, box), separation(x, p2, x, p1, box), separation(x, p3, x, p2, box))


@njit(cache=True, inline="always")
def twist_frame_of(e0, e1, e2):
    """:func:`twist_frame` from the segments e0, e1, e2 (3-tuples): its one formula, for kernels that hold them."""
    l0, t0 = _unit(e0)
    l1, t1 = _unit(e1)
    l2, t2 = _unit(e2)
    if l0 == 0.0 or l1 == 0.0 or l2 == 0.0:
        return 0.0, 0.0, 0.0, _ZERO3, _ZERO3, _ZERO3
    return l0, l1, l2, t0, t1, t2


@njit(cache=True, inline="always")
def twist_invariants(t0, t1, t2):
    """(C, S) = (|a||b| cos ψ, |a||b| sin ψ) of the module docstring."""
    return _dot(t0, t1) * _dot(t1, t2) - _dot(t0, t2), _dot(t0, _cross(t1, t2))


@njit(cache=True, inline="always")
def _tangent_gradients(t0, t1, t2, c, s):
    """g_k = ∂r/∂t_k (k = 0, 1, 2) as 3-tuples, r = S cos ψ0 − C sin ψ0 (c = cos ψ0, s = sin ψ0)."""
    d01, d12 = _dot(t0, t1), _dot(t1, t2)
    s0, s1, s2 = _cross(t1, t2), _cross(t2, t0), _cross(t0, t1)
    g0 = (
        c * s0[0] - s * (d12 * t1[0] - t2[0]),
        c * s0[1] - s * (d12 * t1[1] - t2[1]),
        c * s0[2] - s * (d12 * t1[2] - t2[2]),
    )
    g1 = (
        c * s1[0] - s * (d12 * t0[0] + d01 * t2[0]),
        c * s1[1] - s * (d12 * t0[1] + d01 * t2[1]),
        c * s1[2] - s * (d12 * t0[2] + d01 * t2[2]),
    )
    g2 = (
        c * s2[0] - s * (d01 * t1[0] - t0[0]),
        c * s2[1] - s * (d01 * t1[1] - t0[1]),
        c * s2[2] - s * (d01 * t1[2] - t0[2]),
    )
    return g0, g1, g2


@njit(cache=True, inline="always")
def _edge_gradient(t, g, length):
    """G = P g / l, P = I − t tᵀ (note §4)."""
    tg = _dot(t, g)
    return (g[0] - tg * t[0]) / length, (g[1] - tg * t[1]) / length, (g[2] - tg * t[2]) / length


@njit(cache=True, inline="always")
def twist_gradient(frame, c, s):
    """(r, ∂r/∂p0, ∂r/∂p1, ∂r/∂p2, ∂r/∂p3) of the quadruple at its :func:`twist_frame` (gradients as 3-tuples)."""
    l0, l1, l2, t0, t1, t2 = frame
    C, S = twist_invariants(t0, t1, t2)
    g0, g1, g2 = _tangent_gradients(t0, t1, t2, c, s)
    G0 = _edge_gradient(t0, g0, l0)
    G1 = _edge_gradient(t1, g1, l1)
    G2 = _edge_gradient(t2, g2, l2)
    r = S * c - C * s
    n0 = (-G0[0], -G0[1], -G0[2])
    n1 = (G0[0] - G1[0], G0[1] - G1[1], G0[2] - G1[2])
    n2 = (G1[0] - G2[0], G1[1] - G2[1], G1[2] - G2[2])
    return r, n0, n1, n2, G2


@njit(cache=True, inline="always")
def twist_forces_from(gradient, p0, p1, p2, p3, K, f):
    """Add f_α = −K r ∂r/∂p_α into f, from the quadruple's :func:`twist_gradient`."""
    r, n0, n1, n2, n3 = gradient
    w = twist_force_weight(r, K)
    for a in range(3):
        f[p0, a] += w * n0[a]
        f[p1, a] += w * n1[a]
        f[p2, a] += w * n2[a]
        f[p3, a] += w * n3[a]


@njit(cache=True, inline="always")
def twist_force_weight(r, K):
    """w = −K r, with f_α = w ∂r/∂p_α (:func:`twist_forces_from`)."""
    return -K * r


@njit(cache=True, inline="always")
def twist_forces_at(frame, p0, p1, p2, p3, K, c, s, f):
    """Add f_α = −K r ∂r/∂p_α of the quadruple (p0, p1, p2, p3), at its :func:`twist_frame`, into f."""
    if frame[0] == 0.0 or K == 0.0:
        return
    twist_forces_from(twist_gradient(frame, c, s), p0, p1, p2, p3, K, f)


@njit(cache=True, inline="always")
def twist_gauss_newton_block(gradient, K, a, b, B):
    """B (3, 3) = −K ∇_a r ∇_b rᵀ, the (a, b) block of the negative semi-definite Jacobian."""
    n = (gradient[1], gradient[2], gradient[3], gradient[4])
    na, nb = n[a], n[b]
    for i in range(3):
        for j in range(3):
            B[i, j] = twist_gauss_newton_entry(K, na, nb, i, j)


@njit(cache=True, inline="always")
def twist_gauss_newton_entry(K, na, nb, i, j):
    """Entry (i, j) of −K ∇_a r ∇_b rᵀ (:func:`twist_gauss_newton_block`), from na = ∇_a r and nb = ∇_b r."""
    return -K * na[i] * nb[j]


@njit(cache=True, fastmath=CONTRACT)
def _edge_hessian(frame, c, s, E):
    """E[j, k] = ∂²r/∂e_j∂e_k (3, 3, 3, 3) of the module docstring."""
    l0, l1, l2, t0, t1, t2 = frame
    t = (t0, t1, t2)
    ell = (l0, l1, l2)
    d01, d12 = _dot(t0, t1), _dot(t1, t2)
    g = _tangent_gradients(t0, t1, t2, c, s)
    R = np.zeros((3, 3, 3, 3))  # R[j, k] = ∂²r/∂t_j∂t_k
    for a in range(3):
        for b in range(3):
            eye = 1.0 if a == b else 0.0
            R[0, 1, a, b] = -s * (t1[a] * t2[b] + d12 * eye)
            R[0, 2, a, b] = -s * (t1[a] * t1[b] - eye)
            R[1, 2, a, b] = -s * (t0[a] * t1[b] + d01 * eye)
            R[1, 1, a, b] = -s * (t0[a] * t2[b] + t2[a] * t0[b])
    # the cross products' parts: c·∂²S, with [v]× w = v × w, ([v]×)_ab = −ε_abm v_m
    for a, b, m, sign in ((0, 1, 2, 1.0), (1, 2, 0, 1.0), (2, 0, 1, 1.0), (1, 0, 2, -1.0), (2, 1, 0, -1.0),
                          (0, 2, 1, -1.0)):  # fmt: skip
        # ([v]×)[a, b] = −sign · v[m] for the permutation (a, b, m) of sign ``sign``
        R[0, 1, a, b] += c * sign * t2[m]  # −c [t2]×
        R[0, 2, a, b] -= c * sign * t1[m]  # +c [t1]×
        R[1, 2, a, b] += c * sign * t0[m]  # −c [t0]×
    for j, k in ((1, 0), (2, 0), (2, 1)):
        for a in range(3):
            for b in range(3):
                R[j, k, a, b] = R[k, j, b, a]
    for j in range(3):
        tj = t[j]
        for k in range(3):
            tk = t[k]
            # M = R_jk; P_j M P_k = M − t_j (t_jᵀ M) − (M t_k) t_kᵀ + t_j (t_jᵀ M t_k) t_kᵀ
            row = (
                tj[0] * R[j, k, 0, 0] + tj[1] * R[j, k, 1, 0] + tj[2] * R[j, k, 2, 0],
                tj[0] * R[j, k, 0, 1] + tj[1] * R[j, k, 1, 1] + tj[2] * R[j, k, 2, 1],
                tj[0] * R[j, k, 0, 2] + tj[1] * R[j, k, 1, 2] + tj[2] * R[j, k, 2, 2],
            )
            col = (
                R[j, k, 0, 0] * tk[0] + R[j, k, 0, 1] * tk[1] + R[j, k, 0, 2] * tk[2],
                R[j, k, 1, 0] * tk[0] + R[j, k, 1, 1] * tk[1] + R[j, k, 1, 2] * tk[2],
                R[j, k, 2, 0] * tk[0] + R[j, k, 2, 1] * tk[1] + R[j, k, 2, 2] * tk[2],
            )
            mid = _dot(row, tk)
            scale = 1.0 / (ell[j] * ell[k])
            for a in range(3):
                for b in range(3):
                    E[j, k, a, b] = scale * (R[j, k, a, b] - tj[a] * row[b] - col[a] * tk[b] + tj[a] * mid * tk[b])
        gk = g[j]
        tg = _dot(tj, gk)
        w = (gk[0] - tg * tj[0], gk[1] - tg * tj[1], gk[2] - tg * tj[2])
        inv2 = 1.0 / (ell[j] * ell[j])
        for a in range(3):
            for b in range(3):
                P = (1.0 if a == b else 0.0) - tj[a] * tj[b]
                E[j, j, a, b] -= inv2 * (tg * P + tj[a] * w[b] + w[a] * tj[b])


@njit(cache=True, fastmath=CONTRACT)
def twist_blocks_at(frame, K, c, s, definite, T, e):
    """Blocks T[e, α, β] = ∂f_α/∂p_β (4, 4, 3, 3) of the quadruple at its :func:`twist_frame`.

    Exact: −K (∇_α r ∇_β rᵀ + r ∇²_αβ r); ``definite``: −K ∇_α r ∇_β rᵀ (negative semi-definite).
    """
    for a in range(4):
        for b in range(4):
            for i in range(3):
                for j in range(3):
                    T[e, a, b, i, j] = 0.0
    if frame[0] == 0.0 or K == 0.0:
        return
    gradient = twist_gradient(frame, c, s)
    r = gradient[0]
    for a in range(4):
        for b in range(4):
            twist_gauss_newton_block(gradient, K, a, b, T[e, a, b])
    if definite or r == 0.0:
        return
    E = np.empty((3, 3, 3, 3))
    _edge_hessian(frame, c, s, E)
    # ∂e_k/∂p_α: e_k = p_{k+1} − p_k, so particle α sees e_{α−1} with +1 and e_α with −1
    for a in range(4):
        for b in range(4):
            for j in (a - 1, a):
                if j < 0 or j > 2:
                    continue
                sj = 1.0 if j == a - 1 else -1.0
                for k in (b - 1, b):
                    if k < 0 or k > 2:
                        continue
                    w = -K * r * sj * (1.0 if k == b - 1 else -1.0)
                    for i in range(3):
                        for m in range(3):
                            T[e, a, b, i, m] += w * E[j, k, i, m]


@njit(cache=True, fastmath=CONTRACT)  # not inline="always": Numba's parfor analysis rejects inlined tuples
def _twist_rest_derivative(x, p0, p1, p2, p3, box, K, c, s, D, e):
    for a in range(4):
        for m in range(3):
            D[e, a, m] = 0.0
    frame = twist_frame(x, p0, p1, p2, p3, box)
    if frame[0] == 0.0:
        return
    r, n0, n1, n2, n3 = twist_gradient(frame, c, s)
    rp, m0, m1, m2, m3 = twist_gradient(frame, -s, c)
    n = (n0, n1, n2, n3)
    mm = (m0, m1, m2, m3)
    for a in range(4):
        for j in range(3):
            D[e, a, j] = -K * (rp * n[a][j] + r * mm[a][j])


@njit(cache=True, parallel=True)
def twist_rest_derivatives(x, i0, i1, i2, i3, box, K, c, s, D):
    """D[e, α] = ∂f_α/∂ψ0 (m, 4, 3) of every quadruple.

    f_α = −K r ∇_α r with r = S cos ψ0 − C sin ψ0, whose derivative r' = ∂r/∂ψ0 is r at ψ0 + π/2
    (cos, sin → −sin, cos), so ∂f_α/∂ψ0 = −K (r' ∇_α r + r ∇_α r').
    """
    for e in prange(i0.shape[0]):
        _twist_rest_derivative(x, i0[e], i1[e], i2[e], i3[e], box, K[e], c[e], s[e], D, e)


@njit(cache=True)
def twist_angles(x, i0, i1, i2, i3, box, C_out, S_out):
    """(C, S) = (|a||b| cos ψ, |a||b| sin ψ) of every quadruple (zero for a degenerate one)."""
    for e in range(i0.shape[0]):
        frame = twist_frame(x, i0[e], i1[e], i2[e], i3[e], box)
        if frame[0] == 0.0:
            C_out[e], S_out[e] = 0.0, 0.0
        else:
            C_out[e], S_out[e] = twist_invariants(frame[3], frame[4], frame[5])


@njit(cache=True)
def twist_energy(x, i0, i1, i2, i3, box, K, c, s):
    """U = Σ K/2 r² over the quadruples."""
    total = 0.0
    for e in range(i0.shape[0]):
        frame = twist_frame(x, i0[e], i1[e], i2[e], i3[e], box)
        if frame[0] == 0.0:
            continue
        C, S = twist_invariants(frame[3], frame[4], frame[5])
        r = S * c[e] - C * s[e]
        total += 0.5 * K[e] * r * r
    return total


@njit(cache=True, fastmath=CONTRACT)  # not inline="always": Numba's parfor analysis rejects inlined tuples
def twist_element_forces(x, i0, i1, i2, i3, box, K, c, s, e, f):
    p0, p1, p2, p3 = i0[e], i1[e], i2[e], i3[e]
    twist_forces_at(twist_frame(x, p0, p1, p2, p3, box), p0, p1, p2, p3, K[e], c[e], s[e], f)


@njit(cache=True, parallel=True)
def twist_forces(x, i0, i1, i2, i3, box, K, c, s, order, starts, f):
    """Forces f_α = −K r ∂r/∂p_α of every quadruple, added into f (elements in ``partition`` blocks)."""
    B = starts.shape[0] - 2
    for b in prange(B):
        for j in range(starts[b], starts[b + 1]):
            twist_element_forces(x, i0, i1, i2, i3, box, K, c, s, order[j], f)
    for j in range(starts[B], starts[B + 1]):
        twist_element_forces(x, i0, i1, i2, i3, box, K, c, s, order[j], f)


@njit(cache=True, parallel=True)
def twist_blocks(x, i0, i1, i2, i3, box, K, c, s, definite, T):
    """Blocks T[e] (m, 4, 4, 3, 3) of every quadruple: :func:`twist_blocks_at`."""
    for e in prange(i0.shape[0]):
        frame = twist_frame(x, i0[e], i1[e], i2[e], i3[e], box)
        twist_blocks_at(frame, K[e], c[e], s[e], definite, T, e)
