"""Compiled kernels of the bend triple (note §6): one implementation of each of its formulas.

Notation (note §6; see the Theory page, :doc:`/theory/bending`). For a triple (p0, p1, p2)::

    a = p1 − p0,   b = p2 − p1,   â = a/|a|,   b̂ = b/|b|,   c = cos θ = â·b̂,   s = sin θ = |â × b̂|

with a and b minimum-image separations (``_kernels.separation``) in a periodic box.
The bend spring U = k/2 (1 − cos(θ − θ0)) is a function of c alone; its forces
and blocks follow from dU/dc and d²U/dc² (:func:`bend_weights`) and the
gradients of c (:func:`bend_gradient`). The viscous bend damper (``BendDamper``)
uses the rate of c (:func:`bend_rate_at`). Force kernels are parallel and
deterministic over ``_kernels.partition``'s element blocks, as the pair kernels are.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ._kernels import COINCIDENT, CONTRACT, separation


@njit(cache=True, inline="always")
def bend_frame(x, p, q, s, box):
    """(|a|, |b|, â·b̂, â, b̂) of a = p_q − p_p, b = p_s − p_q (note §6); â, b̂ as 3-tuples.

    a and b are minimum-image separations (:func:`separation`) in a periodic ``box``. Returns
    |a| = |b| = 0 and â·b̂ = 1 when a segment is degenerate (length <= COINCIDENT).
    """
    a0, a1, a2 = separation(x, q, x, p, box)
    b0, b1, b2 = separation(x, s, x, q, box)
    return bend_frame_of(a0, a1, a2, b0, b1, b2)


@njit(cache=True, inline="always")
def bend_frame_of(a0, a1, a2, b0, b1, b2):
    """:func:`bend_frame` from the separations a and b: its one formula, for kernels that hold a and b themselves."""
    la = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
    lb = math.sqrt(b0 * b0 + b1 * b1 + b2 * b2)
    if la <= COINCIDENT or lb <= COINCIDENT:
        zero = (0.0, 0.0, 0.0)
        return 0.0, 0.0, 1.0, zero, zero
    ah = (a0 / la, a1 / la, a2 / la)
    bh = (b0 / lb, b1 / lb, b2 / lb)
    return la, lb, ah[0] * bh[0] + ah[1] * bh[1] + ah[2] * bh[2], ah, bh


@njit(cache=True, inline="always")
def bend_sine(ah, bh):
    """sin θ = |â × b̂| (accurate near θ = 0 and π, where sqrt(1 − c²) is not)."""
    c0 = ah[1] * bh[2] - ah[2] * bh[1]
    c1 = ah[2] * bh[0] - ah[0] * bh[2]
    c2 = ah[0] * bh[1] - ah[1] * bh[0]
    return math.sqrt(c0 * c0 + c1 * c1 + c2 * c2)


@njit(cache=True, inline="always")
def bend_normal(ah, bh, s):
    """n = â × b̂ / s, the unit normal of the bend's plane (s = sin θ > 0)."""
    return (
        (ah[1] * bh[2] - ah[2] * bh[1]) / s,
        (ah[2] * bh[0] - ah[0] * bh[2]) / s,
        (ah[0] * bh[1] - ah[1] * bh[0]) / s,
    )


@njit(cache=True, inline="always")
def bend_gradient(la, lb, c, ah, bh, r):
    """Component r of g_a = ∂c/∂a = (b̂ − c â)/|a| and of g_b = ∂c/∂b = (â − c b̂)/|b|, c = â·b̂.

    Note §4: ∂â/∂a = P_a/|a|. The one formula of the bend's gradients: :func:`bend_gradients`
    gathers its components, and the force kernel uses them one at a time.
    """
    return (bh[r] - c * ah[r]) / la, (ah[r] - c * bh[r]) / lb


@njit(cache=True, fastmath=CONTRACT)  # not inline="always": Numba's parfor analysis rejects inlined tuples
def bend_gradients(la, lb, c, ah, bh):
    """(g_a, g_b) as 3-tuples: the components of :func:`bend_gradient`."""
    a0, b0 = bend_gradient(la, lb, c, ah, bh, 0)
    a1, b1 = bend_gradient(la, lb, c, ah, bh, 1)
    a2, b2 = bend_gradient(la, lb, c, ah, bh, 2)
    return (a0, a1, a2), (b0, b1, b2)


