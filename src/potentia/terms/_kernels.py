"""Compiled element kernels: one implementation of each formula of the note.

Notation (note §4 and NOTES.md, "Second derivatives"). For an element
joining a point ``k`` and a point ``l``::

    d = p_k − p_l,   l = |d|,   u = d / l,   P = I3 − u uᵀ,   Δv = v_k − v_l

**Parallel and deterministic.** The particles are cut into B contiguous
index blocks (B = the number of threads) and :func:`partition` sorts the
elements into those lying inside one block and the rest, the boundary. Force
kernels add the forces of each block's interior elements in parallel, one
thread per block, and those of the boundary elements afterwards, serially. No
two threads ever add into the same particle, so there is no race, and every
particle receives its contributions in a fixed order: the same bits on every
run with the same thread count. Meshes numbered along strands or rows (every
generator) have few boundary elements. Block kernels write each element's
own blocks, in parallel.

Kernels take the two end points from separate arrays (``xa[ia]`` and
``xb[ib]``) so that the same formula serves particle pairs (xa is xb) and
particles against a fixed point (the sphere collider, where xb holds the
centre).

**Periodic boxes.** Every kernel of a pair or a triple measures its
separations with :func:`separation`, the minimum image d − L rint(d / L) in
an orthorhombic periodic box. The box reaches the kernels as the (2, 3) array
``box`` = [L; 1/L] of :func:`image_box`, rows of zeros in open space (and for
a particle against a collider's own point, which is not a pair of particles). A
coordinate is wrapped into [0, L) by :func:`wrap`, the one wrap of the system and of the
neighbour lists.

Degenerate geometry (NOTES.md, "Degenerate cases"): when ``l <=
COINCIDENT`` the direction u is undefined. The element then exerts no force
and contributes zero blocks: the force's average over all directions, and
the only choice that never produces a NaN.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

#: Floating-point contraction only (a·b + c as one fused multiply-add), for the
#: block kernels of the implicit step: no reassociation, NaN and inf kept.
CONTRACT = {"contract"}

#: Below this many particles kernels run on one thread, in the simulator's steps and in the cutoff
#: pair terms' kernels wherever they are called: waking the threads costs more than they save, and
#: far more on a machine whose other cores are busy. The bits are the same either way.
PARALLEL_MIN_PARTICLES = 8000

#: Separation (length units) at or below which two points count as coincident.
COINCIDENT = 1e-30

#: The kernels' ``box`` of open space (see :func:`image_box`).
OPEN_SPACE = np.zeros((2, 3))
OPEN_SPACE.flags.writeable = False


def image_box(box) -> np.ndarray:
    """The kernels' (2, 3) ``box`` argument [L; 1/L] of a periodic box's edges L (3,); :data:`OPEN_SPACE` for None."""
    if box is None:
        return OPEN_SPACE
    edges = np.asarray(box, dtype=np.float64)
    return np.ascontiguousarray(np.stack([edges, 1.0 / edges]))


@njit(cache=True, inline="always")
def minimum_image(d0, d1, d2, L, inv):
    """d − L rint(d / L), componentwise (inv = 1/L): the shortest of the separations d + nL, n integer.

    It is the separation of the two nearest images in an orthorhombic periodic box, exact
    while every |d_r| < L_r / 2 is as far as any pair term reaches.
    """
    return d0 - L[0] * np.rint(d0 * inv[0]), d1 - L[1] * np.rint(d1 * inv[1]), d2 - L[2] * np.rint(d2 * inv[2])


@njit(cache=True, inline="always")
def wrap(y, L):
    """(y − s L, s) with s = ⌊y / L⌋: the coordinate y moved into the periodic interval [0, L), and by how many L.

    Where y − s L rounds up to L itself (y a hair below 0), the result is 0 and s + 1, so that it
    lies in [0, L) always: y = L wraps to 0, y = −0.0 stays as it is (s = 0). A y whose s is not
    finite is returned as it is, with s = 0. :meth:`ParticleSystem.wrap <potentia.ParticleSystem.wrap>`
    and the neighbour lists' cells (``_neighbours``) wrap through this one function.
    """
    s = math.floor(y / L)
    if s == 0.0 or not math.isfinite(s):
        return y, 0.0
    y = y - s * L
    if y >= L:
        return 0.0, s + 1.0
    return y, s


@njit(cache=True)
def wrap_positions(x, box, images):
    """Wrap every coordinate of x (n, 3) into [0, L) of the box (3,), in place (:func:`wrap`), adding s to images."""
    for i in range(x.shape[0]):
        for r in range(3):
            y, s = wrap(x[i, r], box[r])
            x[i, r] = y
            images[i, r] += int(s)


@njit(cache=True, inline="always")
def separation(xa, i, xb, j, box):
    """d = xa[i] − xb[j], by :func:`minimum_image` in a periodic box (``box`` of :func:`image_box`)."""
    d0 = xa[i, 0] - xb[j, 0]
    d1 = xa[i, 1] - xb[j, 1]
    d2 = xa[i, 2] - xb[j, 2]
    if box[1, 0] != 0.0:
        return minimum_image(d0, d1, d2, box[0], box[1])
    return d0, d1, d2


# Radial profiles φ(l) of :func:`radial_profile`, selected per kernel call.
SPRING = 0  # φ = p0/2 (l − p1)²: a spring of stiffness p0 and rest length p1
POWER = 1  # φ = p0 l^p1: the power law of note §4
CONTACT = 2  # φ = p0/2 min(l − p1, 0)²: pushes out to distance p1 (sphere collider)
TABLE = 3  # φ' = p0[e], φ'' = p1[e] given per element (a RadialPair written in NumPy)


@njit(cache=True)
def partition(elements, n, blocks):
    """Order elements (m, q) by block: (order (m,), starts (blocks + 2,)).

    Particle i belongs to block i·blocks // n. Elements order[starts[b]:starts[b + 1]]
    have all their particles in block b; order[starts[blocks]:] are the rest.
    Negative indices (no particle: a fixed point) are ignored.
    """
    m, q = elements.shape
    cls = np.empty(m, dtype=np.int64)
    counts = np.zeros(blocks + 2, dtype=np.int64)
    for e in range(m):
        b = -1
        for a in range(q):
            i = elements[e, a]
            if i < 0:
                continue
            bi = i * blocks // n
            if b == -1:
                b = bi
            elif bi != b:
                b = blocks
                break
        if b == -1:
            b = blocks
        cls[e] = b
        counts[b + 1] += 1
    starts = np.cumsum(counts)
    fill = starts[:-1].copy()
    order = np.empty(m, dtype=np.int64)
    for e in range(m):
        order[fill[cls[e]]] = e
        fill[cls[e]] += 1
    return order, starts


@njit(cache=True, parallel=True)
def element_separations(xa, ia, xb, ib, box, out):
    """out[e] = d = xa[ia[e]] − xb[ib[e]] (m, 3), minimum images in a periodic ``box`` (:func:`separation`)."""
    for e in prange(ia.shape[0]):
        out[e, 0], out[e, 1], out[e, 2] = separation(xa, ia[e], xb, ib[e], box)


@njit(cache=True, parallel=True)
def element_lengths(xa, ia, xb, ib, box, out):
    """out[e] = l = |xa[ia[e]] − xb[ib[e]]| (minimum image in a periodic ``box``)."""
    for e in prange(ia.shape[0]):
        d0, d1, d2 = separation(xa, ia[e], xb, ib[e], box)
        out[e] = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)


@njit(cache=True, inline="always")
def power(l, e):
    """l**e, by repeated multiplication when e is a small integer (gravity's l^−2, l^−3); 0^−|e| = inf."""
    if l == 0.0 and e < 0.0:
        return math.inf
    n = int(e)
    if n == e and -8 <= n <= 8:
        base = l if n >= 0 else 1.0 / l
        r = 1.0
        for _ in range(abs(n)):
            r *= base
        return r
    return l**e


@njit(cache=True, inline="always")
def radial_profile(kind, l, p0, p1):
    """(φ'(l), φ''(l), damping on?) of the radial profile ``kind`` (SPRING, POWER, CONTACT, TABLE)."""
    if kind == SPRING:
        return p0 * (l - p1), p0, 1.0
    if kind == POWER:
        return p0 * p1 * power(l, p1 - 1.0), p0 * p1 * (p1 - 1.0) * power(l, p1 - 2.0), 1.0
    if kind == CONTACT:
        if l < p1:
            return p0 * (l - p1), p0, 1.0
        return 0.0, 0.0, 0.0
    return p0, p1, 1.0


@njit(cache=True, inline="always")
def contact_free(xa, i, xb, j, radius):
    """Whether l = |xa[i] − xb[j]| >= radius, where the CONTACT profile gives no force and zero blocks."""
    d0 = xa[i, 0] - xb[j, 0]
    d1 = xa[i, 1] - xb[j, 1]
    d2 = xa[i, 2] - xb[j, 2]
    return math.sqrt(d0 * d0 + d1 * d1 + d2 * d2) >= radius


@njit(cache=True)
def radial_energy(xa, ia, xb, ib, box, kind, p0, p1):
    """U = Σ_e φ(l_e) for the SPRING, POWER and CONTACT profiles (serial: a fixed summation order)."""
    U = 0.0
    for e in range(ia.shape[0]):
        d0, d1, d2 = separation(xa, ia[e], xb, ib[e], box)
        l = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        if kind == SPRING:
            U += 0.5 * p0[e] * (l - p1[e]) ** 2
        elif kind == POWER:
            U += p0[e] * power(l, p1[e])
        elif l < p1[e]:
            U += 0.5 * p0[e] * (l - p1[e]) ** 2
    return U


@njit(cache=True, inline="always")
def axial_frame(xa, va, i, xb, vb, j, box):
    """(l, u, Δv) of the element d = xa[i] − xb[j] (:func:`separation`): l = |d|, u = d / l, Δv = va[i] − vb[j].

    u = 0 for coincident points.
    """
    d0, d1, d2 = separation(xa, i, xb, j, box)
    l = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    dv = (va[i, 0] - vb[j, 0], va[i, 1] - vb[j, 1], va[i, 2] - vb[j, 2])
    if l <= COINCIDENT:
        return l, (0.0, 0.0, 0.0), dv
    return l, (d0 / l, d1 / l, d2 / l), dv


@njit(cache=True, inline="always")
def axial_force_at(frame, kind, p0, p1, kd):
    """s u with f_k = −s u: the force of a radial potential φ(l) plus axial damping (note §4, §5).

    f_k = −(φ'(l) + kd (u·Δv)) u,   f_l = −f_k

    For the rest-length spring φ = ks/2 (l − L)², this is the note's §5
    result f_i = −(δ_ki − δ_li) u (ks (l − L) + kd uᵀ(v_k − v_l)); for a
    power law φ = k l^α it is §4 with kd = 0. Zero for coincident points.
    ``frame`` is :func:`axial_frame` of the element.
    """
    l, u, dv = frame
    if l <= COINCIDENT:
        return 0.0, 0.0, 0.0
    s, _, on = radial_profile(kind, l, p0, p1)
    if kd != 0.0 and on != 0.0:
        s += kd * (u[0] * dv[0] + u[1] * dv[1] + u[2] * dv[2])
    return s * u[0], s * u[1], s * u[2]


@njit(cache=True, inline="always")
def axial_force(xa, va, i, xb, vb, j, box, kind, p0, p1, kd):
    """:func:`axial_force_at` of the element xa[i] − xb[j]."""
    return axial_force_at(axial_frame(xa, va, i, xb, vb, j, box), kind, p0, p1, kd)


@njit(cache=True, inline="always")
def _add_axial(xa, va, ia, xb, vb, ib, box, kind, p0, p1, kd, e, fa, fb, both):
    i, j = ia[e], ib[e]
    F0, F1, F2 = axial_force(xa, va, i, xb, vb, j, box, kind, p0[e], p1[e], kd[e])
    fa[i, 0] -= F0
    fa[i, 1] -= F1
    fa[i, 2] -= F2
    if both:
        fb[j, 0] += F0
        fb[j, 1] += F1
        fb[j, 2] += F2


@njit(cache=True, parallel=True)
def axial_forces(xa, va, ia, xb, vb, ib, box, kind, p0, p1, kd, order, starts, fa, fb, both):
    """Add :func:`axial_force` of every element into fa (and, if ``both``, −it into fb).

    Blocks of :func:`partition` in parallel, then the boundary elements.
    """
    B = starts.shape[0] - 2
    for b in prange(B):
        for k in range(starts[b], starts[b + 1]):
            _add_axial(xa, va, ia, xb, vb, ib, box, kind, p0, p1, kd, order[k], fa, fb, both)
    for k in range(starts[B], starts[B + 1]):
        _add_axial(xa, va, ia, xb, vb, ib, box, kind, p0, p1, kd, order[k], fa, fb, both)


@njit(cache=True, inline="always")
def axial_blocks_at(frame, kind, p0, p1, kd, definite, K, D, e):
    """K[e] = ∂f_k/∂p_k and D[e] = ∂f_k/∂v_k of one element of :func:`axial_forces`, at its :func:`axial_frame`.

    Elastic part (∂u/∂p_k = P / l, note §4)::

        ∂f_k/∂p_k = −[φ''(l) u uᵀ + (φ'(l) / l) P]

    Damping part (NOTES.md)::

        ∂f_k/∂v_k = −kd u uᵀ
        ∂f_k/∂p_k += −(kd / l) [(u·Δv) P + u Δvᵀ P]

    With ``definite`` the coefficients φ'' and φ'/l are clamped at 0 (for a
    spring, (1 − L/l) clamped at 0: Choi & Ko 2002) and the non-symmetric
    damping block is dropped (Baraff & Witkin 1998), so the block is negative
    semi-definite. The other blocks of the element are ±K[e] (PAIR_SIGNS).
    Zero blocks for coincident points.
    """
    l, u, dv = frame
    if l <= COINCIDENT:
        for r in range(3):
            for t in range(3):
                K[e, r, t] = 0.0
                D[e, r, t] = 0.0
        return
    udv = u[0] * dv[0] + u[1] * dv[1] + u[2] * dv[2]
    w = (dv[0] - udv * u[0], dv[1] - udv * u[1], dv[2] - udv * u[2])  # P Δv
    dphi, a, on = radial_profile(kind, l, p0, p1)
    b = dphi / l
    damping = kd * on
    c = damping / l
    if definite:
        a = max(a, 0.0)
        b = max(b, 0.0)
        c = 0.0
    for r in range(3):
        for t in range(3):
            uu = u[r] * u[t]
            P = (1.0 if r == t else 0.0) - uu
            K[e, r, t] = -(a * uu + b * P) - c * (udv * P + u[r] * w[t])
            D[e, r, t] = -damping * uu


@njit(cache=True, inline="always")
def axial_element_blocks(xa, va, i, xb, vb, j, box, kind, p0, p1, kd, definite, K, D, e):
    """:func:`axial_blocks_at` of the element xa[i] − xb[j]."""
    axial_blocks_at(axial_frame(xa, va, i, xb, vb, j, box), kind, p0, p1, kd, definite, K, D, e)


@njit(cache=True, parallel=True)
def axial_blocks(xa, va, ia, xb, vb, ib, box, kind, p0, p1, kd, definite, K, D):
    """Blocks K[e] = ∂f_k/∂p_k and D[e] = ∂f_k/∂v_k of every element of :func:`axial_forces`.

    Each is :func:`axial_element_blocks`; the other blocks of an element are ±B (PAIR_SIGNS).
    """
    for e in prange(ia.shape[0]):
        axial_element_blocks(xa, va, ia[e], xb, vb, ib[e], box, kind, p0[e], p1[e], kd[e], definite, K, D, e)


@njit(cache=True, inline="always")
def _add_linear(x, v, ik, il, box, ks, kd, e, f):
    i, j = ik[e], il[e]
    d = separation(x, i, x, j, box)
    for r in range(3):
        fr = ks[e] * d[r] + kd[e] * (v[i, r] - v[j, r])
        f[i, r] -= fr
        f[j, r] += fr


@njit(cache=True, parallel=True)
def linear_pair_forces(x, v, ik, il, box, ks, kd, order, starts, f):
    """Forces of the zero-rest-length damped spring C = p_k − p_l (note §5), added into f.

    f_k = −(ks (p_k − p_l) + kd (v_k − v_l)),   f_l = −f_k
    """
    B = starts.shape[0] - 2
    for b in prange(B):
        for k in range(starts[b], starts[b + 1]):
            _add_linear(x, v, ik, il, box, ks, kd, order[k], f)
    for k in range(starts[B], starts[B + 1]):
        _add_linear(x, v, ik, il, box, ks, kd, order[k], f)


@njit(cache=True, inline="always")
def bend_frame(x, p, q, s, box):
    """(|a|, |b|, â·b̂, â, b̂) of a = p_q − p_p, b = p_s − p_q (note §6); â, b̂ as 3-tuples.

    a and b are minimum-image separations (:func:`separation`) in a periodic ``box``. Returns
    |a| = |b| = 0 and â·b̂ = 1 when a segment is degenerate (length <= COINCIDENT).
    """
    a0, a1, a2 = separation(x, q, x, p, box)
    b0, b1, b2 = separation(x, s, x, q, box)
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
    la, lb, c, ah, bh = frame
    if la == 0.0:
        return
    sn = bend_sine(ah, bh) if sin0 != 0.0 else 0.0
    w1 = bend_weights(k, c, sn, cos0, sin0)[0]
    for r in range(3):  # f0 = −w1 g_a, f2 = w1 g_b, one component at a time (inlined)
        ga, gb = bend_gradient(la, lb, c, ah, bh, r)
        f0 = -w1 * ga
        f2 = w1 * gb
        f[p, r] += f0
        f[s, r] += f2
        f[q, r] -= f0 + f2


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
    f2 = k/(2|b|) (â − (â·b̂) b̂). Zero when a segment has zero length (NOTES.md).
    """
    B = starts.shape[0] - 2
    for b in prange(B):
        for j in range(starts[b], starts[b + 1]):
            bend_element_forces(x, i0, i1, i2, box, k, cos0, sin0, order[j], f)
    for j in range(starts[B], starts[B + 1]):
        bend_element_forces(x, i0, i1, i2, box, k, cos0, sin0, order[j], f)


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

    (−(k/2) ∇θ ∇θᵀ, exact at the rest angle). Where s <= SINE_MIN the
    straight form is used.
    """
    sa, sb = BEND_SA, BEND_SB
    la, lb, c, ah, bh = frame
    if la == 0.0:
        K[e] = 0.0
        return
    sn = bend_sine(ah, bh) if sin0 != 0.0 else 0.0
    if sn > SINE_MIN:
        h = -0.5 * k / (sn * sn)
        ga, gb = bend_gradients(la, lb, c, ah, bh)
        for al in range(3):
            for be in range(3):
                for r in range(3):
                    for t in range(3):
                        gr = sa[al] * ga[r] + sb[al] * gb[r]
                        gt = sa[be] * ga[t] + sb[be] * gb[t]
                        K[e, al, be, r, t] = h * gr * gt
        return
    h = -0.5 * k
    iaa, ibb, iab = 1.0 / (la * la), 1.0 / (lb * lb), 1.0 / (la * lb)
    for r in range(3):
        for t in range(3):
            delta = 1.0 if r == t else 0.0
            A = (delta - ah[r] * ah[t]) * iaa
            B = (delta - bh[r] * bh[t]) * ibb
            # P_a P_b [r, t] = δ − â_r â_t − b̂_r b̂_t + c â_r b̂_t, and its transpose
            X = (delta - ah[r] * ah[t] - bh[r] * bh[t] + c * ah[r] * bh[t]) * iab
            Xt = (delta - ah[r] * ah[t] - bh[r] * bh[t] + c * bh[r] * ah[t]) * iab
            K[e, 0, 0, r, t] = h * A
            K[e, 0, 2, r, t] = h * X
            K[e, 2, 0, r, t] = h * Xt
            K[e, 2, 2, r, t] = h * B
            K[e, 0, 1, r, t] = h * (-A - X)
            K[e, 1, 0, r, t] = h * (-A - Xt)
            K[e, 2, 1, r, t] = h * (-Xt - B)
            K[e, 1, 2, r, t] = h * (-X - B)
            K[e, 1, 1, r, t] = h * (A + X + Xt + B)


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
    """:func:`bend_damping_forces_at` of every triple, added into f (blocks of :func:`partition` in parallel)."""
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


@njit(cache=True, inline="always")
def drag_at(c, v, i):
    """f_i = −c v_i of linear drag on particle i, as three components (∂f_i/∂v_i = −c I)."""
    return -c * v[i, 0], -c * v[i, 1], -c * v[i, 2]


@njit(cache=True, parallel=True)
def drag_forces(c, v, f):
    """f_i += −c_i v_i for every particle (:func:`drag_at`)."""
    for i in prange(f.shape[0]):
        F0, F1, F2 = drag_at(c[i], v, i)
        f[i, 0] += F0
        f[i, 1] += F1
        f[i, 2] += F2


@njit(cache=True, parallel=True)
def add_scaled_rows(f, c, v):
    """f[i] += c[i] v[i] (drag: c = −coefficient)."""
    for i in prange(f.shape[0]):
        for r in range(3):
            f[i, r] += c[i] * v[i, r]


@njit(cache=True, parallel=True)
def all_finite(a, b):
    """Whether every entry of the (n, 3) arrays a and b is finite."""
    bad = 0
    for i in prange(a.shape[0]):
        for r in range(3):
            if not (math.isfinite(a[i, r]) and math.isfinite(b[i, r])):
                bad += 1
    return bad == 0


@njit(cache=True, parallel=True)
def scale_rows(f, c):
    """f[i] *= c[i]."""
    for i in prange(f.shape[0]):
        for r in range(3):
            f[i, r] *= c[i]


@njit(cache=True, parallel=True)
def copy_state(x, v, x1, v1):
    """x[...] = x1, v[...] = v1, over (n, 3) arrays."""
    for i in prange(x.shape[0]):
        for r in range(3):
            x[i, r] = x1[i, r]
            v[i, r] = v1[i, r]


@njit(cache=True, inline="always")
def _add_power_pair(x, w, i, j, box, k, alpha, f):
    """f_i += F, f_j −= F with F = −k w_i w_j α l^(α−2) d, d = p_i − p_j (note §4, power law)."""
    d0, d1, d2 = separation(x, i, x, j, box)
    l = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    if l <= COINCIDENT:
        return
    dphi, _, _ = radial_profile(POWER, l, k * w[i] * w[j], alpha)
    s = dphi / l
    f[i, 0] -= s * d0
    f[i, 1] -= s * d1
    f[i, 2] -= s * d2
    f[j, 0] += s * d0
    f[j, 1] += s * d1
    f[j, 2] += s * d2


@njit(cache=True, parallel=True)
def all_pairs_power_forces(x, w, box, k, alpha, bounds, schedule, f):
    """Forces of U = Σ_{i<j} k w_i w_j |p_i − p_j|^α over all pairs, each pair evaluated once.

    The particles are cut into B blocks (``bounds``, B + 1 offsets) and the block
    pairs are played as a round-robin tournament (``schedule``: rounds x matches x 2,
    a block against itself in the first round): within a round no two matches share
    a block, so the matches run in parallel without two threads ever writing one
    particle, and every particle receives its forces in a fixed order.
    """
    for r in range(schedule.shape[0]):
        for m in prange(schedule.shape[1]):
            I, J = schedule[r, m, 0], schedule[r, m, 1]
            if I < 0:
                continue
            for i in range(bounds[I], bounds[I + 1]):
                start = i + 1 if I == J else bounds[J]
                for j in range(start, bounds[J + 1]):
                    _add_power_pair(x, w, i, j, box, k, alpha, f)


@njit(cache=True)
def all_pairs_power_energy(x, w, box, k, alpha):
    """U = Σ_{i<j} k w_i w_j |p_i − p_j|^α (serial: a fixed summation order)."""
    U = 0.0
    n = x.shape[0]
    for i in range(n):
        for j in range(i + 1, n):
            d0, d1, d2 = separation(x, i, x, j, box)
            U += k * w[i] * w[j] * power(math.sqrt(d0 * d0 + d1 * d1 + d2 * d2), alpha)
    return U


# -- one-sided penalties (note §5): the plane's here, and the mesh collider's (terms/mesh.py) --------
@njit(cache=True, inline="always")
def penalty_multiplier(C, g0, g1, g2, w0, w1, w2, ks, kd):
    """λ = ks C + kd ∇C·w of a one-sided penalty with ∇C = g, at the velocity w relative to the surface.

    While C < 0 the force is f = −λ ∇C (note §5: U = ks/2 min(C, 0)², damped along ∇C); the
    caller tests C.
    """
    return ks * C + kd * (g0 * w0 + g1 * w1 + g2 * w2)


@njit(cache=True, inline="always")
def penalty_block(g0, g1, g2, on, k, out, e):
    """out[e] = −k (on g gᵀ): ∂f/∂p (k = ks) or ∂f/∂v (k = kd) of a one-sided penalty with ∇C = g.

    The part in ∇²C aside (zero for a plane); ``on`` is 1 while C < 0, else 0 (a zero block).
    """
    g = (g0, g1, g2)
    for r in range(3):
        for t in range(3):
            out[e, r, t] = -k * (on * g[r] * g[t])


@njit(cache=True, inline="always")
def plane_penalty(x, v, i, q, nrm, ks, kd):
    """(λ, on) of particle i against the half-space C = n·(p − q) >= 0 (note §5, one-sided).

    While C < 0: λ = ks C + kd n·v (:func:`penalty_multiplier`) and on = 1, and the force is
    f = −λ n; else (0, 0).
    """
    C = nrm[0] * (x[i, 0] - q[0]) + nrm[1] * (x[i, 1] - q[1]) + nrm[2] * (x[i, 2] - q[2])
    if C < 0.0:
        return penalty_multiplier(C, nrm[0], nrm[1], nrm[2], v[i, 0], v[i, 1], v[i, 2], ks, kd), 1.0
    return 0.0, 0.0


@njit(cache=True, inline="always")
def plane_element_blocks(x, v, i, q, nrm, ks, kd, K, D, e):
    """K[e] = ∂f/∂p = −ks n nᵀ and D[e] = ∂f/∂v = −kd n nᵀ of particle i while C < 0, else 0 (:func:`penalty_block`)."""
    _, on = plane_penalty(x, v, i, q, nrm, ks, kd)
    penalty_block(nrm[0], nrm[1], nrm[2], on, ks, K, e)
    penalty_block(nrm[0], nrm[1], nrm[2], on, kd, D, e)


@njit(cache=True, parallel=True)
def plane_forces(x, v, q, nrm, ks, kd, f):
    """Half-space penalty f = −λ n of every particle (:func:`plane_penalty`), added into f."""
    for i in prange(x.shape[0]):
        lam, _ = plane_penalty(x, v, i, q, nrm, ks, kd)
        for r in range(3):
            f[i, r] -= lam * nrm[r]


@njit(cache=True, parallel=True)
def plane_blocks(x, v, q, nrm, ks, kd, K, D):
    """Blocks K[i], D[i] (n, 3, 3) of every particle: :func:`plane_element_blocks`."""
    for i in prange(x.shape[0]):
        plane_element_blocks(x, v, i, q, nrm, ks, kd, K, D, i)
