"""The compiled search of a neighbour list's build: cells, their counting sort, and the searches for partners.

Notation and the list's layout are those of :mod:`potentia.terms._neighbours` (which
builds the lists from these kernels): r_s = rc + skin, particles in *cell order*, each
pair kept by one of its particles, slab by slab.

**By rows** (:func:`search_rows`). The stencil of a home cell is searched by rows along
the last (permuted) axis: row (o0, o1, w) is the cells (c0 + o0, c1 + o1, c2 − w … c2 + w),
contiguous in the sort, so each row is one or two ranges of particles, each at one image t
of the box, and no candidate needs a rounding. Which rows a column (c0, c1) searches is
found once per column (:func:`_column_rows`), the ranges once per cell
(:func:`_cell_ranges`). The ranges of a home cell are then copied side by side,
structure of arrays, each x_j moved by its t (:func:`_gather`), and each particle of the
cell tests all the candidates after itself in two loops without branches: the distances
on the SIMD lanes into a row of flags (:func:`_inside`), and the writes, every candidate
written and the end of the list moved past the kept ones (:func:`_keep`). The scalar
walk this replaced, one short loop per row, paid a mispredicted branch at the end of
each and cost about 1.7 ns a candidate on the lj-32k liquid; this costs about 0.8.

**Cell by cell** (:func:`search_cells`): for a periodic box of so few cells along an axis
that a row would meet a cell twice; every candidate is measured by minimum image.

References
----------
M. P. Allen and D. J. Tildesley, *Computer Simulation of Liquids*, 2nd ed. (2017), §5.3 (Verlet lists and cell lists).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from . import _kernels as kern


# -- separations --------------------------------------------------------------------------
@njit(cache=True, inline="always")
def image_separation(xa, i, xb, j, box, inv_box, periodic):
    """d = xa[i] − xb[j], by minimum image (``_kernels.minimum_image``) when ``periodic``.

    The per-entry flag spares the rounding for the partners listed without an image.
    """
    d0 = xa[i, 0] - xb[j, 0]
    d1 = xa[i, 1] - xb[j, 1]
    d2 = xa[i, 2] - xb[j, 2]
    if periodic:
        return kern.minimum_image(d0, d1, d2, box, inv_box)
    return d0, d1, d2


# -- building -----------------------------------------------------------------------------
@njit(cache=True, parallel=True)
def cell_of(x, lo, inv_h, nc, axes, box, periodic, cells):
    """cells[i] = (c_a n_b + c_b) n_c + c_c, the linear cell of particle i, with (a, b, c) = ``axes``.

    c_t = ⌊(y − lo_t) / h_t⌋ clamped to [0, n_t − 1] (0 if not finite), y the coordinate along axis t,
    wrapped into [0, L) first in a periodic box (lo = 0; ``_kernels.wrap``, as the system wraps).
    The slab axis a varies slowest, so that each slab's cells, and after the sort its particles,
    are contiguous.
    """
    for i in prange(x.shape[0]):
        lin = 0
        for t in range(3):
            r = axes[t]
            y = x[i, r]
            if periodic:
                y, _ = kern.wrap(y, box[r])
            f = math.floor((y - lo[t]) * inv_h[t])
            c = 0  # and for a position that is not finite (its forces will not be either)
            if f >= nc[t] - 1:
                c = nc[t] - 1
            elif f > 0:
                c = int(f)
            lin = lin * nc[t] + c
        cells[i] = lin


@njit(cache=True)
def sort_by_cell(cells, ncells, order, cell_start):
    """Stable counting sort: order[k] = the k-th particle by cell; cell c holds order[cell_start[c]:cell_start[c+1]]."""
    cell_start[:] = 0
    for i in range(cells.shape[0]):
        cell_start[cells[i] + 1] += 1
    for c in range(ncells):
        cell_start[c + 1] += cell_start[c]
    fill = cell_start[:-1].copy()
    for i in range(cells.shape[0]):
        c = cells[i]
        order[fill[c]] = i
        fill[c] += 1


@njit(cache=True, parallel=True)
def gather_wrapped(x, order, box, periodic, out):
    """out[k] = x[order[k]], wrapped into [0, L) in a periodic box (``_kernels.wrap``): the build's positions."""
    for k in prange(order.shape[0]):
        i = order[k]
        for r in range(3):
            y = x[i, r]
            if periodic:
                y, _ = kern.wrap(y, box[r])
            out[k, r] = y


