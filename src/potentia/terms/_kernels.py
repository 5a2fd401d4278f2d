"""Compiled element kernels: one implementation of each formula of the note.

Notation (note §4; see the Theory page, :doc:`/theory/radial`). For an element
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

Degenerate geometry (see the Theory page, :doc:`/theory/errata`): when ``l <=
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
    out = np.ascontiguousarray(np.stack([edges, 1.0 / edges]))
    out.flags.writeable = False  # read-only as OPEN_SPACE is: one compiled specialisation of each kernel, not two
    return out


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


@njit(cache=True, parallel=True)
def wrap_positions(x, box, images):
    """Wrap every coordinate of x (n, 3) into [0, L) of the box (3,), in place (:func:`wrap`), adding s to images."""
    for i in prange(x.shape[0]):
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


@njit(cache=True, parallel=True)
def separations(x, ia, ib, box, out):
    """out[e] = d = x[ia[e]] − x[ib[e]] (m, 3), minimum images in a periodic ``box``."""
    for e in prange(ia.shape[0]):
        out[e, 0], out[e, 1], out[e, 2] = separation(x, ia[e], x, ib[e], box)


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
    return axial_frame_of(d0, d1, d2, (va[i, 0] - vb[j, 0], va[i, 1] - vb[j, 1], va[i, 2] - vb[j, 2]))


@njit(cache=True, inline="always")
def axial_frame_of(d0, d1, d2, dv):
    """(l, u, Δv) of :func:`axial_frame` from the separation d and the relative velocity Δv (a 3-tuple).

    The one formula of the frame, for kernels that hold d themselves (the strand solver's lanes).
    """
    l = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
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

    Damping part (see the Theory page, :doc:`/theory/constraints`)::

        ∂f_k/∂v_k = −kd u uᵀ
        ∂f_k/∂p_k += −(kd / l) [(u·Δv) P + u Δvᵀ P]

    With ``definite`` the coefficients φ'' and φ'/l are clamped at 0 (for a
    spring, (1 − L/l) clamped at 0: Choi & Ko 2002) and the non-symmetric
    damping block is dropped (Baraff & Witkin 1998), so the block is negative
    semi-definite. The other blocks of the element are ±K[e] (PAIR_SIGNS).
    Zero blocks for coincident points.
    """
    coefficients = axial_block_coefficients(frame, kind, p0, p1, kd, definite)
    for r in range(3):
        for t in range(3):
            K[e, r, t], D[e, r, t] = axial_block_entry(coefficients, frame[1], r, t)


@njit(cache=True, inline="always")
def axial_block_coefficients(frame, kind, p0, p1, kd, definite):
    """(a, b, c, kd', u·Δv, P Δv) of :func:`axial_blocks_at`'s blocks: a = φ'', b = φ'/l, c = kd'/l, kd' = kd or 0.

    All zero for coincident points (zero blocks). With ``definite`` a and b are clamped at 0 and c is 0.
    """
    l, u, dv = frame
    if l <= COINCIDENT:
        return 0.0, 0.0, 0.0, 0.0, 0.0, (0.0, 0.0, 0.0)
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
    return a, b, c, damping, udv, w


@njit(cache=True, inline="always")
def axial_block_entry(coefficients, u, r, t):
    """Entry (r, t) of K[e] = ∂f_k/∂p_k and of D[e] = ∂f_k/∂v_k (:func:`axial_blocks_at`), from its coefficients::

    K_rt = −(a u_r u_t + b P_rt) − c ((u·Δv) P_rt + u_r (P Δv)_t),   D_rt = −kd' u_r u_t
    """
    a, b, c, damping, udv, w = coefficients
    uu = u[r] * u[t]
    P = (1.0 if r == t else 0.0) - uu
    return -(a * uu + b * P) - c * (udv * P + u[r] * w[t]), -damping * uu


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