#: ∂a/∂p_α and ∂b/∂p_α of a bend triple, a = p1 − p0, b = p2 − p1, as signs times I.
BEND_SA = (-1.0, 1.0, 0.0)
BEND_SB = (0.0, -1.0, 1.0)

#: sin θ at or below which a bend with a rest angle drops its sin θ0 part (its
#: gradient direction is undefined at θ = 0 and θ = π; see :func:`bend_weights`).
SINE_MIN = 1e-8


@njit(cache=True, inline="always")
def bend_weights(k, c, s, cos0, sin0):
    """w1 = −dU/dc and w2 = d²U/dc² of U = k/2 (1 − cos(θ − θ0)), as functions of c = cos θ.

    With s = sin θ = √(1 − c²) (θ in [0, π]), U = k/2 (1 − c cos θ0 − s sin θ0) and
    ds/dc = −c/s, d(c/s)/dc = 1/s³, so::

        w1 = k/2 (cos θ0 − sin θ0 · c/s)
        w2 = k/2 · sin θ0 / s³

    θ0 = 0 (sin θ0 = 0) gives the note's §6 spring: w1 = k/2, w2 = 0. For
    θ0 > 0 the energy has a cone at θ = 0 and θ = π, where it is not
    differentiable; there (s <= SINE_MIN) the sin θ0 part is dropped.
    """
    h = 0.5 * k
    if sin0 == 0.0 or s <= SINE_MIN:
        return h * cos0, 0.0
    return h * (cos0 - sin0 * c / s), h * sin0 / (s * s * s)


@njit(cache=True)
def bend_angles(x, i0, i1, i2, box, cos_out, sin_out):
    """cos θ = â·b̂ and sin θ = |â × b̂| of every triple, a = p1 − p0, b = p2 − p1 (note §6).

    A degenerate triple has cos θ = 1, sin θ = 0.
    """
    for e in range(i0.shape[0]):
        la, lb, c, ah, bh = bend_frame(x, i0[e], i1[e], i2[e], box)
        cos_out[e] = c
        sin_out[e] = bend_sine(ah, bh) if la != 0.0 else 0.0


@njit(cache=True, inline="always")
def bend_forces_at(frame, p, q, s, k, cos0, sin0, f):
    """Add the forces of the triple (p, q, s) of :func:`bend_forces`, at its :func:`bend_frame`, into f."""
    if frame[0] == 0.0:
        return
    for r in range(3):
        f0, f2 = bend_force_components(frame, k, cos0, sin0, r)
        f[p, r] += f0
        f[s, r] += f2
        f[q, r] -= f0 + f2


@njit(cache=True, inline="always")
def bend_force_components(frame, k, cos0, sin0, r):
    """Component r of f0 = −w1 g_a and f2 = w1 g_b (f1 = −f0 − f2) of :func:`bend_forces`, at the triple's frame.

    Zero for a degenerate triple (|a| = 0 in its :func:`bend_frame`).
    """
    la, lb, c, ah, bh = frame
    if la == 0.0:
        return 0.0, 0.0
    sn = bend_sine(ah, bh) if sin0 != 0.0 else 0.0
    w1 = bend_weights(k, c, sn, cos0, sin0)[0]
    ga, gb = bend_gradient(la, lb, c, ah, bh, r)
    return -w1 * ga, w1 * gb


@njit(cache=True, inline="always")
def bend_element_forces(x, i0, i1, i2, box, k, cos0, sin0, e, f):
    """Add the forces of triple e of :func:`bend_forces` into f."""
    p, q, s = i0[e], i1[e], i2[e]
    bend_forces_at(bend_frame(x, p, q, s, box), p, q, s, k[e], cos0[e], sin0[e], f)


