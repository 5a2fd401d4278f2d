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
all in loops without branches, on the SIMD lanes; boxes of so few cells that a row
would meet a cell twice are searched cell by cell. Those kernels are
:mod:`potentia.terms._neighbour_search`. O(n) time, O(n × partners) memory. The list is
rebuilt when some particle has moved more than skin / 2 since the build: two particles
then approach by at most the skin, and no pair closer than rc can be missing.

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

import time

import numpy as np
from numba import njit, prange

from ._neighbour_search import (
    cell_of,
    compact,
    gather_wrapped,
    search_cells,
    search_rows,
    sort_by_cell,
)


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


@njit(cache=True, inline="always")
def _differs(y, ys, L, inv_L, periodic, tolerance):
    """Whether a coordinate y differs from ys other than by a wrap: not equal, nor (in a box) ys + w L, w ≠ 0."""
    d = y - ys
    if d == 0.0:
        return False
    if periodic:
        w = np.rint(d * inv_L)
        if w != 0.0 and abs(d - L * w) <= tolerance:
            return False
    return True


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
            bad += _differs(x[i, r], xs[k, r], box[r], inv_box[r], periodic, tolerance)
    return bad


#: Particles :func:`same_wrapped` compares one by one before it compares them all in parallel.
FIRST_LOOK = 64


@njit(cache=True)
def _first_differ(x, order, xs, box, inv_box, periodic, tolerance, m):
    """Whether any coordinate of the first m particles in sorted order differs (:func:`differing_wrapped`)."""
    for k in range(m):
        i = order[k]
        for r in range(3):
            if _differs(x[i, r], xs[k, r], box[r], inv_box[r], periodic, tolerance):
                return True
    return False


def same_wrapped(x, order, xs, box, inv_box, periodic, tolerance) -> bool:
    """Whether x[order[k]] is xs[k] for every k, but for wraps (:func:`differing_wrapped` == 0).

    The first ``FIRST_LOOK`` particles are compared first, and their first difference ends
    the comparison: after a step every particle has moved, and a new state is told from the
    last one without a pass over all of them.
    """
    if _first_differ(x, order, xs, box, inv_box, periodic, tolerance, min(FIRST_LOOK, order.shape[0])):
        return False
    return differing_wrapped(x, order, xs, box, inv_box, periodic, tolerance) == 0


# -- the list -----------------------------------------------------------------------------
#: Cells along the (slab, middle, rows') axes have an edge of at least r_s / CELLS_PER_REACH[t]. Fine cells along
#: the rows make each row as long as its partners reach and no longer; coarse ones across make fewer rows, each
#: copied once per home cell (:func:`search_rows`); fine layers along the slab axis let the slabs be cut more evenly.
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
        if same_wrapped(x, self.order, self.xs, self.box, self.inv_box, self.periodic, self.tolerance):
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