@njit(cache=True, inline="always")
def excluded(i, j, ex_start, ex_list):
    """Whether the pair (i, j) of particles is among the exclusions (CSR over i, both orders stored)."""
    for t in range(ex_start[i], ex_start[i + 1]):
        if ex_list[t] == j:
            return True
    return False


@njit(cache=True, inline="always")
def _candidate(d0, d1, d2, k, j, reach2, has_ex, order, ex_start, ex_list, nbr, at, end):
    """Write j at nbr[at] (if there is room) and return 1 if |d|² < reach2 and (k, j) is not excluded, else 0.

    j is written whether kept or not, so that the scan has no branch on the distance; the
    test for exclusions branches on it. The cell-by-cell search (:func:`search_cells`) walks
    its candidates with it; :func:`search_rows` tests a home cell's candidates together
    (:func:`_inside`, :func:`_keep`).
    """
    inside = d0 * d0 + d1 * d1 + d2 * d2 < reach2
    if has_ex and inside and excluded(order[k], order[j], ex_start, ex_list):
        inside = False
    if at < end:
        nbr[np.uint64(at)] = j
    return 1 if inside else 0


@njit(cache=True, inline="always")
def _gather(xb, lo, hi, t0, t1, t2, near, nj, at):
    """near[:, at + e] = x_j + t and nj[at + e] = j for the j = lo + e in [lo, hi); return at + hi − lo.

    One range of a home cell's candidates, at one image t of the box, copied beside the
    others (structure of arrays), so that each particle of the cell tests them all in one
    loop (:func:`_inside`). x_j + 0 is x_j, bit for bit: the ranges without an image are
    copied exactly.
    """
    e = np.uint64(at)
    for j in range(np.uint64(lo), np.uint64(hi)):  # unsigned indices: no test for a negative one in the loop
        near[0, e] = xb[j, 0] + t0
        near[1, e] = xb[j, 1] + t1
        near[2, e] = xb[j, 2] + t2
        nj[e] = j
        e += np.uint64(1)
    return at + hi - lo


@njit(cache=True, inline="always")
def _inside(near, y0, y1, y2, lo, hi, reach2, inside):
    """inside[t] = 1 if |y − near[:, t]|² < reach2, else 0, for t in [lo, hi).

    No branch: the loop runs on the SIMD lanes (a branch on the distance, mispredicted for
    the quarter of candidates kept, costs more than the test itself).
    """
    for t in range(np.uint64(lo), np.uint64(hi)):
        d0 = y0 - near[0, t]
        d1 = y1 - near[1, t]
        d2 = y2 - near[2, t]
        inside[t] = np.uint64(1) if d0 * d0 + d1 * d1 + d2 * d2 < reach2 else np.uint64(0)


@njit(cache=True, inline="always")
def _keep(nj, inside, lo, hi, nbr, at):
    """Append the nj[t] with inside[t] = 1, t in [lo, hi), at nbr[at:]; return the new end.

    Every nj[t] is written, and the end moves past the ones inside: no branch, but room
    for hi − lo entries is needed (the caller checks).
    """
    p = np.uint64(at)
    for t in range(np.uint64(lo), np.uint64(hi)):
        nbr[p] = nj[t]
        p += inside[t]
    return np.int64(p)