@njit(cache=True, parallel=True)
def bend_forces(x, i0, i1, i2, box, k, cos0, sin0, order, starts, f):
    """Forces of the bend spring U = k/2 (1 − cos(θ − θ0)) (note §6 for θ0 = 0), added into f.

    With c = â·b̂, g_a = ∂c/∂a = (b̂ − c â)/|a|, g_b = ∂c/∂b = (â − c b̂)/|b|
    and w1 = −dU/dc (:func:`bend_weights`; k/2 when straight at rest)::

        f0 = −w1 g_a,   f2 = w1 g_b,   f1 = −f0 − f2

    which for θ0 = 0 are the note's f0 = −k/(2|a|) (b̂ − (â·b̂) â) and
    f2 = k/(2|b|) (â − (â·b̂) b̂). Zero when a segment has zero length (Theory: /theory/errata).
    """
    B = starts.shape[0] - 2
    for b in prange(B):
        for j in range(starts[b], starts[b + 1]):
            bend_element_forces(x, i0, i1, i2, box, k, cos0, sin0, order[j], f)
    for j in range(starts[B], starts[B + 1]):
        bend_element_forces(x, i0, i1, i2, box, k, cos0, sin0, order[j], f)


@njit(cache=True, parallel=True)
def bend_rest_derivatives(x, i0, i1, i2, box, k, cos0, sin0, D):
    """D[e, α] = ∂f_α/∂θ0 (m, 3, 3) of every triple: the forces of the triple alone at θ0 + π/2.

    The forces f = k/2 (cos θ0 ∇c + sin θ0 ∇s) (:func:`bend_forces`) are linear in
    (cos θ0, sin θ0), so their derivative with respect to θ0 is the same expression at
    (−sin θ0, cos θ0), with the same rule at a straight triple (:func:`bend_weights`).
    """
    for e in prange(i0.shape[0]):
        _bend_rest_derivative(x, i0[e], i1[e], i2[e], box, k[e], cos0[e], sin0[e], D[e])


@njit(cache=True, fastmath=CONTRACT)  # not inline="always": Numba's parfor analysis rejects inlined tuples
def _bend_rest_derivative(x, p, q, s, box, k, cos0, sin0, out):
    for a in range(3):
        for r in range(3):
            out[a, r] = 0.0
    bend_forces_at(bend_frame(x, p, q, s, box), 0, 1, 2, k, -sin0, cos0, out)


@njit(cache=True, fastmath=CONTRACT)
def bend_blocks_at(frame, k, cos0, sin0, K, e):
    """Blocks K[e, α, β] = ∂f_α/∂p_β (3x3 each) of the bend spring, exactly, at its :func:`bend_frame`.

    With c = â·b̂, its gradients g_a = (b̂ − c â)/|a| and g_b = (â − c b̂)/|b|,
    and P_a = I − â âᵀ, P_b = I − b̂ b̂ᵀ, the Hessian of c is::

        H_aa = −(â g_aᵀ + g_a âᵀ)/|a| − c P_a/|a|²
        H_bb = −(b̂ g_bᵀ + g_b b̂ᵀ)/|b| − c P_b/|b|²
        H_ab = (I − â âᵀ − b̂ b̂ᵀ + c â b̂ᵀ) / (|a| |b|),   H_ba = H_abᵀ

    With ∂a/∂p = (−I, I, 0), ∂b/∂p = (0, −I, I) (signs s_a, s_b), the gradient
    of c at p_α is ∇_α c = s_aα g_a + s_bα g_b, and since K = −∇²U with
    ∇²U = U′ ∇²c + U″ ∇c ∇cᵀ (w1 = −U′, w2 = U″, :func:`bend_weights`)::

        K[α, β] = w1 (s_aα s_aβ H_aa + s_aα s_bβ H_ab + s_bα s_aβ H_ba + s_bα s_bβ H_bb)
                  − w2 ∇_α c ∇_β cᵀ
    """
    sa, sb = BEND_SA, BEND_SB
    la, lb, c, ah, bh = frame
    if la == 0.0:
        K[e] = 0.0
        return
    sn = bend_sine(ah, bh) if sin0 != 0.0 else 0.0
    w1, w2 = bend_weights(k, c, sn, cos0, sin0)
    ga, gb = bend_gradients(la, lb, c, ah, bh)
    for r in range(3):
        for t in range(3):
            delta = 1.0 if r == t else 0.0
            Haa = -(ah[r] * ga[t] + ga[r] * ah[t]) / la - c * (delta - ah[r] * ah[t]) / (la * la)
            Hbb = -(bh[r] * gb[t] + gb[r] * bh[t]) / lb - c * (delta - bh[r] * bh[t]) / (lb * lb)
            Hab = (delta - ah[r] * ah[t] - bh[r] * bh[t] + c * ah[r] * bh[t]) / (la * lb)
            Hba = (delta - ah[t] * ah[r] - bh[t] * bh[r] + c * ah[t] * bh[r]) / (la * lb)  # H_ab[t, r]
            for al in range(3):
                for be in range(3):
                    gr = sa[al] * ga[r] + sb[al] * gb[r]  # (∇_α c)_r
                    gt = sa[be] * ga[t] + sb[be] * gb[t]  # (∇_β c)_t
                    K[e, al, be, r, t] = (
                        w1
                        * (
                            sa[al] * sa[be] * Haa
                            + sa[al] * sb[be] * Hab
                            + sb[al] * sa[be] * Hba
                            + sb[al] * sb[be] * Hbb
                        )
                        - w2 * gr * gt
                    )


