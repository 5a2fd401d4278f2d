"""The strand solver: implicit Euler for systems that fall apart into independent chains.

Hair strands, ropes and chains number their particles along themselves, and
every element (a stretch spring, a bend triple, a collider acting on one
particle) joins particles of one strand. The implicit system
(M − h D − h² K) Δv = h (f0 + h K v0) of :class:`~.implicit.ImplicitEuler`
is then block diagonal, one block per strand, and each block is a band of
3x3 particle blocks, of half-bandwidth q particles for elements that span q
particles (q = 2 with bend triples; ``_band.py``). This module solves it
strand by strand:

* one compiled pass per strand evaluates the built-in terms' forces and
  Jacobian blocks with the element kernels the general path uses
  (``terms/_kernels.py``: ``axial_frame``, ``axial_force_at``,
  ``axial_blocks_at``, ``bend_frame``, ``bend_forces_at``, ``bend_blocks*_at``,
  ``plane_penalty``, ``plane_element_blocks``), each element's geometry
  computed once for its forces and its blocks, and adds them straight into the strand's band
  (``_band.add_block``), with the right-hand side;
* it factors the band (``_band.cholesky``) and solves it, still in cache;
* strands are cut into one block per thread, with no element shared between
  blocks, so the threads never write the same particle, and each strand is
  computed serially: the same bits on every run and on any number of threads.

No sparse matrix is formed, and a step allocates nothing proportional to the
scene: the band of one strand per thread is kept between steps. The terms'
arrays are read on every step where one term holds a family's elements in
strand order (every generator); several terms of a family, or elements out of
strand order, are gathered into copies in strand order on every step.

A term that is not one of the built-in families (a :class:`~potentia.Term`
of the user's own, say) keeps working: its forces are added by its own
``add_forces`` before the pass, and its Jacobian blocks, from its
``add_jacobians``, are sorted by strand once per pattern and added into the
band in the pass.

**When it applies.** Strands are found from the elements: two neighbouring
particles i and i + 1 belong to one strand when an element that spans at most
``MAX_SPAN`` places along the numbering joins particles on both sides of the
cut between them. The system is *strand-shaped* when every element then lies
within one strand. The matrix must also be symmetric: with
``definite=False`` damped springs and colliders are not.
"""

from __future__ import annotations

import numba
import numpy as np
from numba import njit, prange

from ..assembly import JacobianAccumulator
from ..terms import _kernels as kern
from ..terms.base import Term
from ..terms.bend import BendSpring
from ..terms.colliders import Plane, Sphere
from ..terms.fields import Drag, Gravity
from ..terms.pair import RadialPair
from ._band import add_block, cholesky, cholesky_solve, symv

#: An element joining particles at most this many places apart along the
#: numbering holds them on one strand (bend triples span 2).
MAX_SPAN = 3
#: Widest half-bandwidth (in particles) of a strand the band solver takes; wider systems take the general path.
MAX_BANDWIDTH = 16
#: Elements of a term of the user's own whose blocks are not symmetric to this
#: relative tolerance make the strand solver decline (Cholesky needs A = Aᵀ).
SYMMETRY_TOLERANCE = 1e-10


class NotStrandShaped(ValueError):
    """The system's implicit matrix does not decouple into strands (the message says where)."""

    def __init__(self, message: str, user_term: bool = False) -> None:
        super().__init__(message)
        #: Whether a term of the user's own is the cause.
        self.user_term = user_term


def _overrides(term: Term, cls: type, *methods: str) -> bool:
    """Whether ``term`` replaces any of ``methods`` of the built-in class ``cls``."""
    return any(getattr(type(term), m) is not getattr(cls, m) for m in methods)


def _native(term: Term, cls: type) -> bool:
    """Whether the pass evaluates ``term`` itself: a built-in class, not overridden, and not a moving plane.

    A moving sphere is the static one about its moving centre (``Sphere.anchor``), so the pass takes it too.
    """
    if getattr(term, "motion", None) is not None and cls is not Sphere:  # a moving plane: its own methods
        return False
    return isinstance(term, cls) and not _overrides(term, cls, "add_forces", "add_jacobians")