@njit(cache=True, inline="always")
def _column_rows(c0, c1, s, rows, nc, L0, L1, periodic, slab_of_layer, next_slab, row_first, row_w, row_t):
    """The rows that column (c0, c1) of slab s searches, besides its own; return (how many, the own row's width).

    Row r is kept when its column (with the image t0, t1 where it wraps round the box)
    follows the home column in slab s, or lies in ``next_slab[s]``: row_first[r] is its
    first cell, row_w[r] its width w, row_t[r] = (t0, t1).
    """
    n0, n1, n2 = nc[0], nc[1], nc[2]
    home = c0 * n1 + c1
    kept = 0
    own_w = 0
    for r in range(rows.shape[0]):
        q0, q1 = c0 + rows[r, 0], c1 + rows[r, 1]
        t0 = 0.0
        t1 = 0.0
        if q0 < 0 or q0 >= n0:
            if not periodic:
                continue
            t0 = -L0 if q0 < 0 else L0
            q0 = q0 + n0 if q0 < 0 else q0 - n0
        if q1 < 0 or q1 >= n1:
            if not periodic:
                continue
            t1 = -L1 if q1 < 0 else L1
            q1 = q1 + n1 if q1 < 0 else q1 - n1
        row = q0 * n1 + q1
        if row == home:  # (only at offset (0, 0): 2 w + 1 <= n along periodic axes)
            own_w = rows[r, 2]
            continue
        sq = slab_of_layer[q0]
        if (sq == s and row < home) or (sq != s and sq != next_slab[s]):
            continue
        row_first[kept], row_w[kept] = row * n2, rows[r, 2]
        row_t[kept, 0], row_t[kept, 1] = t0, t1
        kept += 1
    return kept, own_w


@njit(cache=True, inline="always")
def _cell_ranges(first, c2, n2, own_w, kept, row_first, row_w, row_t, cell_start, periodic, axes, L2, seg_lo, seg_hi,
                 seg_t):  # fmt: skip
    """The ranges of particles that home cell c = first + c2 searches; return (m, mi).

    Ranges [0, m) have no image (t = 0): the first is the cell's own row from its first
    particle on; ranges [mi, len) have one, seg_t[g] (along the system's axes). A row of
    width w is the cells c2 − w … c2 + w of its column, split where it wraps round the
    box along the rows' axis: the cells past the end are one box below (t_2 = −L_2), those
    before the start one box above (+L_2). Of the own row, the part above is left out:
    those cells precede c, and the pairs are found from them.
    """
    a0, a1, a2 = axes[0], axes[1], axes[2]
    seg_lo[0], seg_hi[0] = cell_start[first + c2], cell_start[first + min(c2 + own_w, n2 - 1) + 1]
    seg_t[0, 0], seg_t[0, 1], seg_t[0, 2] = 0.0, 0.0, 0.0
    m = 1
    mi = seg_lo.shape[0]
    if periodic and c2 - own_w < 0:  # cells n2 + c2 − w … n2 − 1 of the own column, one box below
        mi -= 1
        seg_lo[mi], seg_hi[mi] = cell_start[first + n2 + c2 - own_w], cell_start[first + n2]
        seg_t[mi, a0], seg_t[mi, a1], seg_t[mi, a2] = 0.0, 0.0, -L2
    for r in range(kept):
        rf, t0, t1 = row_first[r], row_t[r, 0], row_t[r, 1]
        lo2, hi2 = c2 - row_w[r], c2 + row_w[r]
        if t0 == 0.0 and t1 == 0.0:
            g = m
            m += 1
        else:
            mi -= 1
            g = mi
        seg_lo[g], seg_hi[g] = cell_start[rf + max(lo2, 0)], cell_start[rf + min(hi2, n2 - 1) + 1]
        seg_t[g, a0], seg_t[g, a1], seg_t[g, a2] = t0, t1, 0.0
        if periodic and lo2 < 0:  # cells n2 + lo2 … n2 − 1, one box below
            mi -= 1
            seg_lo[mi], seg_hi[mi] = cell_start[rf + n2 + lo2], cell_start[rf + n2]
            seg_t[mi, a0], seg_t[mi, a1], seg_t[mi, a2] = t0, t1, -L2
        if periodic and hi2 >= n2:  # cells 0 … hi2 − n2, one box above
            mi -= 1
            seg_lo[mi], seg_hi[mi] = cell_start[rf], cell_start[rf + hi2 - n2 + 1]
            seg_t[mi, a0], seg_t[mi, a1], seg_t[mi, a2] = t0, t1, L2
    return m, mi