@njit(cache=True, fastmath=CONTRACT)
def bend_blocks_gauss_newton_at(frame, k, cos0, sin0, K, e):
    """Negative semi-definite blocks of the bend spring, at its :func:`bend_frame`: its Gauss–Newton part.

    Straight at rest (θ0 = 0): since |â − b̂|² = 2 (1 − â·b̂), the energy is a
    sum of squares, U = k/4 |C|² with C = â − b̂. Its Jacobian, by
    ∂â/∂a = P_a/|a| (note §4), is G_0 = −P_a/|a|, G_2 = −P_b/|b|,
    G_1 = −G_0 − G_2 (∂C/∂p_α), and the Gauss–Newton approximation of ∂f/∂p
    drops the term in C::

        K[α, β] = −(k/2) G_αᵀ G_β

    negative semi-definite, and exact at a straight triple (C = 0). With P
    symmetric and idempotent the products are A = G_0ᵀG_0 = P_a/|a|²,
    B = G_2ᵀG_2 = P_b/|b|², X = G_0ᵀG_2 = P_a P_b/(|a||b|), and those with G_1
    follow from G_1 = −G_0 − G_2.

    Bent at rest (θ0 > 0): U = k/2 (1 − cos(θ − θ0)) = k/4 ((c − cos θ0)² + (s − sin θ0)²)
    is a sum of squares as well, with residuals c − cos θ0 and s − sin θ0;
    with ∇s = −(c/s) ∇c its Gauss–Newton part is::

        K[α, β] = −(k/2) (1 + c²/s²) ∇_α c ∇_β cᵀ = −(k/2) ∇_α c ∇_β cᵀ / s²

    (−(k/2) ∇θ ∇θᵀ, exact at the rest angle). That part holds only the bend's own plane: away
    from rest a bend out of its plane has the stiffness U'(θ) cot θ ≈ (k/2) sin(θ − θ0)/sin θ per
    rad², which for a nearly straight rest shape (θ0 ≪ θ) is all of the straight form's, and an
    implicit step without it is explicit in that direction. So the blocks add its Gauss–Newton part
    −(k/2) w ∇ξ ∇ξᵀ, with ξ = n·b̂ − n·â the out-of-plane bend (n = â × b̂ / s the plane's normal,
    ∇ξ = (n/|a|, −n/|a| − n/|b|, n/|b|)) and w = sin(θ − θ0)/sin θ clipped to [0, 1]: negative
    semi-definite, 0 at the rest angle (exact there) and → k/2 far above it, as the straight form.
    Where s <= SINE_MIN the straight form is used.
    """
    factors = bend_gauss_newton_factors(frame, k, cos0, sin0)
    sa, sb = BEND_SA, BEND_SB
    bent = factors[0] != 0.0  # one form for the whole triple: the branch taken once, not per entry
    for al in range(3):
        for be in range(3):
            for r in range(3):
                for t in range(3):
                    if bent:
                        K[e, al, be, r, t] = _bent_entry(factors, sa[al], sb[al], sa[be], sb[be], r, t)
                    else:
                        K[e, al, be, r, t] = _straight_entry(factors, sa[al], sb[al], sa[be], sb[be], r, t)


