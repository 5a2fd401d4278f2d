"""Compiled kernels of :class:`~potentia.terms.hair_interaction.HairInteraction`: a background grid.

Notation. The grid has spacing h and its nodes sit at h·c for integer c ∈ ℤ³
(the lattice is anchored at the origin; the particles' bounding box only
decides which nodes exist). Particle i lies in the cell a_i = ⌊x_i / h⌋ with
fractional coordinates t_i = x_i / h − a_i ∈ [0, 1)³, and its trilinear weight
to the corner c = a_i + o, o ∈ {0, 1}³, is::

    w_ic = φ_0 φ_1 φ_2,   φ_d = t_d if o_d = 1 else 1 − t_d,   φ'_d = ∂φ_d/∂x_d = ±1/h

    ∇w_ic = (φ'_0 φ_1 φ_2, φ_0 φ'_1 φ_2, φ_0 φ_1 φ'_2)
    ∇²w_ic: zero diagonal, (d, e) entry φ'_d φ'_e φ_f for d ≠ e (f the third axis)

and 0 to every other node (Σ_c w_ic = 1). Node c has mass M_c = Σ_j w_jc m_j,
momentum P_c = Σ_j w_jc m_j v_j, velocity V_c = P_c / M_c (0 where M_c = 0)
and density ρ_c = M_c / h³.

**Storage.** Dense over the bounding box: the C_0 × C_1 × C_2 cells of the box
are numbered k = (c_0 C_1 + c_1) C_2 + c_2 (c relative to the box's lowest
cell), and its N = C + 1 nodes n = (c_0 N_1 + c_1) N_2 + c_2; node n holds
G[n] = (M, P_x, P_y, P_z). Only the corners of occupied cells are ever written
or read. A counting sort (:func:`sort_cells`, serial, O(n + cells)) puts the
particles in cell order, each as one record of R (its t, its cell's first node,
m and v), so that those of one slab c_0 are contiguous and every later pass
walks the grid cell by cell; the results come back to the particles through
the inverse permutation (:func:`scatter`).

**Parallel and deterministic.** Slab c_0 (the cells of first index c_0)
writes the node planes c_0 and c_0 + 1 only. The splat (:func:`splat`) cuts the
slabs into chunks of about equal particle counts, at most CHUNKS, and runs the
chunks in parallel, each slab by slab: a chunk writes the planes above its
first slab, and the plane below it, which the chunk beneath also writes, into a
private copy that is added after the chunks, in chunk order. No two threads
ever write one node, and since the chunks depend on the state only, every node
receives its sums in the same order whatever the number of threads. Every other
kernel is parallel over particles (or pairs), each iteration writing its own
entries only, or serial (the sort, the sums over nodes), so the results are the
same bits on any number of threads and on every run.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange


@njit(cache=True)
def copy_bounds(x, xc, inv_h, lohi):
    """xc[...] = x, and the box: lohi[0], lohi[1] = the lowest and highest cell ⌊x / h⌋ per axis (floats).

    NaN bounds when a position is not finite. Serial: one pass over the positions.
    """
    finite = True
    for r in range(3):
        lohi[0, r] = math.inf
        lohi[1, r] = -math.inf
    for i in range(x.shape[0]):
        for r in range(3):
            xc[i, r] = x[i, r]
            s = x[i, r] * inv_h
            if not math.isfinite(s):
                finite = False
            lohi[0, r] = min(lohi[0, r], s)
            lohi[1, r] = max(lohi[1, r], s)
    for a in range(2):
        for r in range(3):
            lohi[a, r] = math.floor(lohi[a, r]) if finite and math.isfinite(lohi[a, r]) else math.nan


@njit(cache=True, inline="always")
def _weight(t, o):
    """φ of one axis: t for the upper corner (o = 1), 1 − t for the lower one (o = 0)."""
    return t if o == 1 else 1.0 - t


@njit(cache=True, inline="always")
def _axis(t, o, inv_h):
    """(φ, φ') of one axis: φ of :func:`_weight`, φ' = ∂φ/∂x = 1/h for the upper corner, −1/h for the lower."""
    return _weight(t, o), (inv_h if o == 1 else -inv_h)


@njit(cache=True)  # not inline="always": Numba's parfor analysis rejects inlined tuples (exact_*_blocks)
def locate(x, i, inv_h, lo):
    """(a − lo, t) of particle i: its cell relative to the box (3 ints) and fractional coordinates (3 floats)."""
    s0, s1, s2 = x[i, 0] * inv_h, x[i, 1] * inv_h, x[i, 2] * inv_h
    f0, f1, f2 = math.floor(s0), math.floor(s1), math.floor(s2)
    return (int(f0) - lo[0], int(f1) - lo[1], int(f2) - lo[2]), (s0 - f0, s1 - f1, s2 - f2)


@njit(cache=True, inline="always")
def cell_index(c0, c1, c2, cd):
    """k = (c_0 C_1 + c_1) C_2 + c_2: the number of the local cell c in a box of C = ``cd`` cells."""
    return (c0 * cd[1] + c1) * cd[2] + c2


@njit(cache=True, inline="always")
def node_index(a0, a1, a2, cd):
    """n = (a_0 N_1 + a_1) N_2 + a_2 with N = C + 1: the number of the local node a in a box of C = ``cd`` cells.

    Linear in a: node_index(o) is also the offset of corner o of a cell from its corner (0, 0, 0).
    """
    return (a0 * (cd[1] + 1) + a1) * (cd[2] + 1) + a2


@njit(cache=True)
def corner(t, q, inv_h):
    """(w, ∇w, φ, φ') of corner q = 4 o_0 + 2 o_1 + o_2 of a cell, at fractional coordinates t.

    w = φ_0 φ_1 φ_2 and ∇w = (φ'_0 φ_1 φ_2, φ_0 φ'_1 φ_2, φ_0 φ_1 φ'_2) (see the module docstring).
    """
    p0, d0 = _axis(t[0], (q >> 2) & 1, inv_h)
    p1, d1 = _axis(t[1], (q >> 1) & 1, inv_h)
    p2, d2 = _axis(t[2], q & 1, inv_h)
    return p0 * p1 * p2, (d0 * p1 * p2, p0 * d1 * p2, p0 * p1 * d2), (p0, p1, p2), (d0, d1, d2)


@njit(cache=True)
def node_of(cell, q, cd):
    """Index of corner q = 4 o_0 + 2 o_1 + o_2 of the local cell ``cell``: :func:`node_index` of cell + o."""
    return node_index(cell[0] + ((q >> 2) & 1), cell[1] + ((q >> 1) & 1), cell[2] + (q & 1), cd)


@njit(cache=True)
def sort_cells(x, v, m, inv_h, lo, cd, keys, starts, order, rank, R):
    """Counting sort of the particles by cell (serial, stable, O(n + cells)), and their records in cell order.

    The cell of particle i is k = (c_0 C_1 + c_1) C_2 + c_2 (``keys[i]``). Afterwards the
    particles of cell k are order[starts[k]:starts[k + 1]], in increasing index, rank is the
    inverse permutation (order[rank[i]] = i), and R[p] (n, 8) holds particle i = order[p] as
    one cache line: (t_0, t_1, t_2, b, m_i, v_i), with b the node of its cell's corner (0, 0, 0)
    (an integer below MAX_NODES, exact in float64). Every later pass reads R in order, so the
    grid is visited cell by cell, not at random.
    """
    n = x.shape[0]
    cells = cd[0] * cd[1] * cd[2]
    for k in range(cells + 1):
        starts[k] = 0
    for i in range(n):
        c, _ = locate(x, i, inv_h, lo)
        k = cell_index(c[0], c[1], c[2], cd)
        keys[i] = k
        starts[k] += 1
    total = 0
    for k in range(cells):
        total += starts[k]
        starts[k] = total  # the end of cell k (inclusive prefix sum)
    starts[cells] = n
    for i in range(n - 1, -1, -1):  # backwards from each cell's end: starts[k] ends at the cell's start
        k = keys[i]
        starts[k] -= 1
        p = starts[k]
        order[p] = i
        rank[i] = p
        c, t = locate(x, i, inv_h, lo)
        R[p, 0], R[p, 1], R[p, 2] = t
        R[p, 3] = node_index(c[0], c[1], c[2], cd)
        R[p, 4], R[p, 5], R[p, 6], R[p, 7] = m[i], v[i, 0], v[i, 1], v[i, 2]


@njit(cache=True)
def _clear_corners(cd, starts, b0, lower, upper, G):
    """Zero the corners in node planes ``lower`` … ``upper`` of the occupied cells of slab b0 (if it exists)."""
    if b0 < 0 or b0 >= cd[0]:
        return
    for c1 in range(cd[1]):
        for c2 in range(cd[2]):
            k = cell_index(b0, c1, c2, cd)
            if starts[k + 1] > starts[k]:
                for a in range(2):
                    if lower <= b0 + a <= upper:
                        for b in range(2):
                            for c in range(2):
                                node = node_index(b0 + a, c1 + b, c2 + c, cd)
                                for r in range(4):
                                    G[node, r] = 0.0


#: The most chunks of slabs the splat runs in parallel (a count that depends on the state only, never on the
#: number of threads, so that the sums do not either).
CHUNKS = 16
#: Nodes of the chunks' private planes, at most (the chunk count is lowered for boxes of larger planes).
GHOST_NODES = 2**20


@njit(cache=True)
def _splat_slab(cd, starts, R, G, c0, ghost, private):
    """Add the particles of slab c0 into node planes c0 and c0 + 1: G[c] += w_ic m_i (1, v_i).

    With ``private``, the additions to plane c0 go to ``ghost`` (that plane's nodes) instead.
    """
    plane = node_index(1, 0, 0, cd)
    slab = cd[1] * cd[2]
    for p in range(starts[c0 * slab], starts[(c0 + 1) * slab]):
        t0, t1, t2 = R[p, 0], R[p, 1], R[p, 2]
        base = int(R[p, 3])
        mi, v0, v1, v2 = R[p, 4], R[p, 5], R[p, 6], R[p, 7]
        for a in range(2):
            wa = mi * _weight(t0, a)
            T = ghost if private and a == 0 else G
            first = base - c0 * plane if private and a == 0 else base + a * plane
            for b in range(2):
                wab = wa * _weight(t1, b)
                for c in range(2):
                    w = wab * _weight(t2, c)  # w_ic m_i
                    node = first + node_index(0, b, c, cd)
                    T[node, 0] += w
                    T[node, 1] += w * v0
                    T[node, 2] += w * v1
                    T[node, 3] += w * v2


@njit(cache=True)
def _chunks(cd, starts, bounds):
    """Cut the slabs into chunks of about equal particle counts: chunk q is slabs bounds[q] … bounds[q + 1] − 1.

    Returns the chunk count Q <= min(CHUNKS, C_0, GHOST_NODES / plane nodes). Depends on the state only.
    """
    C0 = cd[0]
    slab = cd[1] * cd[2]
    most = min(CHUNKS, C0, max(1, GHOST_NODES // ((cd[1] + 1) * (cd[2] + 1))))
    n = starts[C0 * slab]
    Q = 0
    bounds[0] = 0
    b = 0
    for q in range(1, most):
        while b < C0 and starts[b * slab] < q * n // most:
            b += 1
        if bounds[Q] < b < C0:
            Q += 1
            bounds[Q] = b
    Q += 1
    bounds[Q] = C0
    return Q


@njit(cache=True, parallel=True)
def splat(cd, starts, R, G, ghost, bounds):
    """G[c] = (M_c, P_c) = Σ_j w_jc m_j (1, v_j) at every corner of an occupied cell (R: :func:`sort_cells`).

    Slab c_0 adds into node planes c_0 and c_0 + 1. The slabs are cut into Q chunks
    (:func:`_chunks`), run in parallel, each serially slab by slab. Chunk q owns the planes
    above its first slab, up to its last slab's upper plane (chunk 0 its first plane too): it
    clears their nodes at the corners of occupied cells and adds into them; its first slab's
    lower plane belongs to chunk q − 1, so it adds into a private copy of that plane
    (``ghost`` rows q·N_1 N_2 …), added into G after the chunks. No two threads write one node,
    and the sums' order depends on the state only.
    """
    Q = _chunks(cd, starts, bounds)
    plane = (cd[1] + 1) * (cd[2] + 1)
    for q in prange(Q):
        s0, s1 = bounds[q], bounds[q + 1]
        lowest = 0 if q == 0 else s0 + 1
        for b0 in range(lowest - 1, s1 + 1):  # the slabs that touch planes lowest … s1
            _clear_corners(cd, starts, b0, lowest, s1, G)
        mine = ghost[q * plane : (q + 1) * plane]
        if q > 0:
            for j in range(plane):
                for r in range(4):
                    mine[j, r] = 0.0
        for c0 in range(s0, s1):
            _splat_slab(cd, starts, R, G, c0, mine, q > 0 and c0 == s0)
    for q in range(1, Q):  # the chunks' first planes: G += the private copy, in chunk order
        first = bounds[q] * plane
        for j in range(plane):
            for r in range(4):
                G[first + j, r] += ghost[q * plane + j, r]


@njit(cache=True)
def node_sums(cd, starts, G, k, rho0, h3inv):
    """(U, Σ_c M_c, Σ_c M_c²) over the corners of the occupied cells, each node once (serial).

    U = k/2 Σ_c max(ρ_c − ρ0, 0)². A node counts when it is a corner of an occupied cell.
    """
    U = 0.0
    mass = 0.0
    square = 0.0
    for a0 in range(cd[0] + 1):
        for a1 in range(cd[1] + 1):
            for a2 in range(cd[2] + 1):
                used = False
                for r in range(8):  # the cells of node a: a − e, e ∈ {0, 1}³
                    b0, b1, b2 = a0 - ((r >> 2) & 1), a1 - ((r >> 1) & 1), a2 - (r & 1)
                    if b0 < 0 or b1 < 0 or b2 < 0 or b0 >= cd[0] or b1 >= cd[1] or b2 >= cd[2]:
                        continue
                    key = cell_index(b0, b1, b2, cd)
                    if starts[key + 1] > starts[key]:
                        used = True
                        break
                if used:
                    Mc = G[node_index(a0, a1, a2, cd), 0]
                    mass += Mc
                    square += Mc * Mc
                    excess = Mc * h3inv - rho0
                    if excess > 0.0:
                        U += 0.5 * k * excess * excess
    return U, mass, square


@njit(cache=True, parallel=True)
def forces(inv_h, cd, R, G, mu, k, rho0, h3inv, with_blocks, F, C):
    """Forces F[p] (n, 3) and, if ``with_blocks``, definite blocks C[p] (n, 7) of particle order[p].

    In cell order (R: :func:`sort_cells`), in parallel; :func:`scatter` takes them back to the
    particles (measured 1.6 times faster here than adding into f[order[p]] in this loop).
    With v̄_i = Σ_c w_ic V_c and e_c = max(ρ_c − ρ0, 0)::

        f_i = −μ m_i (v_i − v̄_i) − k (m_i / h³) Σ_c e_c ∇w_ic

    The per-particle negative semi-definite blocks are, for friction, the self part of the
    exact ∂f_i/∂v_i, with s_i = Σ_c w_ic² m_i / M_c ∈ [0, 1]::

        ∂f_i/∂v_i ≈ C[p, 0] I = −μ m_i max(1 − s_i, 0) I

    and for repulsion the self Gauss–Newton block (the term in ∇²w and the couplings to other
    particles dropped), whose xx, yy, zz, xy, xz, yz entries are C[p, 1:7]::

        ∂f_i/∂x_i ≈ −k (m_i / h³)² Σ_c [ρ_c > ρ0] ∇w_ic ∇w_icᵀ
    """
    for p in prange(R.shape[0]):
        t0, t1, t2 = R[p, 0], R[p, 1], R[p, 2]
        base = int(R[p, 3])
        b0 = b1 = b2 = 0.0  # v̄_i
        g0 = g1 = g2 = 0.0  # Σ_c e_c ∇w_ic
        s = 0.0  # s_i / m_i
        Gxx = Gyy = Gzz = Gxy = Gxz = Gyz = 0.0  # Σ_c [ρ_c > ρ0] ∇w_ic ∇w_icᵀ
        for a in range(2):
            pa, da = _axis(t0, a, inv_h)
            for b in range(2):
                pb, db = _axis(t1, b, inv_h)
                for c in range(2):
                    pc, dc = _axis(t2, c, inv_h)
                    node = base + node_index(a, b, c, cd)
                    Mc = G[node, 0]
                    w = pa * pb * pc
                    if Mc > 0.0:
                        q = w / Mc  # w_ic / M_c
                        b0 += q * G[node, 1]
                        b1 += q * G[node, 2]
                        b2 += q * G[node, 3]
                        s += w * q
                    e = Mc * h3inv - rho0
                    if e > 0.0:
                        w0, w1, w2 = da * pb * pc, pa * db * pc, pa * pb * dc  # ∇w_ic
                        g0 += e * w0
                        g1 += e * w1
                        g2 += e * w2
                        if with_blocks:
                            Gxx += w0 * w0
                            Gyy += w1 * w1
                            Gzz += w2 * w2
                            Gxy += w0 * w1
                            Gxz += w0 * w2
                            Gyz += w1 * w2
        mi = R[p, 4]
        a_ = mu * mi
        r_ = k * mi * h3inv
        F[p, 0] = -(a_ * (R[p, 5] - b0) + r_ * g0)
        F[p, 1] = -(a_ * (R[p, 6] - b1) + r_ * g1)
        F[p, 2] = -(a_ * (R[p, 7] - b2) + r_ * g2)
        if with_blocks:
            q = -k * (mi * h3inv) ** 2
            C[p, 0] = -a_ * max(1.0 - s * mi, 0.0)
            C[p, 1], C[p, 2], C[p, 3] = q * Gxx, q * Gyy, q * Gzz
            C[p, 4], C[p, 5], C[p, 6] = q * Gxy, q * Gxz, q * Gyz


@njit(cache=True, parallel=True)
def scatter(rank, F, C, with_forces, with_blocks, want_x, want_v, f, K, D):
    """Back to the particles, in parallel over them: f[i] += F[rank[i]], and K[i], D[i] (n, 3, 3) from C[rank[i]].

    The forces and the blocks of :func:`forces`, which are in cell order; each part only if asked for.
    """
    for i in prange(rank.shape[0]):
        p = rank[i]
        if with_forces:
            f[i, 0] += F[p, 0]
            f[i, 1] += F[p, 1]
            f[i, 2] += F[p, 2]
        if with_blocks and want_v:
            d = C[p, 0]
            D[i, 0, 0], D[i, 0, 1], D[i, 0, 2] = d, 0.0, 0.0
            D[i, 1, 0], D[i, 1, 1], D[i, 1, 2] = 0.0, d, 0.0
            D[i, 2, 0], D[i, 2, 1], D[i, 2, 2] = 0.0, 0.0, d
        if with_blocks and want_x:
            K[i, 0, 0], K[i, 0, 1], K[i, 0, 2] = C[p, 1], C[p, 4], C[p, 5]
            K[i, 1, 0], K[i, 1, 1], K[i, 1, 2] = C[p, 4], C[p, 2], C[p, 6]
            K[i, 2, 0], K[i, 2, 1], K[i, 2, 2] = C[p, 5], C[p, 6], C[p, 3]


@njit(cache=True)
def same(a, b):
    """Whether the (n, 3) arrays a and b are equal, entry by entry (serial; stops at the first difference)."""
    for i in range(a.shape[0]):
        if a[i, 0] != b[i, 0] or a[i, 1] != b[i, 1] or a[i, 2] != b[i, 2]:
            return False
    return True


@njit(cache=True)
def _visit_pairs(x, inv_h, lo, cd, starts, order, pairs, fill):
    """Count the pairs of :func:`neighbour_pairs`, and write them into ``pairs`` when ``fill``."""
    count = 0
    for i in range(x.shape[0]):
        cell, _ = locate(x, i, inv_h, lo)
        for b0 in range(max(cell[0] - 1, 0), min(cell[0] + 2, cd[0])):
            for b1 in range(max(cell[1] - 1, 0), min(cell[1] + 2, cd[1])):
                for b2 in range(max(cell[2] - 1, 0), min(cell[2] + 2, cd[2])):
                    key = cell_index(b0, b1, b2, cd)
                    for p in range(starts[key], starts[key + 1]):
                        j = order[p]
                        if j > i:
                            if fill:
                                pairs[count, 0] = i
                                pairs[count, 1] = j
                            count += 1
    return count


@njit(cache=True)
def neighbour_pairs(x, inv_h, lo, cd, starts, order):
    """Every pair (i, j), i < j, whose cells are adjacent or equal (differ by at most 1 along each axis).

    Those are the pairs that share at least one node. Serial, O(n × neighbours); (m, 2) int64.
    """
    none = np.empty((0, 2), dtype=np.int64)
    pairs = np.empty((_visit_pairs(x, inv_h, lo, cd, starts, order, none, False), 2), dtype=np.int64)
    _visit_pairs(x, inv_h, lo, cd, starts, order, pairs, True)
    return pairs


@njit(cache=True)
def _velocity(G, Mc, c):
    """V_c = P_c / M_c, 0 where M_c = 0."""
    if Mc > 0.0:
        return G[c, 1] / Mc, G[c, 2] / Mc, G[c, 3] / Mc
    return 0.0, 0.0, 0.0


@njit(cache=True, parallel=True)
def exact_pair_blocks(x, v, m, inv_h, lo, cd, G, mu, k, rho0, h3inv, pairs, K, D):
    """Exact blocks (m, 2, 2, 3, 3) of every pair (i, j) of :func:`neighbour_pairs`: the couplings only.

    With the sums over the nodes c that i and j share::

        K[e, 0, 1] = ∂f_i/∂x_j = μ m_i Σ_c w_ic m_j (v_j − V_c) ∇w_jcᵀ / M_c
                                 − k (m_i m_j / h⁶) Σ_c [ρ_c > ρ0] ∇w_ic ∇w_jcᵀ
        D[e, 0, 1] = ∂f_i/∂v_j = μ m_i m_j Σ_c w_ic w_jc / M_c I

    and K[e, 1, 0], D[e, 1, 0] the same with i and j swapped; the diagonal blocks [e, a, a]
    are 0 (:func:`exact_self_blocks` gives them).
    """
    for e in prange(pairs.shape[0]):
        i, j = pairs[e, 0], pairs[e, 1]
        ci, ti = locate(x, i, inv_h, lo)
        cj, tj = locate(x, j, inv_h, lo)
        for a in range(2):
            for b in range(2):
                for r in range(3):
                    for u in range(3):
                        K[e, a, b, r, u] = 0.0
                        D[e, a, b, r, u] = 0.0
        for q in range(8):
            o0, o1, o2 = ci[0] + ((q >> 2) & 1) - cj[0], ci[1] + ((q >> 1) & 1) - cj[1], ci[2] + (q & 1) - cj[2]
            if o0 < 0 or o1 < 0 or o2 < 0 or o0 > 1 or o1 > 1 or o2 > 1:
                continue  # this corner of i's cell is not one of j's
            wi, gi, _, _ = corner(ti, q, inv_h)
            wj, gj, _, _ = corner(tj, 4 * o0 + 2 * o1 + o2, inv_h)
            c = node_of(ci, q, cd)
            Mc = G[c, 0]
            if Mc <= 0.0:
                continue
            V = _velocity(G, Mc, c)
            share = mu * m[i] * m[j] * wi * wj / Mc
            for r in range(3):
                D[e, 0, 1, r, r] += share
                D[e, 1, 0, r, r] += share
            ci_ = mu * m[i] * wi * m[j] / Mc  # μ m_i w_ic m_j / M_c
            cj_ = mu * m[j] * wj * m[i] / Mc
            on = k * m[i] * m[j] * h3inv * h3inv if Mc * h3inv > rho0 else 0.0
            for r in range(3):
                for u in range(3):
                    K[e, 0, 1, r, u] += ci_ * (v[j, r] - V[r]) * gj[u] - on * gi[r] * gj[u]
                    K[e, 1, 0, r, u] += cj_ * (v[i, r] - V[r]) * gi[u] - on * gj[r] * gi[u]


@njit(cache=True, parallel=True)
def exact_self_blocks(x, v, m, inv_h, lo, cd, G, mu, k, rho0, h3inv, K, D):
    """Exact diagonal blocks K[i] = ∂f_i/∂x_i and D[i] = ∂f_i/∂v_i (n, 3, 3).

    With e_c = max(ρ_c − ρ0, 0)::

        K[i] = μ m_i Σ_c [V_c ∇w_icᵀ + w_ic m_i (v_i − V_c) ∇w_icᵀ / M_c]
               − k (m_i / h³)² Σ_c [ρ_c > ρ0] ∇w_ic ∇w_icᵀ − k (m_i / h³) Σ_c e_c ∇²w_ic
        D[i] = −μ m_i (1 − Σ_c w_ic² m_i / M_c) I
    """
    for i in prange(x.shape[0]):
        cell, t = locate(x, i, inv_h, lo)
        for r in range(3):
            for u in range(3):
                K[i, r, u] = 0.0
                D[i, r, u] = 0.0
        s = 0.0
        for q in range(8):
            w, g, p, d = corner(t, q, inv_h)
            c = node_of(cell, q, cd)
            Mc = G[c, 0]
            V = _velocity(G, Mc, c)
            a = mu * m[i]
            b = a * w * m[i] / Mc if Mc > 0.0 else 0.0
            if Mc > 0.0:
                s += w * w * m[i] / Mc
            rho = Mc * h3inv
            on = k * (m[i] * h3inv) ** 2 if rho > rho0 else 0.0
            ex = k * m[i] * h3inv * (rho - rho0) if rho > rho0 else 0.0
            H = ((0.0, d[0] * d[1] * p[2], d[0] * p[1] * d[2]),
                 (d[0] * d[1] * p[2], 0.0, p[0] * d[1] * d[2]),
                 (d[0] * p[1] * d[2], p[0] * d[1] * d[2], 0.0))  # fmt: skip
            for r in range(3):
                for u in range(3):
                    K[i, r, u] += a * V[r] * g[u] + b * (v[i, r] - V[r]) * g[u] - on * g[r] * g[u] - ex * H[r][u]
        d_ = -mu * m[i] * (1.0 - s)
        for r in range(3):
            D[i, r, r] = d_
