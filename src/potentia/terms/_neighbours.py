"""Cell-list Verlet neighbour lists (compiled): the pairs of particles closer than a reach, found in O(n).

Notation (as in :mod:`potentia.terms._kernels`): for a pair (i, j), d = p_i − p_j,
l = |d|, r_s = rc + skin. In a periodic box of edges L = (Lx, Ly, Lz) a separation is
the minimum image, componentwise (``_kernels.minimum_image``)::

    d ← d − L rint(d / L)

the nearest image as long as l < L/2: the terms refuse boxes with an edge shorter than
2 r_s, so that each pair has at most one image closer than r_s. The pair kernels that walk
the lists are :mod:`potentia.terms._pair_kernels`.

**The list** (Verlet 1967) is a half list: each unordered pair closer than r_s at the
build is stored once, in CSR form over the particles in *cell order* (``order[k]`` is
the particle at sorted position k; the partners of k are the sorted positions
``nbr[start[k]:start[k + 1]]``, int32). A build (:class:`VerletList`) sorts the
particles into cells by a counting sort (:func:`cell_of`, :func:`sort_by_cell`), gathers
their positions in that order, wrapped into the box as the system wraps them (``xb``,
``_kernels.wrap``), and searches for each particle the cells of a stencil: the offsets o
with |o_a| ≤ ⌈r_s / h_a⌉ and Σ_a (max(|o_a| − 1, 0) h_a)² < r_s² (the cells' least
distance). Cells are r_s / 2 along the slab axis and the rows' axis, and r_s across
(``CELLS_PER_REACH``). The stencil is searched by rows along the last axis, contiguous in
the sort, each at one image t of the box, so that no candidate needs a rounding. Each
home cell copies its rows' particles side by side, and each of its particles tests them
all in one loop without branches, on the SIMD lanes (:func:`search_rows`;
:func:`search_cells` for boxes of so few cells that a row would meet a cell twice).
O(n) time, O(n × partners) memory. It is rebuilt when some
particle has moved more than skin / 2 since the build: two particles then approach by
at most the skin, and no pair closer than rc can be missing.

**Images.** Each particle's partners listed without an image (t = 0) come first
(``plain[k]`` of them). Positions are gathered for each evaluation as a continuation of
the build's, x − L rint((x − x_b) / L) (:func:`gather_moved`), so that a particle that
has wrapped round the box since is where the build expects it: the plain partners then
need no minimum image until the next build, and only the others (a few per cent) are
rounded.

**Slabs.** The cell layers along the axis of most cells are grouped into S slabs at least
r_s thick, so that a pair joins particles of one slab or of two adjacent ones. A pair is
kept by the particle of the slab that the other's follows (``next_slab``), or, within one
slab, by the one earlier in the sort. Slab s then writes only into itself and
``next_slab[s]``, which is what lets the pair kernels add forces in parallel and
deterministically. S depends on the geometry only: a multiple of 4 from 4 on, so that two
or four threads share each colour of slabs evenly, and even in a periodic box (a ring).
The search runs over all slabs in parallel, each filling its own region of the buffer,
which is then compacted in slab order.

References
----------
L. Verlet, "Computer 'experiments' on classical fluids. I.", Phys. Rev. 159, 98 (1967).
M. P. Allen and D. J. Tildesley, *Computer Simulation of Liquids*, 2nd ed. (2017), §5.3 (Verlet lists and cell lists).
"""

from __future__ import annotations

import math
import time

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
    (:func:`_gather`), and each particle k of the cell tests all those after itself in one
    loop without branches (:func:`_inside`, :func:`_keep`): j is kept when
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


@njit(cache=True, parallel=True)
def gather_moved(x, order, xb, xs, box, inv_box, periodic, limit2):
    """xs[k] = x[order[k]], moved by whole box lengths to lie nearest xb[k]; the number farther than √limit2 from it.

    In a periodic box xs[k] = x − L rint((x − xb[k]) / L): the positions continue those
    of the build (``xb``, wrapped into the box) through any wrap since, so that a pair
    listed without an image (see :func:`search_rows`) needs none until the next build.
    """
    moved = 0
    for k in prange(order.shape[0]):
        i = order[k]
        r2 = 0.0
        for r in range(3):
            y = x[i, r]
            if periodic:
                y -= box[r] * np.rint((y - xb[k, r]) * inv_box[r])
            xs[k, r] = y
            r2 += (y - xb[k, r]) ** 2
        if not (r2 <= limit2):  # NaN counts as moved
            moved += 1
    return moved