@njit(cache=True, inline="always")
def bend_gauss_newton_factors(frame, k, cos0, sin0):
    """What the entries of :func:`bend_blocks_gauss_newton_at` are made of, at the triple's :func:`bend_frame`.

    (bent, h, hw, 1/|a|, 1/|b|, c, â, b̂, g_a, g_b, n): ``bent`` is 1.0 where sin θ > SINE_MIN and the rest angle
    is not straight (the in-plane and out-of-plane form, h = −(k/2)/s², hw = −(k/2) w), 0.0 for the straight
    form (h = −k/2). A degenerate triple has h = hw = 0, so zero blocks.
    """
    la, lb, c, ah, bh = frame
    zero = (0.0, 0.0, 0.0)
    if la == 0.0:
        return 0.0, 0.0, 0.0, 1.0, 1.0, c, ah, bh, zero, zero, zero
    sn = bend_sine(ah, bh) if sin0 != 0.0 else 0.0
    # bend_gradient inlined component by component (bend_gradients is not inlined, and the lanes' loops call this)
    g0, g1, g2 = bend_gradient(la, lb, c, ah, bh, 0), bend_gradient(la, lb, c, ah, bh, 1), \
        bend_gradient(la, lb, c, ah, bh, 2)  # fmt: skip
    ga, gb = (g0[0], g1[0], g2[0]), (g0[1], g1[1], g2[1])
    if sn > SINE_MIN:
        # in the bend's plane −(k/2) ∇θ ∇θᵀ, ∇θ = −∇c / s; out of it −(k/2) w ∇ξ ∇ξᵀ, with
        # w = sin(θ − θ0)/sin θ = cos θ0 − sin θ0 · c/s clipped to [0, 1], ∇ξ = (n/|a|, −n/|a| − n/|b|, n/|b|)
        w = min(1.0, max(0.0, bend_weights(2.0, c, sn, cos0, sin0)[0]))  # w1 of k = 2: cos θ0 − sin θ0 · c/s
        return 1.0, -0.5 * k / (sn * sn), -0.5 * k * w, 1.0 / la, 1.0 / lb, c, ah, bh, ga, gb, bend_normal(ah, bh, sn)
    return 0.0, -0.5 * k, 0.0, 1.0 / la, 1.0 / lb, c, ah, bh, ga, gb, zero


@njit(cache=True, inline="always")
def bend_gauss_newton_entry(factors, saa, sba, sab, sbb, r, t):
    """Entry (r, t) of the block K[α, β] of :func:`bend_blocks_gauss_newton_at`, from its factors.

    saa, sba, sab, sbb are s_aα, s_bα, s_aβ, s_bβ (``BEND_SA``, ``BEND_SB``).

    Bent: h (∇_α c)_r (∇_β c)_t + hw (∇_α ξ)_r (∇_β ξ)_t. Straight: h (G_αᵀ G_β)_rt with
    G_α = s_aα P_a/|a| − s_bα P_b/|b| (∂C/∂p_α of C = â − b̂), that is
    s_aα s_aβ A + s_bα s_bβ B − s_aα s_bβ X − s_bα s_aβ Xᵀ with A = P_a/|a|², B = P_b/|b|², X = P_a P_b/(|a||b|).
    """
    if factors[0] != 0.0:
        return _bent_entry(factors, saa, sba, sab, sbb, r, t)
    return _straight_entry(factors, saa, sba, sab, sbb, r, t)


@njit(cache=True, inline="always")
def _bent_entry(factors, saa, sba, sab, sbb, r, t):
    """h (∇_α c)_r (∇_β c)_t + hw (∇_α ξ)_r (∇_β ξ)_t (:func:`bend_gauss_newton_entry`, bent)."""
    _, h, hw, ia, ib, _, _, _, ga, gb, n = factors
    gr = saa * ga[r] + sba * gb[r]
    gt = sab * ga[t] + sbb * gb[t]
    xr = (sba * ib - saa * ia) * n[r]
    xt = (sbb * ib - sab * ia) * n[t]
    return h * gr * gt + hw * xr * xt