@njit(cache=True, parallel=True)
def search_rows(xb, cell_start, nc, axes, rows, slab_cells, slab_of_layer, next_slab, box, periodic, reach2, order,
                ex_start, ex_list, base, cap, nbr, count, plain, needed):  # fmt: skip
    """Fill the half list of every slab into its region nbr[base[s]:base[s] + cap[s]], in parallel over slabs.

    The stencil is searched by rows along the last axis: row (o0, o1, w) is the cells
    (c0 + o0, c1 + o1, c2 − w … c2 + w), contiguous in the sort, so each row is one or
    two ranges of particles, each at one image t of the box (t_a = ±L_a where the row
    wraps round axis a, else 0). The rows kept for home cell c of slab s are those in s
    whose cells follow c in the sort (from c itself: only the particles after k), and
    those in ``next_slab[s]``; which rows those are is found once per column (c0, c1)
    (:func:`_column_rows`), the ranges once per cell (:func:`_cell_ranges`).

    The ranges of a home cell are copied together, each x_j moved by its t
    (:func:`_gather`), and each particle k of the cell tests all those after itself in two
    loops without branches (:func:`_inside`, :func:`_keep`): j is kept when
    |d|² < ``reach2`` = (rc + skin)², with d = x_k − (x_j + t) (positions ``xb``, wrapped
    into the box), and the pair is not excluded. The partners found without an image
    (t = 0) come first: plain[k] of them, then the others. count[k] is the number of
    partners of k; needed[s] is the room slab s needs, its partners and the candidates of
    the last particle written (each is written before the test keeps it or not). A slab
    that needs more than cap[s] stops writing but keeps counting: the caller grows the
    regions and searches again. Needs 2 w + 1 <= n_a along every periodic axis (no cell
    met twice): see :func:`search_cells`. Cell coordinates are along the permuted
    ``axes``, positions and t along the system's.
    """
    S = slab_cells.shape[0] - 1
    R = rows.shape[0]
    n1, n2 = nc[1], nc[2]
    L0, L1, L2 = box[axes[0]], box[axes[1]], box[axes[2]]
    has_ex = ex_list.shape[0] > 0
    for s in prange(S):
        row_first = np.empty(R, dtype=np.int64)
        row_w = np.empty(R, dtype=np.int64)
        row_t = np.empty((R, 2))
        seg_lo = np.empty(2 * R + 1, dtype=np.int64)
        seg_hi = np.empty(2 * R + 1, dtype=np.int64)
        seg_t = np.empty((2 * R + 1, 3))
        near = np.empty((3, 256))  # a home cell's candidates, grown as needed
        nj = np.empty(256, dtype=np.int32)
        inside = np.empty(256, dtype=np.uint64)
        pos = base[s]
        end = base[s] + cap[s]
        top = pos  # the most room the writes have needed
        for home in range(slab_cells[s] // n2, slab_cells[s + 1] // n2):  # the columns (c0, c1) of the slab
            kept, own_w = _column_rows(home // n1, home % n1, s, rows, nc, L0, L1, periodic, slab_of_layer,
                                       next_slab, row_first, row_w, row_t)  # fmt: skip
            first = home * n2
            for c2 in range(n2):
                k0, k1 = cell_start[first + c2], cell_start[first + c2 + 1]
                if k0 == k1:
                    continue
                m, mi = _cell_ranges(first, c2, n2, own_w, kept, row_first, row_w, row_t, cell_start, periodic, axes,
                                     L2, seg_lo, seg_hi, seg_t)  # fmt: skip
                size = 0
                for g in range(m):
                    size += seg_hi[g] - seg_lo[g]
                for g in range(mi, seg_lo.shape[0]):
                    size += seg_hi[g] - seg_lo[g]
                if size > nj.shape[0]:
                    grown = max(size, 2 * nj.shape[0])
                    near = np.empty((3, grown))
                    nj = np.empty(grown, dtype=np.int32)
                    inside = np.empty(grown, dtype=np.uint64)
                P = 0  # candidates [0, P) without an image (the home cell's own first), [P, C) with one
                for g in range(m):
                    P = _gather(xb, seg_lo[g], seg_hi[g], 0.0, 0.0, 0.0, near, nj, P)
                C = P
                for g in range(mi, seg_lo.shape[0]):
                    C = _gather(xb, seg_lo[g], seg_hi[g], seg_t[g, 0], seg_t[g, 1], seg_t[g, 2], near, nj, C)
                for k in range(k0, k1):
                    after = k - k0 + 1  # candidate k − k0 is k itself: its partners in the cell follow it
                    _inside(near, xb[k, 0], xb[k, 1], xb[k, 2], after, C, reach2, inside)
                    if has_ex:
                        for t in range(after, C):
                            if inside[t] and excluded(order[k], order[nj[t]], ex_start, ex_list):
                                inside[t] = 0
                    room = pos + C - after  # every candidate is written, and the end moves past those kept
                    top = max(top, room)
                    if room <= end:
                        at = _keep(nj, inside, after, P, nbr, pos)
                        plain[k] = at - pos
                        found = _keep(nj, inside, P, C, nbr, at) - pos
                    else:  # no room: count only
                        found = 0
                        for t in range(after, C):
                            found += inside[t]
                    count[k] = found
                    pos += found
        needed[s] = max(pos, top) - base[s]


@njit(cache=True, parallel=True)
def search_cells(xb, cell_start, nc, stencil, slab_cells, slab_of_layer, next_slab, box, inv_box, reach2, order,
                 ex_start, ex_list, base, cap, nbr, count, plain, needed):  # fmt: skip
    """:func:`search_rows` for a periodic box of few cells along some axis (2 w + 1 > n_a), cell by cell.

    Each residue of the stencil's offsets modulo the cell counts is searched once, and
    every candidate measured by minimum image; the cells kept for home cell c of slab s
    are those of s from c on and those of ``next_slab[s]``. Every partner counts as one
    with an image (plain[k] = 0): the force kernels take the minimum image of each.
    """
    S = slab_cells.shape[0] - 1
    T = stencil.shape[0]
    n0, n1, n2 = nc[0], nc[1], nc[2]
    has_ex = ex_list.shape[0] > 0
    for s in prange(S):
        nb = np.empty(T, dtype=np.int64)
        pos = base[s]
        end = base[s] + cap[s]
        for c in range(slab_cells[s], slab_cells[s + 1]):
            c0, c1, c2 = c // (n1 * n2), (c // n2) % n1, c % n2
            m = 0
            for t in range(T):
                q0, q1, q2 = (c0 + stencil[t, 0]) % n0, (c1 + stencil[t, 1]) % n1, (c2 + stencil[t, 2]) % n2
                q = (q0 * n1 + q1) * n2 + q2
                sq = slab_of_layer[q0]
                if (sq == s and q >= c) or (sq != s and sq == next_slab[s]):
                    nb[m] = q
                    m += 1
            for k in range(cell_start[c], cell_start[c + 1]):
                found = 0
                for t in range(m):
                    q = nb[t]
                    for j in range(k + 1 if q == c else cell_start[q], cell_start[q + 1]):
                        d0, d1, d2 = image_separation(xb, k, xb, j, box, inv_box, True)
                        found += _candidate(d0, d1, d2, k, j, reach2, has_ex, order, ex_start, ex_list, nbr,
                                            pos + found, end)  # fmt: skip
                plain[k] = 0
                count[k] = found
                pos += found
        needed[s] = pos - base[s]


@njit(cache=True)
def compact(nbr, base, slab_lo, count, start):
    """Move each slab's region of nbr down to follow the previous one: start[k] = first partner of k (CSR)."""
    at = 0
    for s in range(slab_lo.shape[0] - 1):
        size = 0  # the slab's partners, one run from base[s] on
        for k in range(slab_lo[s], slab_lo[s + 1]):
            start[k] = at + size
            size += count[k]
        to, src = np.uint64(at), np.uint64(base[s])  # unsigned: no test for a negative index per entry
        for e in range(np.uint64(size)):  # to <= src: a forward copy never overwrites what it has still to read
            nbr[to + e] = nbr[src + e]
        at += size
    start[start.shape[0] - 1] = at