@njit(cache=True, parallel=True)
def differing_wrapped(x, order, xs, box, inv_box, periodic, tolerance):
    """How many coordinates of x[order[k]] differ from xs[k], other than by a wrap into the box.

    A coordinate is the same when it is equal, or, in a periodic box, when it differs by
    a non-zero multiple of the edge L to within ``tolerance`` (the particle was wrapped).
    """
    bad = 0
    for k in prange(order.shape[0]):
        i = order[k]
        for r in range(3):
            d = x[i, r] - xs[k, r]
            if d == 0.0:
                continue
            if periodic:
                w = np.rint(d * inv_box[r])
                if w != 0.0 and abs(d - box[r] * w) <= tolerance:
                    continue
            bad += 1
    return bad


# -- the list -----------------------------------------------------------------------------
#: Cells along the (slab, middle, rows') axes have an edge of at least r_s / CELLS_PER_REACH[t]. Fine cells along
#: the rows make each row as long as its partners reach and no longer; coarse ones across make fewer rows, each
#: copied once per home cell (:func:`search_rows`); fine layers along the slab axis share work evenly among slabs.
CELLS_PER_REACH = (2, 1, 2)
#: At most CELL_LIMIT_PER_PARTICLE n + 64 cells (a sparse gas gets larger cells, not a huge grid).
CELL_LIMIT_PER_PARTICLE = 2
#: Relative margin on the cell edge and the stencil, so that rounding never loses a partner.
MARGIN = 1e-8
#: Regions of the search buffer hold this much more than the partners per particle of the last build, plus 4.
SLACK = 1.15