@njit(cache=True, inline="always")
def _straight_entry(factors, saa, sba, sab, sbb, r, t):
    """h (G_αᵀ G_β)_rt (:func:`bend_gauss_newton_entry`, straight)."""
    _, h, _, ia, ib, c, ah, bh, _, _, _ = factors
    delta = 1.0 if r == t else 0.0
    A = (delta - ah[r] * ah[t]) * (ia * ia)
    B = (delta - bh[r] * bh[t]) * (ib * ib)
    # P_a P_b [r, t] = δ − â_r â_t − b̂_r b̂_t + c â_r b̂_t, and its transpose
    X = (delta - ah[r] * ah[t] - bh[r] * bh[t] + c * ah[r] * bh[t]) * (ia * ib)
    Xt = (delta - ah[r] * ah[t] - bh[r] * bh[t] + c * bh[r] * ah[t]) * (ia * ib)
    return h * (saa * sab * A + sba * sbb * B - saa * sbb * X - sba * sab * Xt)


@njit(cache=True)
def bend_element_blocks(x, p, q, s, box, k, cos0, sin0, K, e):
    """:func:`bend_blocks_at` of the triple (p, q, s)."""
    bend_blocks_at(bend_frame(x, p, q, s, box), k, cos0, sin0, K, e)


@njit(cache=True)
def bend_element_blocks_gauss_newton(x, p, q, s, box, k, cos0, sin0, K, e):
    """:func:`bend_blocks_gauss_newton_at` of the triple (p, q, s)."""
    bend_blocks_gauss_newton_at(bend_frame(x, p, q, s, box), k, cos0, sin0, K, e)


@njit(cache=True, parallel=True)
def bend_blocks(x, i0, i1, i2, box, k, cos0, sin0, K):
    """Exact blocks K[e] (m, 3, 3, 3, 3) of every triple: :func:`bend_element_blocks`."""
    for e in prange(i0.shape[0]):
        bend_element_blocks(x, i0[e], i1[e], i2[e], box, k[e], cos0[e], sin0[e], K, e)


@njit(cache=True, parallel=True)
def bend_blocks_gauss_newton(x, i0, i1, i2, box, k, cos0, sin0, K):
    """Negative semi-definite blocks K[e] of every triple: :func:`bend_element_blocks_gauss_newton`."""
    for e in prange(i0.shape[0]):
        bend_element_blocks_gauss_newton(x, i0[e], i1[e], i2[e], box, k[e], cos0[e], sin0[e], K, e)


@njit(cache=True, inline="always")
def bend_rate_at(frame, v, p, q, s):
    """(ċ, g_a, g_b, sin² θ) of the triple (p, q, s) at its :func:`bend_frame`: the rate of c = â·b̂.

    With ∇_α c = s_aα g_a + s_bα g_b (:func:`bend_gradients`), ċ = Σ_α ∇_α c · v_α
    = g_a · (v_q − v_p) + g_b · (v_s − v_q).
    """
    la, lb, c, ah, bh = frame
    sn = bend_sine(ah, bh)
    ga, gb = bend_gradients(la, lb, c, ah, bh)
    cdot = 0.0
    for r in range(3):
        cdot += ga[r] * (v[q, r] - v[p, r]) + gb[r] * (v[s, r] - v[q, r])
    return cdot, ga, gb, sn * sn


@njit(cache=True, inline="always")
def bend_damping_forces_at(frame, v, p, q, s, kd, f):
    """Add the viscous bend-angle force of the triple (p, q, s) into f: f = −kd θ̇ ∇θ.

    The dissipation is R = kd/2 θ̇² with θ = arccos c, so ∇θ = −∇c / sin θ,
    θ̇ = −ċ / sin θ, and::

        f_α = −kd θ̇ ∇_α θ = −kd ċ ∇_α c / sin² θ

    bounded as θ → 0 (∇c and ċ are O(θ)). At sin θ <= SINE_MIN, where the
    direction of ∇θ is undefined, the force is 0, as for a degenerate triple.
    """
    la = frame[0]
    if la == 0.0:
        return
    cdot, ga, gb, s2 = bend_rate_at(frame, v, p, q, s)
    if s2 <= SINE_MIN * SINE_MIN:
        return
    w = -kd * cdot / s2
    for r in range(3):  # f_α = w (s_aα g_a + s_bα g_b)
        f[p, r] -= w * ga[r]
        f[q, r] += w * (ga[r] - gb[r])
        f[s, r] += w * gb[r]