def _is_builtin(term: Term) -> bool:
    return type(term).__module__.startswith("potentia.")


def _bounds(elements: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(lowest, highest) particle of every element (m, q), ignoring negative entries (no particle)."""
    e = np.asarray(elements)
    e = np.ascontiguousarray(e.reshape(len(e), -1), dtype=np.int64)
    lo, hi = np.empty(len(e), dtype=np.int64), np.empty(len(e), dtype=np.int64)
    _element_bounds(e, lo, hi)
    return lo, hi


@njit(cache=True)
def _element_bounds(e, lo, hi):
    for k in range(e.shape[0]):
        a, b = np.iinfo(np.int64).max, -1
        for i in e[k]:
            if i >= 0:
                a = min(a, i)
                b = max(b, i)
        lo[k], hi[k] = a, b


def find_strands(n: int, bounds: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """Strand offsets (S + 1,): strand s holds particles offsets[s] … offsets[s + 1] − 1.

    ``bounds`` holds the :func:`_bounds` of each term's elements. A cut between
    particles i and i + 1 is kept unless an element of span at most
    ``MAX_SPAN`` (its highest minus its lowest particle) crosses it.
    """
    cover = np.zeros(n + 1, dtype=np.int64)
    for lo, hi in bounds:
        short = (hi - lo <= MAX_SPAN) & (hi > lo)
        cover += np.bincount(lo[short], minlength=n + 1)
        cover -= np.bincount(hi[short], minlength=n + 1)
    crossing = np.cumsum(cover[:-1])  # elements crossing the cut after particle i
    cuts = np.flatnonzero(crossing[:-1] == 0) + 1
    return np.concatenate([[0], cuts, [n]]).astype(np.int64)


def _strand_of(offsets: np.ndarray, particles: np.ndarray) -> np.ndarray:
    return np.searchsorted(offsets, particles, side="right") - 1


def _describe(offsets: np.ndarray, s: int) -> str:
    return f"strand {s} (particles {offsets[s]}–{offsets[s + 1] - 1})"


def _first_crossing(label: str, elements: np.ndarray, bounds, offsets: np.ndarray) -> str | None:
    """A sentence naming the first element of a term (its :func:`_bounds`) that joins two strands, or None."""
    lo, hi = bounds
    a, b = _strand_of(offsets, lo), _strand_of(offsets, hi)
    bad = np.flatnonzero(a != b)
    if not len(bad):
        return None
    e = int(bad[0])
    row = np.asarray(elements)[e]
    particles = ", ".join(str(int(i)) for i in np.atleast_1d(row) if i >= 0)
    return (
        f"{label} element {e} (particles {particles}) couples {_describe(offsets, int(a[e]))} and "
        f"{_describe(offsets, int(b[e]))}"
    )


def _sorted_by_strand(offsets: np.ndarray, lo: np.ndarray) -> tuple[np.ndarray | None, np.ndarray]:
    """(permutation or None if already in strand order, starts (S + 1,)) of elements of lowest particles lo."""
    strand = _strand_of(offsets, lo)
    order = None
    if len(strand) > 1 and (np.diff(strand) < 0).any():
        order = np.argsort(strand, kind="stable")
        strand = strand[order]
    starts = np.searchsorted(strand, np.arange(len(offsets)), side="left").astype(np.int64)
    return order, starts


class _Family:
    """Elements of several terms of one kind, concatenated in strand order.

    With one term whose elements are already in strand order (every generator),
    the arrays are the term's own (no copy); otherwise they are gathered in
    strand order on every step. Either way they are read afresh each step.
    """

    def __init__(self, offsets, lows: list[np.ndarray]) -> None:
        """``lows``: each term's elements' lowest particles."""
        self.order, self.starts = _sorted_by_strand(offsets, np.concatenate(lows) if len(lows) > 1 else lows[0])
        self.copied = len(lows) > 1 or self.order is not None

    def arrays(self, per_term: list[tuple[np.ndarray, ...]]) -> tuple[np.ndarray, ...]:
        if not self.copied:
            return tuple(np.ascontiguousarray(a) for a in per_term[0])
        out = []
        for column in zip(*per_term, strict=True):
            a = np.concatenate(column)
            out.append(np.ascontiguousarray(a if self.order is None else a[self.order]))
        return tuple(out)


_EMPTY_I = np.zeros(0, dtype=np.int64)
_EMPTY_F = np.zeros(0)
_EMPTY_V = np.zeros((0, 3))


class StrandPlan:
    """How one system's implicit step is solved strand by strand; built once, reused every step.

    Parameters
    ----------
    system : ParticleSystem
    definite : bool
        The ``definite`` of the integrator (negative semi-definite Jacobians).

    Raises
    ------
    NotStrandShaped
        If an element couples two strands, or the matrix would not be symmetric.
    """

    def __init__(self, system, definite: bool) -> None:
        self.signature = plan_signature(system, definite)
        self.definite = bool(definite)
        n = system.n
        pairs, bends, spheres, planes, drags, gravities, others = [], [], [], [], [], [], []
        for t in system.terms:
            if _native(t, RadialPair):
                pairs.append(t)
            elif _native(t, BendSpring):
                bends.append(t)
            elif _native(t, Sphere):
                spheres.append(t)
            elif _native(t, Plane):
                planes.append(t)
            elif _native(t, Drag):
                drags.append(t)
            elif _native(t, Gravity) and not gravities:  # a second field is one of the others
                gravities.append(t)
            else:
                others.append(t)
        if not definite:
            for t in pairs + spheres:
                if np.any(t.damping):
                    raise NotStrandShaped(
                        f"{t.label} has damping, whose exact Jacobian (definite=False) is not symmetric; the strand "
                        "solver needs a symmetric matrix: use definite=True"
                    )
        self.pairs, self.bends, self.others = pairs, bends, others
        self.with_jacobians = [t for t in others if type(t).add_jacobians is not Term.add_jacobians]
        # the user's terms' blocks, evaluated once here to learn their elements
        extra = _user_parts(self.with_jacobians, system.x, system.v, definite)
        labelled = [(t, t.pairs) for t in pairs] + [(t, t.triples) for t in bends]
        labelled += [(t, e) for t, _, e, _, _ in extra]
        bounds = [_bounds(e) for _, e in labelled]
        self.offsets = find_strands(n, bounds)
        for (t, e), b in zip(labelled, bounds, strict=True):
            problem = _first_crossing(t.label, e, b, self.offsets)
            if problem:
                raise NotStrandShaped(problem, user_term=not _is_builtin(t))
        self.q = max([1] + [int((hi - lo).max(initial=0)) for lo, hi in bounds])  # half-bandwidth in particles
        if self.q > MAX_BANDWIDTH:  # a liquid or a sheet numbered as one "strand": not a band worth solving
            widest = max(range(len(bounds)), key=lambda k: int((bounds[k][1] - bounds[k][0]).max(initial=0)))
            raise NotStrandShaped(f"{labelled[widest][0].label} couples particles {self.q} places apart along the "
                                  f"numbering, more than the {MAX_BANDWIDTH} a strand's band may span")  # fmt: skip
        S = len(self.offsets) - 1
        # families, in strand order (the pairs' bounds come first in ``bounds``, then the bends')
        lows = [lo for lo, _ in bounds]
        self._pairs = _Family(self.offsets, lows[: len(pairs)]) if pairs else None
        self._bends = _Family(self.offsets, lows[len(pairs) : len(pairs) + len(bends)]) if bends else None
        self._no_elements = np.zeros(S + 1, dtype=np.int64)  # the starts of an absent family
        self._pair_kinds = None
        if self._pairs is not None:
            kinds = [np.full(t.size, t.kind, dtype=np.int64) for t in pairs]
            self._pair_kinds = self._pairs.arrays([(k,) for k in kinds])[0]
        self.spheres = (
            np.array([t.center for t in spheres]).reshape(-1, 3),
            np.array([t.radius for t in spheres], dtype=float),
            np.array([t.stiffness for t in spheres], dtype=float),
            np.array([t.damping for t in spheres], dtype=float),
            np.zeros((len(spheres), 3)),
        )
        self._moving_spheres = [(k, t) for k, t in enumerate(spheres) if t.motion is not None]
        self.planes = (
            np.array([t.point for t in planes]).reshape(-1, 3),
            np.array([t.normal for t in planes]).reshape(-1, 3),
            np.array([t.stiffness for t in planes], dtype=float),
            np.array([t.damping for t in planes], dtype=float),
        )
        if len(drags) == 1:
            self.drag = drags[0].coefficient
        elif drags:
            self.drag = np.sum([t.coefficient for t in drags], axis=0)
        else:
            self.drag = _EMPTY_F
        self.gravity = gravities[0] if gravities else None
        # the user's blocks, by strand
        self._extra_signature = None
        self._extra = (_EMPTY_I, _EMPTY_I, _EMPTY_I, np.zeros((0, 3, 3)), self._no_elements)
        if extra:
            self._layout_extra(extra)
        # blocks of strands per thread, balanced by particle count
        B = max(1, min(numba.config.NUMBA_NUM_THREADS, S))
        cut = np.searchsorted(self.offsets, n * np.arange(1, B) / B, side="left")
        self.blocks = np.unique(np.concatenate([[0], cut, [S]])).astype(np.int64)
        B = len(self.blocks) - 1
        P = int(np.diff(self.offsets).max())
        self._band = np.zeros((2, B, P, self.q + 1, 3, 3))
        self._rhs = np.zeros((B, 2, 3 * P))  # the right-hand side, and the factor's reciprocal pivots
        self._t3 = np.zeros((2, B, 3, 3))
        self._t9 = np.zeros((B, 3, 3, 3, 3))
        self._failed = np.full(B, -1, dtype=np.int64)
        self.f = np.zeros((n, 3))
        self._views: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._vflat: np.ndarray | None = None
        self.fext = np.zeros((n, 3)) if others else _EMPTY_V
        self.x1 = np.zeros((n, 3))
        self.v1 = np.zeros((n, 3))
        self._box = kern.image_box(system.box)

    @property
    def strands(self) -> int:
        """Number of strands S."""
        return len(self.offsets) - 1

    def strand_name(self, s: int) -> str:
        return _describe(self.offsets, s)

    # -- the user's blocks ------------------------------------------------------------
    def _layout_extra(self, parts) -> None:
        """Sort the entries of the user's blocks by strand: where each block of each element goes."""
        self._extra_signature = _parts_signature(parts)
        rows, cols, kinds = [], [], []
        for _, key, e, _, _ in parts:
            q = e.shape[1]
            r = np.repeat(e, q, axis=1).reshape(-1, q, q)
            c = np.tile(e, (1, q)).reshape(-1, q, q)
            rows.append(r.ravel())
            cols.append(c.ravel())
            kinds.append(np.full(r.size, 0 if key == "dfdx" else 1, dtype=np.int64))
        rows, cols, kinds = (np.concatenate(a) for a in (rows, cols, kinds))
        lower = rows >= cols
        strand = _strand_of(self.offsets, rows)
        kept = np.flatnonzero(lower)
        order = kept[np.argsort(strand[kept], kind="stable")]
        slot = np.full(len(rows), -1, dtype=np.int64)
        slot[order] = np.arange(len(order))
        sizes = np.cumsum([0] + [e.shape[0] * e.shape[1] ** 2 for _, _, e, _, _ in parts])
        self._extra_slots = [slot[a:b].reshape(e.shape[0], e.shape[1], e.shape[1])
                             for a, b, (_, _, e, _, _) in zip(sizes[:-1], sizes[1:], parts, strict=True)]  # fmt: skip
        starts = np.searchsorted(strand[order], np.arange(self.strands + 1), side="left").astype(np.int64)
        self._extra = (rows[order], cols[order], kinds[order], np.zeros((len(order), 3, 3)), starts)

    def _gather_extra(self, x, v) -> None:
        """The user's blocks at (x, v) into their places, checked for symmetry and strand locality."""
        parts = _user_parts(self.with_jacobians, x, v, self.definite)
        if _parts_signature(parts) != self._extra_signature:
            for t, _, e, _, _ in parts:
                lo, hi = _bounds(e)
                problem = _first_crossing(t.label, e, (lo, hi), self.offsets)
                if problem:
                    raise NotStrandShaped(problem, user_term=not _is_builtin(t))
                if int((hi - lo).max(initial=0)) > self.q:
                    raise NotStrandShaped(f"{t.label}'s elements now span more particles than when the plan was made")
            self._layout_extra(parts)
        out = self._extra[3]
        for (t, _, e, blocks, pair), slots in zip(parts, self._extra_slots, strict=True):
            blocks = np.ascontiguousarray(blocks, dtype=np.float64)
            if pair:
                asym = _gather_pair(blocks, slots, out)
            else:
                asym = _gather_elements(blocks.reshape(e.shape[0], e.shape[1], e.shape[1], 3, 3), slots, out)
            if asym > SYMMETRY_TOLERANCE:
                raise NotStrandShaped(
                    f"the Jacobian blocks of {t.label} are not symmetric (relative asymmetry {asym:.1e}); the "
                    "strand solver needs a symmetric matrix",
                    user_term=not _is_builtin(t),
                )

    def _read_only(self, a: np.ndarray) -> np.ndarray:
        """A read-only view of an input array, kept while the array is: one compiled kernel for any mix of flags."""
        if not a.flags.writeable:
            return a
        kept = self._views.get(id(a))
        if kept is not None and kept[0] is a:
            return kept[1]
        view = a.view()
        view.flags.writeable = False
        if len(self._views) > 256:  # arrays made afresh each step (a NumPy radial profile) are not kept long
            self._views.clear()
        self._views[id(a)] = (a, view)
        return view

    # -- the step ----------------------------------------------------------------------
    def step(self, system, h: float, dvp: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray] | int:
        """(x1, v1) of one linearised backward Euler step, or the first strand whose matrix is not definite.

        ``dvp`` (n, 3): the prescribed Δv of the driven particles (zero elsewhere), or None.
        The arrays are the plan's buffers, overwritten by the next step.
        """
        x, v = system.x, system.v
        for k, sphere in self._moving_spheres:  # centre and centre velocity at the system's time
            self.spheres[0][k], self.spheres[4][k] = sphere.anchor()
        if self.others:
            self.fext.fill(0.0)
            for t in self.others:
                t.add_forces(x, v, self.fext)
            if self.with_jacobians:
                self._gather_extra(x, v)
        if self._pairs is not None:
            per_term = [(t._k, t._l, *t._profile(x), t.damping) for t in self.pairs]
            pk, pl, p0, p1, kd = self._pairs.arrays(per_term)
            kinds, pstart = self._pair_kinds, self._pairs.starts
        else:
            pk = pl = kinds = _EMPTY_I
            p0 = p1 = kd = _EMPTY_F
            pstart = self._no_elements
        if self._bends is not None:
            b = self._bends.arrays([(*t._i, t.stiffness, t._cos0, t._sin0) for t in self.bends])
            bstart = self._bends.starts
        else:
            b = (_EMPTY_I, _EMPTY_I, _EMPTY_I, _EMPTY_F, _EMPTY_F, _EMPTY_F)
            bstart = self._no_elements
        weights = _EMPTY_V if self.gravity is None else self.gravity._weights
        if self._vflat is None or self._vflat.base is not v:
            self._vflat = v.reshape(-1)  # a view of the same buffer, made once
        inputs = (x, v, self._vflat, system.masses, system.fixed, _EMPTY_V if dvp is None else dvp, self._box,
                  self.offsets,
                  self.blocks,
                  pk, pl, kinds, p0, p1, kd, pstart, *b, bstart, *self.spheres, *self.planes, self.drag, weights,
                  self.fext, *self._extra)  # fmt: skip
        strand_step(
            float(h), self.definite, self.q, *(self._read_only(a) for a in inputs),
            self._band[0], self._band[1], self._rhs, self._t3[0], self._t3[1], self._t9,
            self.f, self.x1, self.v1, self._failed,
        )  # fmt: skip
        failed = self._failed[self._failed >= 0]
        if len(failed):
            return int(failed.min())
        return self.x1, self.v1


def plan_signature(system, definite: bool) -> tuple:
    """What a plan depends on: the system, its particle count and terms, and ``definite``."""
    return (id(system), system.n, tuple(id(t) for t in system.terms), bool(definite))


def _user_parts(terms, x, v, definite: bool) -> list[tuple]:
    """Every block contribution of ``terms`` at (x, v), as (term, key, elements, blocks, pair), term by term."""
    out = []
    for t in terms:
        jac = JacobianAccumulator(x.shape[0])
        t.add_jacobians(x, v, jac, definite)
        out += [(t, *part) for part in jac.parts()]
    return out


def _parts_signature(parts) -> tuple:
    return tuple((id(t), key, id(e), e.shape, pair) for t, key, e, _, pair in parts)


@njit(cache=True, parallel=True)
def _gather_elements(blocks, slots, out):
    """out[slots[e, a, b]] = blocks[e, a, b] where the slot is >= 0; the largest relative asymmetry.

    The asymmetry of an element is max |B_ab − B_baᵀ| over max |B|. Elements in parallel: each
    writes its own slots, and the largest of the per-element asymmetries is the same on any thread count.
    """
    m = blocks.shape[0]
    q = blocks.shape[1]
    asym = np.zeros(m)
    for e in prange(m):
        big = 0.0
        diff = 0.0
        for a in range(q):
            for b in range(q):
                for r in range(3):
                    for t in range(3):
                        big = max(big, abs(blocks[e, a, b, r, t]))
                        diff = max(diff, abs(blocks[e, a, b, r, t] - blocks[e, b, a, t, r]))
                k = slots[e, a, b]
                if k >= 0:
                    out[k] = blocks[e, a, b]
        if big > 0.0:
            asym[e] = diff / big
    return asym.max() if m > 0 else 0.0


@njit(cache=True, parallel=True)
def _gather_pair(B, slots, out):
    """The four blocks ±B[e] (PAIR_SIGNS) of each pair into out[slots[e, a, b]]; the largest asymmetry of B.

    Pairs in parallel, as in :func:`_gather_elements`.
    """
    m = B.shape[0]
    asym = np.zeros(m)
    for e in prange(m):
        big = 0.0
        diff = 0.0
        for r in range(3):
            for t in range(3):
                big = max(big, abs(B[e, r, t]))
                diff = max(diff, abs(B[e, r, t] - B[e, t, r]))
        for a in range(2):
            for b in range(2):
                k = slots[e, a, b]
                if k >= 0:
                    sign = 1.0 if a == b else -1.0
                    for r in range(3):
                        for t in range(3):
                            out[k, r, t] = sign * B[e, r, t]
        if big > 0.0:
            asym[e] = diff / big
    return asym.max() if m > 0 else 0.0


@njit(cache=True, parallel=True)
def strand_step(
    h, definite, q, x, v, vflat, m, fixed, dvp, box, offsets, blocks,
    pk, pl, pkind, pp0, pp1, pkd, pstart,
    bi0, bi1, bi2, bk, bcos0, bsin0, bstart,
    centers, radii, sks, skd, vzero,
    qpoints, qnormals, qks, qkd,
    drag, weights, fext,
    er, ec, ekind, eblocks, estart,
    Kb, Db, rhs, tK, tD, t9,
    f, x1, v1, failed,
):  # fmt: skip
    """One linearised backward Euler step of every strand (see the module docstring).

    For strand s, particles a0 … a0 + P − 1 and N = 3P unknowns::

        f = Σ_terms f_e,   K = Σ ∂f_e/∂x,   D = Σ ∂f_e/∂v         (element kernels, into the band)
        A = M − h D − h² K,   b = h (f + h K v0)
        fixed and driven unknowns d: b −= A[:, d] Δv_d, then A_dd = I, b_d = Δv_d, A's row and column d cleared
        A Δv = b (band Cholesky),   v1 = v0 + Δv,   x1 = x0 + h v1

    ``dvp`` (n, 3) holds the prescribed Δv of driven particles (zero for fixed
    ones), or is empty (0, 3) when nothing is driven. ``box`` is the kernels' periodic box
    (``_kernels.image_box``): pairs and bends measure minimum images in it.

    ``failed[block]`` receives the first strand of the block whose A is not
    positive definite (its x1, v1 are then not written), or −1.
    """
    nb = blocks.shape[0] - 1
    # The compiled body is _strand's, so the parallel analysis sees a small loop. Its arguments are spelled out:
    # passed as one tuple (``*args``) they cost more compilation (53 s against 45 s, measured), not less.
    for blk in prange(nb):
        failed[blk] = -1
        for s in range(blocks[blk], blocks[blk + 1]):
            ok = _strand(
                s, blk, h, definite, x, v, vflat, m, fixed, dvp, box, offsets, q,
                pk, pl, pkind, pp0, pp1, pkd, pstart,
                bi0, bi1, bi2, bk, bcos0, bsin0, bstart,
                centers, radii, sks, skd, vzero,
                qpoints, qnormals, qks, qkd,
                drag, weights, fext,
                er, ec, ekind, eblocks, estart,
                Kb, Db, rhs, tK, tD, t9,
                f, x1, v1,
            )  # fmt: skip
            if not ok and failed[blk] < 0:
                failed[blk] = s


@njit(cache=True, fastmath=kern.CONTRACT)
def _strand(
    s, blk, h, definite, x, v, vflat, m, fixed, dvp, box, offsets, q,
    pk, pl, pkind, pp0, pp1, pkd, pstart,
    bi0, bi1, bi2, bk, bcos0, bsin0, bstart,
    centers, radii, sks, skd, vzero,
    qpoints, qnormals, qks, qkd,
    drag, weights, fext,
    er, ec, ekind, eblocks, estart,
    Kb, Db, rhs, tK, tD, t9,
    f, x1, v1,
):  # fmt: skip
    """Strand s, on the work arrays of thread block ``blk``: False if its matrix is not positive definite."""
    K = Kb[blk]
    D = Db[blk]
    Kf = K.reshape(K.size)  # the same, flat: block row p is Kf[p·9(q + 1) : (p + 1)·9(q + 1)]
    Df = D.reshape(D.size)
    y = rhs[blk, 0]
    inv = rhs[blk, 1]
    a0 = offsets[s]
    P = offsets[s + 1] - a0
    size = 9 * (q + 1) * P
    for k in range(size):
        Kf[k] = 0.0
        Df[k] = 0.0
    # per-particle forces: gravity's weights m g, the user's terms, drag −c v (∂f/∂v = −c I)
    for i in range(a0, a0 + P):
        li = i - a0
        for r in range(3):
            fr = weights[i, r] if weights.shape[0] > 0 else 0.0
            if fext.shape[0] > 0:
                fr += fext[i, r]
            if drag.shape[0] > 0:
                fr -= drag[i] * v[i, r]
                D[li, q, r, r] -= drag[i]
            f[i, r] = fr
    # radial pairs: springs (note §5) and power laws (note §4)
    for e in range(pstart[s], pstart[s + 1]):
        i, j = pk[e], pl[e]
        frame = kern.axial_frame(x, v, i, x, v, j, box)
        F0, F1, F2 = kern.axial_force_at(frame, pkind[e], pp0[e], pp1[e], pkd[e])
        f[i, 0] -= F0
        f[i, 1] -= F1
        f[i, 2] -= F2
        f[j, 0] += F0
        f[j, 1] += F1
        f[j, 2] += F2
        kern.axial_blocks_at(frame, pkind[e], pp0[e], pp1[e], pkd[e], definite, tK, tD, blk)
        li, lj = i - a0, j - a0
        for L, B in ((K, tK[blk]), (D, tD[blk])):  # the pair's blocks ±B (PAIR_SIGNS)
            add_block(L, q, li, li, B, 1.0)
            add_block(L, q, lj, lj, B, 1.0)
            add_block(L, q, li, lj, B, -1.0)
            add_block(L, q, lj, li, B, -1.0)
    # bend triples (note §6)
    for e in range(bstart[s], bstart[s + 1]):
        frame = kern.bend_frame(x, bi0[e], bi1[e], bi2[e], box)
        kern.bend_forces_at(frame, bi0[e], bi1[e], bi2[e], bk[e], bcos0[e], bsin0[e], f)
        if definite:
            kern.bend_blocks_gauss_newton_at(frame, bk[e], bcos0[e], bsin0[e], t9, blk)
        else:
            kern.bend_blocks_at(frame, bk[e], bcos0[e], bsin0[e], t9, blk)
        tri = (bi0[e] - a0, bi1[e] - a0, bi2[e] - a0)
        for al in range(3):
            for be in range(3):
                add_block(K, q, tri[al], tri[be], t9[blk, al, be], 1.0)
    # sphere colliders: the CONTACT profile against the centre
    for c in range(radii.shape[0]):
        for i in range(a0, a0 + P):
            if kern.contact_free(x, i, centers, c, radii[c]):
                continue  # outside: no force and zero blocks (the CONTACT profile)
            frame = kern.axial_frame(x, v, i, centers, vzero, c, kern.OPEN_SPACE)  # a collider: no images
            F0, F1, F2 = kern.axial_force_at(frame, kern.CONTACT, sks[c], radii[c], skd[c])
            f[i, 0] -= F0
            f[i, 1] -= F1
            f[i, 2] -= F2
            kern.axial_blocks_at(frame, kern.CONTACT, sks[c], radii[c], skd[c], definite, tK, tD, blk)
            add_block(K, q, i - a0, i - a0, tK[blk], 1.0)
            add_block(D, q, i - a0, i - a0, tD[blk], 1.0)
    # planes
    for c in range(qks.shape[0]):
        for i in range(a0, a0 + P):
            lam, _ = kern.plane_penalty(x, v, i, qpoints[c], qnormals[c], qks[c], qkd[c])
            for r in range(3):
                f[i, r] -= lam * qnormals[c, r]
            kern.plane_element_blocks(x, v, i, qpoints[c], qnormals[c], qks[c], qkd[c], tK, tD, blk)
            add_block(K, q, i - a0, i - a0, tK[blk], 1.0)
            add_block(D, q, i - a0, i - a0, tD[blk], 1.0)
    # the user's blocks, sorted by strand
    for e in range(estart[s], estart[s + 1]):
        L = K if ekind[e] == 0 else D
        add_block(L, q, er[e] - a0, ec[e] - a0, eblocks[e], 1.0)
    # b = h (f + h K v0), A = M − h D − h² K
    symv(K, q, P, vflat, 3 * a0, y)
    for k in range(size):
        Kf[k] = -h * h * Kf[k] - h * Df[k]
    for p in range(P):
        for a in range(3):
            y[3 * p + a] = h * (f[a0 + p, a] + h * y[3 * p + a])
            K[p, q, a, a] += m[a0 + p]
    # driven particles: their prescribed Δv_d moves to the right-hand side, b −= A[:, d] Δv_d, with
    # A[k, d] = L[k, d − k + q] below the diagonal (k > d) and L[d, k − d + q]ᵀ above it (k < d)
    if dvp.shape[0] > 0:
        for d in range(P):
            if not fixed[a0 + d]:
                continue
            for k in range(max(0, d - q), min(P, d + q + 1)):
                if k == d or fixed[a0 + k]:
                    continue
                for a in range(3):
                    acc = 0.0
                    for b in range(3):
                        Akd = K[k, d - k + q, a, b] if k > d else K[d, k - d + q, b, a]
                        acc += Akd * dvp[a0 + d, b]
                    y[3 * k + a] -= acc
    # fixed and driven particles: Δv prescribed (0 when fixed), decoupled from the others (their block row and
    # column cleared)
    for p in range(P):
        if fixed[a0 + p]:
            for t in range(q + 1):
                for a in range(3):
                    for b in range(3):
                        K[p, t, a, b] = 0.0
            for k in range(p + 1, min(P, p + q + 1)):
                for a in range(3):
                    for b in range(3):
                        K[k, p - k + q, a, b] = 0.0
            for a in range(3):
                K[p, q, a, a] = 1.0
                y[3 * p + a] = dvp[a0 + p, a] if dvp.shape[0] > 0 else 0.0
    if cholesky(K, q, P, inv) >= 0:
        return False
    cholesky_solve(K, q, P, inv, y)
    for li in range(P):
        i = a0 + li
        for r in range(3):
            dv = (dvp[i, r] if dvp.shape[0] > 0 else 0.0) if fixed[i] else y[3 * li + r]
            v1[i, r] = v[i, r] + dv
            x1[i, r] = x[i, r] + h * v1[i, r]
    return True