class Grid:
    """The cells, stencil and slabs of one build (see the module's docstring).

    Attributes (axes permuted: the slab axis first, the rows' axis last)
    ----------
    axes : (3,) int64, the axes in that order
    lo, inv_h : (3,) float64, the grid's corner and 1 / cell edge along each permuted axis
    nc : (3,) int64, cells along each permuted axis
    stencil : (T, 3) int64, the cell offsets searched
    rows : (R, 3) int64, the stencil as rows (o0, o1, w): offsets (o0, o1, −w … w)
    by_rows : bool, whether :func:`search_rows` applies (no periodic axis of fewer than 2 w + 1 cells)
    slab_of_layer : (nc[0],) int64, the slab of each cell layer
    next_slab : (S,) int64, the slab into which each slab's pairs reach (−1: none)
    slab_cells : (S + 1,) int64, slab s holds the cells slab_cells[s]:slab_cells[s + 1]
    """

    def __init__(self, x: np.ndarray, box: np.ndarray | None, reach: float) -> None:
        n = x.shape[0]
        limit = CELL_LIMIT_PER_PARTICLE * n + 64
        if box is not None:
            lo, extent = np.zeros(3), box
        else:
            finite = x[np.isfinite(x).all(axis=1)]
            lo = finite.min(axis=0) if len(finite) else np.zeros(3)
            extent = finite.max(axis=0) - lo if len(finite) else np.zeros(3)
        h0 = reach * (1.0 + MARGIN)
        while True:  # cells as small as CELLS_PER_REACH asks, unless there would be too many
            axes, nc, h = self._cells(extent, box is not None, h0)
            if nc.prod() <= limit:
                break
            h0 *= 1.25
        self.axes = axes
        self.lo, self.inv_h, self.nc = lo[axes].copy(), 1.0 / h, nc
        # ⌈r_s / h⌉ cells reach every partner; h >= r_s / f (1 + MARGIN) keeps this at most f through rounding
        reaches = np.maximum(1, np.ceil(reach / h * (1.0 + 0.1 * MARGIN))).astype(np.int64)
        few = (2 * reaches + 1 > self.nc) if box is not None else np.zeros(3, dtype=bool)
        self.by_rows = not few.any()
        ranges = []
        for t in range(3):
            if few[t]:  # each residue modulo nc once, nearest to 0
                first = -((int(self.nc[t]) - 1) // 2)
                ranges.append(np.arange(first, first + self.nc[t]))
            else:
                ranges.append(np.arange(-reaches[t], reaches[t] + 1))
        o = np.stack(np.meshgrid(*ranges, indexing="ij"), axis=-1).reshape(-1, 3)
        gap = np.maximum(np.abs(o) - 1, 0) * h  # the least distance between the home cell and the cell at o
        o = o[(gap**2).sum(axis=1) < reach**2 * (1.0 + MARGIN)]
        self.stencil = np.ascontiguousarray(o, dtype=np.int64)
        heads, inverse = np.unique(o[:, :2], axis=0, return_inverse=True)
        widths = np.zeros(len(heads), dtype=np.int64)
        np.maximum.at(widths, inverse.ravel(), np.abs(o[:, 2]))
        self.rows = np.ascontiguousarray(np.column_stack([heads, widths]), dtype=np.int64)
        S = self._slab_count(int(self.nc[0] // reaches[0]), box is not None)
        if box is not None and S >= 3:
            nxt = [(s + 1) % S for s in range(S)]
        else:
            nxt = [s + 1 if s + 1 < S else -1 for s in range(S)]
        self.slabs = S
        self.slab_of_layer = np.arange(self.nc[0], dtype=np.int64) * S // self.nc[0]
        first_layer = np.searchsorted(self.slab_of_layer, np.arange(S + 1))
        self.slab_cells = (first_layer * self.nc[1] * self.nc[2]).astype(np.int64)
        self.next_slab = np.array(nxt, dtype=np.int64)

    @staticmethod
    def _slab_count(s0: int, periodic: bool) -> int:
        """The number of slabs, from s0, the most that are each at least r_s thick (see the module's docstring)."""
        s0 = max(1, s0)
        if s0 >= 4:  # a multiple of 4: an even number of slabs of each colour, shared evenly by two or four threads
            return s0 - s0 % 4
        if periodic:  # a ring of slabs: even, so that the two colours alternate round it
            return min(s0, 2)
        return s0

    @staticmethod
    def _cells(extent: np.ndarray, periodic: bool, h0: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(axes, cell counts, cell edges) for cells of edge at least h0 / CELLS_PER_REACH along the permuted axes.

        The slab axis is the one of most cells of edge h0. A periodic box's edge is cut
        into whole cells; open space is covered from its corner.
        """
        if periodic:
            coarse = np.maximum(1, np.floor(extent / h0))
        else:
            coarse = np.floor(extent / h0) + 1
        a = int(np.argmax(coarse))
        axes = np.array([a] + [d for d in range(3) if d != a], dtype=np.int64)
        h = h0 / np.array(CELLS_PER_REACH, dtype=np.float64)
        if periodic:
            nc = np.maximum(1, np.floor(extent[axes] / h)).astype(np.int64)
            # a row needs 2 ⌈r_s / h⌉ + 1 cells round the box: halve cells of edge r_s where they are too few
            thin = (nc < 3) & (h >= h0)
            h[thin] /= 2
            nc = np.maximum(1, np.floor(extent[axes] / h)).astype(np.int64)
            return axes, nc, extent[axes] / nc
        return axes, (np.floor(extent[axes] / h) + 1).astype(np.int64), h

    @property
    def cells(self) -> int:
        """Number of cells."""
        return int(self.nc.prod())


class VerletList:
    """A half Verlet list of the pairs closer than r_s = cutoff + skin, rebuilt when needed.

    The list is rebuilt (:meth:`build`) when some particle has moved more than skin / 2
    since the last build (positions continued through wraps, :func:`gather_moved`): then
    no pair closer than the cutoff can be missing, since the two particles have each
    moved at most skin / 2 (Verlet 1967).

    Parameters
    ----------
    cutoff, skin : float (length)
    n : int, the number of particles
    box : None or (3,) float64, the periodic box
    exclude : (m, 2) int64, pairs never listed

    Attributes
    ----------
    order : (n,) int64, order[k] = the particle at sorted position k (None before the first build)
    xs : (n, 3) float64, the positions of the last evaluation in sorted order, continued from ``xb``
    xb : (n, 3) float64, the positions of the last build in sorted order, wrapped into the box
    start, nbr : the CSR list over sorted positions (int64 (n + 1,), int32 (capacity,))
    plain : (n,) int32, how many of each particle's partners come first, listed without an image
    builds : int, number of builds; build_seconds : float, time spent in them
    """

    def __init__(self, cutoff: float, skin: float, n: int, box: np.ndarray | None, exclude: np.ndarray) -> None:
        self.cutoff, self.skin, self.reach = cutoff, skin, cutoff + skin
        self.n = n
        self.periodic = box is not None
        self.box = np.array(box, dtype=np.float64) if self.periodic else np.zeros(3)
        self.inv_box = 1.0 / self.box if self.periodic else np.zeros(3)
        #: Two positions are the same one wrapped when they differ by a multiple of L to this.
        self.tolerance = 8.0 * np.finfo(float).eps * float(self.box.max()) if self.periodic else 0.0
        both = np.concatenate([exclude, exclude[:, ::-1]]) if len(exclude) else np.zeros((0, 2), dtype=np.int64)
        both = both[np.lexsort((both[:, 1], both[:, 0]))]
        self.ex_start = np.concatenate([[0], np.cumsum(np.bincount(both[:, 0], minlength=n))]).astype(np.int64)
        self.ex_list = np.ascontiguousarray(both[:, 1], dtype=np.int64)
        self.builds = 0
        self.build_seconds = 0.0
        self.order: np.ndarray | None = None
        self.xs = np.empty((n, 3))
        self.xb = np.empty((n, 3))
        self.start = np.zeros(n + 1, dtype=np.int64)
        self.plain = np.zeros(n, dtype=np.int32)
        self.nbr = np.empty(0, dtype=np.int32)
        self.slab_lo = np.zeros(2, dtype=np.int64)
        self.grid: Grid | None = None
        self._per_particle: float | None = None
        self._pairs: np.ndarray | None = None

    @property
    def size(self) -> int:
        """Number of pairs in the list."""
        return int(self.start[-1])

    @property
    def partners(self) -> np.ndarray:
        """``nbr`` as unsigned 32-bit integers (a view): indices the kernels need not test for a negative wrap."""
        return self.nbr.view(np.uint32)

    def update(self, x: np.ndarray) -> bool:
        """Make ``xs`` hold x in sorted order and the list valid for x; True if ``xs`` held x already.

        "Already" means every coordinate equal to the last evaluation's, or, in a periodic
        box, differing by a non-zero multiple of the edge to within ``tolerance`` (the
        particle wrapped back into the box): the same physical positions.
        """
        if self.order is None:
            self.build(x)
            return False
        if differing_wrapped(x, self.order, self.xs, self.box, self.inv_box, self.periodic, self.tolerance) == 0:
            return True
        limit = 0.5 * self.skin
        if gather_moved(x, self.order, self.xb, self.xs, self.box, self.inv_box, self.periodic, limit * limit):
            self.build(x)
        return False

    def build(self, x: np.ndarray) -> None:
        """Sort the particles into cells and search the stencil of each (the module's docstring)."""
        t0 = time.perf_counter()
        n = self.n
        g = self.grid  # a periodic box's grid depends on the box alone: made once
        if g is None or not self.periodic:
            g = Grid(x, self.box if self.periodic else None, self.reach)
        cells = np.empty(n, dtype=np.int64)
        cell_of(x, g.lo, g.inv_h, g.nc, g.axes, self.box, self.periodic, cells)
        order = np.empty(n, dtype=np.int64)
        cell_start = np.empty(g.cells + 1, dtype=np.int64)
        sort_by_cell(cells, g.cells, order, cell_start)
        del cells
        gather_wrapped(x, order, self.box, self.periodic, self.xb)
        self.xs[...] = self.xb
        slab_lo = np.ascontiguousarray(cell_start[g.slab_cells])
        if self._per_particle is None:  # the first build: half the partners of a uniform density
            volume = float(np.prod(g.nc / g.inv_h))  # the box, or the grid round the particles
            self._per_particle = min(n, 2.0 * np.pi / 3.0 * self.reach**3 * n / volume)
        cap = np.diff(slab_lo) * int(np.ceil(SLACK * self._per_particle + 4)) + 64
        count = np.empty(n, dtype=np.int64)
        needed = np.zeros(g.slabs, dtype=np.int64)
        reach2 = self.reach**2
        for _ in range(2):
            base = np.concatenate([[0], np.cumsum(cap)[:-1]]).astype(np.int64)
            total = int(cap.sum())
            if self.nbr.shape[0] < total:
                self.nbr = np.empty(0, dtype=np.int32)  # the old one freed before the larger one is made
                self.nbr = np.empty(total, dtype=np.int32)
            if g.by_rows:
                search_rows(self.xb, cell_start, g.nc, g.axes, g.rows, g.slab_cells, g.slab_of_layer, g.next_slab,
                            self.box, self.periodic, reach2, order, self.ex_start, self.ex_list, base, cap, self.nbr,
                            count, self.plain, needed)  # fmt: skip
            else:
                search_cells(self.xb, cell_start, g.nc, g.stencil, g.slab_cells, g.slab_of_layer, g.next_slab,
                             self.box, self.inv_box, reach2, order, self.ex_start, self.ex_list, base, cap, self.nbr,
                             count, self.plain, needed)  # fmt: skip
            if (needed <= cap).all():
                break
            cap = needed + 64  # the exact need, found by the first search
        compact(self.nbr, base, slab_lo, count, self.start)
        self.order, self.slab_lo, self.grid = order, slab_lo, g
        self._per_particle = self.size / n
        self._pairs = None
        self.builds += 1
        self.build_seconds += time.perf_counter() - t0

    def pairs(self) -> np.ndarray:
        """The listed pairs as particle indices, (m, 2) int64: one new array per build, the same one until the next."""
        if self._pairs is None:
            k = np.repeat(self.order, np.diff(self.start))
            self._pairs = np.stack([k, self.order[self.nbr[: self.size]]], axis=1)
        return self._pairs