@njit(cache=True, parallel=True)
def bend_damping_forces(x, v, i0, i1, i2, box, kd, order, starts, f):
    """:func:`bend_damping_forces_at` of every triple, added into f (blocks of ``_kernels.partition`` in parallel)."""
    B = starts.shape[0] - 2
    for b in prange(B):
        for j in range(starts[b], starts[b + 1]):
            e = order[j]
            p, q, s = i0[e], i1[e], i2[e]
            bend_damping_forces_at(bend_frame(x, p, q, s, box), v, p, q, s, kd[e], f)
    for j in range(starts[B], starts[B + 1]):
        e = order[j]
        p, q, s = i0[e], i1[e], i2[e]
        bend_damping_forces_at(bend_frame(x, p, q, s, box), v, p, q, s, kd[e], f)


@njit(cache=True, fastmath=CONTRACT)
def bend_damping_blocks_at(frame, v, p, q, s, kd, definite, K, D, e):
    """Blocks K[e] = ∂f/∂p and D[e] = ∂f/∂v (m, 3, 3, 3, 3) of :func:`bend_damping_forces_at`, exactly.

    With f = −kd ċ ∇c / s², s² = sin² θ = 1 − c², H = ∇²c (:func:`bend_blocks_at`
    with U = −c) and ∇ċ = H v, ∇(1/s²) = 2c ∇c / s⁴::

        D[α, β] = −kd/s² ∇_α c ∇_β cᵀ
        K[α, β] = −kd/s² [∇_α c (H v)_βᵀ + ċ H[α, β] + (2 c ċ / s²) ∇_α c ∇_β cᵀ]

    D is negative semi-definite. K is not symmetric; with ``definite`` it is
    dropped (0), as the damping part of a spring is (Baraff & Witkin 1998).
    """
    sa, sb = BEND_SA, BEND_SB
    la, lb, c, ah, bh = frame
    for al in range(3):
        for be in range(3):
            for r in range(3):
                for t in range(3):
                    D[e, al, be, r, t] = 0.0
    if la == 0.0:
        K[e] = 0.0
        return
    cdot, ga, gb, s2 = bend_rate_at(frame, v, p, q, s)
    if s2 <= SINE_MIN * SINE_MIN:
        K[e] = 0.0
        return
    h = -kd / s2
    idx = (p, q, s)
    for al in range(3):
        for be in range(3):
            for r in range(3):
                for t in range(3):
                    D[e, al, be, r, t] = h * (sa[al] * ga[r] + sb[al] * gb[r]) * (sa[be] * ga[t] + sb[be] * gb[t])
    if definite:
        K[e] = 0.0
        return
    bend_blocks_at(frame, 2.0, 1.0, 0.0, K, e)  # K[e] = H, the Hessian of c (w1 = 1, w2 = 0)
    Hv = np.zeros((3, 3))
    for be in range(3):
        for t in range(3):
            for ga_ in range(3):
                for u in range(3):
                    Hv[be, t] += K[e, be, ga_, t, u] * v[idx[ga_], u]
    w = 2.0 * c * cdot / s2
    for al in range(3):
        for be in range(3):
            for r in range(3):
                gr = sa[al] * ga[r] + sb[al] * gb[r]
                for t in range(3):
                    gt = sa[be] * ga[t] + sb[be] * gb[t]
                    K[e, al, be, r, t] = h * (gr * Hv[be, t] + cdot * K[e, al, be, r, t] + w * gr * gt)


@njit(cache=True, parallel=True)
def bend_damping_blocks(x, v, i0, i1, i2, box, kd, definite, K, D):
    """:func:`bend_damping_blocks_at` of every triple."""
    for e in prange(i0.shape[0]):
        p, q, s = i0[e], i1[e], i2[e]
        bend_damping_blocks_at(bend_frame(x, p, q, s, box), v, p, q, s, kd[e], definite, K, D, e)
