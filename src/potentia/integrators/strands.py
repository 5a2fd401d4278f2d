"""The strand solver: implicit Euler for systems that fall apart into independent chains.

Hair strands, ropes and chains number their particles along themselves, and
every element (a stretch spring, a bend triple, a collider acting on one
particle) joins particles of one strand. The implicit system
(M − h D − h² K) Δv = h (f0 + h K v0) of :class:`~.implicit.ImplicitEuler`
is then block diagonal, one block per strand, and each block is a band of
3x3 particle blocks, of half-bandwidth q particles for elements that span q
particles (q = 2 with bend triples; ``_band.py``). This module solves it
strand by strand:

* one compiled pass per strand evaluates the terms' elements, as each term
  describes them through :meth:`~potentia.Term.elements` (the records of
  :mod:`potentia.terms.elements`: radial pairs, bend triples, sphere and plane
  contacts, drag, constant forces), with the element kernels the general path
  uses (``terms/_kernels.py``: ``axial_frame``, ``axial_force_at``,
  ``axial_blocks_at``, ``bend_frame``, ``bend_forces_at``, ``bend_blocks*_at``,
  ``plane_penalty``, ``plane_element_blocks``, ``drag_at``), each element's
  geometry computed once for its forces and its blocks, and adds them straight
  into the strand's band (``_band.add_block``), with the right-hand side;
* it factors the band (``_band.cholesky``) and solves it, still in cache;
* strands are cut into one block per thread, with no element shared between
  blocks, so the threads never write the same particle, and each strand is
  computed serially: the same bits on every run and on any number of threads.

No sparse matrix is formed, and a step allocates nothing proportional to the
scene: the band of one strand per thread is kept between steps. The plan asks
every term for its elements on every step, so a parameter changed between
steps (a plane's stiffness) is seen at once, as on the general path; the
arrays are the terms' own where one term holds a family's elements in strand
order (every generator), and copies gathered in strand order otherwise. Index
arrays that change make the plan lay the strands out afresh.

A term without elements (``elements()`` returns None, as for a
:class:`~potentia.Term` of the user's own that does not describe itself) keeps
working: its forces are added by its own ``add_forces`` before the pass, and
its Jacobian blocks, from its ``add_jacobians``, are sorted by strand once per
pattern and added into the band in the pass. The kernel's arguments are the
records :class:`StrandState`, :class:`PairArgs`, :class:`BendArgs`,
:class:`ColliderArgs`, :class:`FieldArgs`, :class:`BlockArgs`, :class:`Work`
and :class:`Output`.

**When it applies.** Strands are found from the elements: two neighbouring
particles i and i + 1 belong to one strand when an element that spans at most
``MAX_SPAN`` places along the numbering joins particles on both sides of the
cut between them. The system is *strand-shaped* when every element then lies
within one strand. The matrix must also be symmetric: with
``definite=False`` damped springs and colliders are not.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np
from numba import njit, prange

from ..assembly import JacobianAccumulator
from ..terms import SHIPPED_TERMS
from ..terms import _kernels as kern
from ..terms.base import Term
from ..terms.elements import BendTriples, ParticleDrag, ParticleForces, PlaneContact, RadialPairs, SphereContact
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


def described(term: Term, x: np.ndarray) -> tuple | None:
    """The term's element records (:meth:`Term.elements`), when they describe all of its forces and blocks.

    The class that defines ``elements`` vouches for its own ``add_forces`` and ``add_jacobians``; a subclass that
    overrides either of them below it is evaluated through its own methods (None).
    """
    mro = type(term).__mro__
    owner = next(c for c in mro if "elements" in c.__dict__)
    if owner is Term:
        return None
    for method in ("add_forces", "add_jacobians"):
        definer = next(c for c in mro if method in c.__dict__)
        if definer is not owner and issubclass(definer, owner):
            return None
    return term.elements(x)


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


_EMPTY_I = np.zeros(0, dtype=np.int64)
_EMPTY_F = np.zeros(0)
_EMPTY_V = np.zeros((0, 3))

#: The element records the pass evaluates itself (:mod:`potentia.terms.elements`).
NATIVE = (RadialPairs, BendTriples, SphereContact, PlaneContact, ParticleDrag, ParticleForces)


# -- the kernel's arguments, grouped: a record per concern (NamedTuples of arrays reach Numba as typed tuples) --
class StrandState(NamedTuple):
    """The state and the layout: x, v (n, 3), v flat (3n,), masses (n,), fixed (n,), driven Δv (n, 3) or (0, 3),
    the kernels' box (2, 3), strand offsets (S + 1,) and the strands of each thread block (B + 1,)."""

    x: np.ndarray
    v: np.ndarray
    vflat: np.ndarray
    masses: np.ndarray
    fixed: np.ndarray
    dvp: np.ndarray
    box: np.ndarray
    offsets: np.ndarray
    blocks: np.ndarray


class PairArgs(NamedTuple):
    """:class:`RadialPairs` of every term in strand order, and each strand's first pair (S + 1,)."""

    k: np.ndarray
    l: np.ndarray
    profile: np.ndarray
    p0: np.ndarray
    p1: np.ndarray
    damping: np.ndarray
    start: np.ndarray


class BendArgs(NamedTuple):
    """:class:`BendTriples` of every term in strand order, and each strand's first triple (S + 1,)."""

    i0: np.ndarray
    i1: np.ndarray
    i2: np.ndarray
    stiffness: np.ndarray
    cos0: np.ndarray
    sin0: np.ndarray
    start: np.ndarray


class ColliderArgs(NamedTuple):
    """Spheres (centres, velocities (c, 3), radius, ks, kd (c,)) and planes (points, normals (p, 3), ks, kd (p,))."""

    centers: np.ndarray
    velocities: np.ndarray
    radii: np.ndarray
    sphere_ks: np.ndarray
    sphere_kd: np.ndarray
    points: np.ndarray
    normals: np.ndarray
    plane_ks: np.ndarray
    plane_kd: np.ndarray


class FieldArgs(NamedTuple):
    """Per-particle forces: drag coefficients (n,) or (0,), constant forces (n, 3) or (0, 3), the other terms'
    forces (n, 3) or (0, 3)."""

    drag: np.ndarray
    force: np.ndarray
    other: np.ndarray


class BlockArgs(NamedTuple):
    """The other terms' blocks by strand: rows, columns, kind (0: ∂f/∂x, 1: ∂f/∂v), blocks (b, 3, 3), starts."""

    rows: np.ndarray
    cols: np.ndarray
    kind: np.ndarray
    blocks: np.ndarray
    start: np.ndarray


class Work(NamedTuple):
    """Per-thread-block work arrays: the bands of K and D, right-hand side and pivots, element blocks."""

    K: np.ndarray
    D: np.ndarray
    rhs: np.ndarray
    tK: np.ndarray
    tD: np.ndarray
    t9: np.ndarray


class Output(NamedTuple):
    """What the pass writes: forces f, x1, v1 (n, 3), and each thread block's first failed strand (B,)."""

    f: np.ndarray
    x1: np.ndarray
    v1: np.ndarray
    failed: np.ndarray


def _frozen(record):
    """The record with read-only views of its arrays: one compiled kernel for any mix of the inputs' flags."""
    fields = []
    for a in record:
        a = np.ascontiguousarray(a)
        if a.flags.writeable:
            a = a.view()
            a.flags.writeable = False
        fields.append(a)
    return type(record)(*fields)


class _Family:
    """The records of one kind, of several terms, concatenated in strand order.

    With one record whose elements are already in strand order (every generator),
    the arrays are the term's own (no copy); otherwise they are gathered in
    strand order on every step. Either way they are read afresh each step.
    """

    def __init__(self, offsets, records: list, lows: list[np.ndarray]) -> None:
        """``lows``: each record's elements' lowest particles."""
        self.order, self.starts = _sorted_by_strand(offsets, np.concatenate(lows) if len(lows) > 1 else lows[0])
        self.copied = len(lows) > 1 or self.order is not None
        self.indices = [_indices(r) for r in records]  # what the layout was made for
        self.profiles = [getattr(r, "profile", None) for r in records]
        #: each pair's profile, in strand order (pairs only), laid out once
        self.kinds = self.arrays([(np.full(len(i[0]), p if p is not None else -1, dtype=np.int64),)
                                  for i, p in zip(self.indices, self.profiles, strict=True)])[0]  # fmt: skip

    def same_layout(self, records: list) -> bool:
        """Whether ``records`` hold the elements the family was laid out for (the same or equal index arrays)."""
        if [getattr(r, "profile", None) for r in records] != self.profiles:
            return False
        return len(records) == len(self.indices) and all(
            len(a) == len(b) and all(i is j or np.array_equal(i, j) for i, j in zip(a, b, strict=True))
            for a, b in zip((_indices(r) for r in records), self.indices, strict=True)
        )

    def arrays(self, per_term: list[tuple[np.ndarray, ...]]) -> tuple[np.ndarray, ...]:
        if not self.copied:
            return tuple(np.ascontiguousarray(a) for a in per_term[0])
        out = []
        for column in zip(*per_term, strict=True):
            a = np.concatenate(column)
            out.append(np.ascontiguousarray(a if self.order is None else a[self.order]))
        return tuple(out)


def _indices(record) -> tuple[np.ndarray, ...]:
    return (record.k, record.l) if isinstance(record, RadialPairs) else (record.i0, record.i1, record.i2)


class PlanKey:
    """What a plan depends on: the system and its terms (by identity), its particle count, and ``definite``.

    It holds them, so an identity is never that of a new object at a freed address.
    """

    def __init__(self, system, definite: bool) -> None:
        self.system, self.n, self.terms, self.definite = system, system.n, tuple(system.terms), bool(definite)

    def matches(self, system, definite: bool) -> bool:
        return (
            system is self.system
            and system.n == self.n
            and bool(definite) == self.definite
            and len(system.terms) == len(self.terms)
            and all(a is b for a, b in zip(system.terms, self.terms, strict=True))
        )


class StrandPlan:
    """How one system's implicit step is solved strand by strand; built once, reused every step.

    It sees the terms only through :meth:`Term.elements` (:func:`described`): records it knows
    (:data:`NATIVE`) are evaluated in its pass, every other term through ``add_forces`` and
    ``add_jacobians``.

    Parameters
    ----------
    system : ParticleSystem
    definite : bool
        The ``definite`` of the integrator (negative semi-definite Jacobians).
    terms : list of Term, optional
        The terms to solve with (default: all the system's); :func:`potentia.check_term` plans for one.

    Raises
    ------
    NotStrandShaped
        If an element couples two strands, or the matrix would not be symmetric.
    """

    def __init__(self, system, definite: bool, terms=None) -> None:
        self.key = PlanKey(system, definite)
        self.definite = bool(definite)
        x = system.x
        self.native, self.others = [], []  # terms evaluated in the pass; terms evaluated by their methods
        for t in system.terms if terms is None else terms:
            records = described(t, x)
            if records is not None and all(isinstance(r, NATIVE) for r in records):
                self.native.append(t)
            else:
                self.others.append(t)
        self.with_jacobians = [t for t in self.others if type(t).add_jacobians is not Term.add_jacobians]
        self._layout(system, self._records(x))

    def _records(self, x) -> dict[type, list[tuple[Term, object]]]:
        """The native terms' records at x, by kind, in the order of the system's terms."""
        out: dict[type, list] = {kind: [] for kind in NATIVE}
        for t in self.native:
            records = t.elements(x)
            if records is None or not all(isinstance(r, NATIVE) for r in records):
                raise NotStrandShaped(f"{t.label}'s elements changed kind since the plan was made")
            for r in records:
                out[type(r)].append((t, r))
        return out

    def _layout(self, system, records) -> None:
        """Strands, families and work arrays for the records and the other terms' blocks."""
        n, definite = system.n, self.definite
        pairs, bends = records[RadialPairs], records[BendTriples]
        if not definite:
            damped = [t for t, r in pairs if np.any(r.damping)] + [t for t, r in records[SphereContact] if r.damping]
            if damped:
                raise NotStrandShaped(
                    f"{damped[0].label} has damping, whose exact Jacobian (definite=False) is not symmetric; the "
                    "strand solver needs a symmetric matrix: use definite=True"
                )
        # the other terms' blocks, evaluated once here to learn their elements
        extra = _user_parts(self.with_jacobians, system.x, system.v, definite)
        labelled = [(t, r.particles()) for t, r in pairs + bends] + [(t, e) for t, _, e, _, _ in extra]
        bounds = [_bounds(e) for _, e in labelled]
        self.offsets = find_strands(n, bounds)
        for (t, e), b in zip(labelled, bounds, strict=True):
            problem = _first_crossing(t.label, e, b, self.offsets)
            if problem:
                raise NotStrandShaped(problem, user_term=type(t) not in SHIPPED_TERMS)
        self.q = max([1] + [int((hi - lo).max(initial=0)) for lo, hi in bounds])  # half-bandwidth in particles
        if self.q > MAX_BANDWIDTH:  # a liquid or a sheet numbered as one "strand": not a band worth solving
            widest = max(range(len(bounds)), key=lambda k: int((bounds[k][1] - bounds[k][0]).max(initial=0)))
            raise NotStrandShaped(f"{labelled[widest][0].label} couples particles {self.q} places apart along the "
                                  f"numbering, more than the {MAX_BANDWIDTH} a strand's band may span")  # fmt: skip
        S = len(self.offsets) - 1
        # families, in strand order (the pairs' bounds come first in ``bounds``, then the bends')
        lows = [lo for lo, _ in bounds]
        self._no_elements = np.zeros(S + 1, dtype=np.int64)  # the starts of an absent family
        self._pairs = _Family(self.offsets, [r for _, r in pairs], lows[: len(pairs)]) if pairs else None
        self._bends = _Family(self.offsets, [r for _, r in bends], lows[len(pairs) : len(pairs) + len(bends)]) \
            if bends else None  # fmt: skip
        # the other terms' blocks, by strand
        self._extra_parts = None
        self._extra = BlockArgs(_EMPTY_I, _EMPTY_I, _EMPTY_I, np.zeros((0, 3, 3)), self._no_elements)
        if extra:
            self._layout_extra(extra)
        # blocks of strands per thread, balanced by particle count
        B = max(1, min(numba.config.NUMBA_NUM_THREADS, S))
        cut = np.searchsorted(self.offsets, n * np.arange(1, B) / B, side="left")
        self.blocks = np.unique(np.concatenate([[0], cut, [S]])).astype(np.int64)
        B = len(self.blocks) - 1
        P = int(np.diff(self.offsets).max())
        band = np.zeros((2, B, P, self.q + 1, 3, 3))
        t3 = np.zeros((2, B, 3, 3))
        self._work = Work(band[0], band[1], np.zeros((B, 2, 3 * P)), t3[0], t3[1], np.zeros((B, 3, 3, 3, 3)))
        self._out = Output(np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3)), np.full(B, -1, dtype=np.int64))
        self.fext = np.zeros((n, 3)) if self.others else _EMPTY_V
        self._box = kern.image_box(system.box)

    @property
    def f(self) -> np.ndarray:
        """(n, 3) the forces of the last step's pass, at its start state (every term's)."""
        return self._out.f

    @property
    def strands(self) -> int:
        """Number of strands S."""
        return len(self.offsets) - 1

    def strand_name(self, s: int) -> str:
        return _describe(self.offsets, s)

    # -- the other terms' blocks ------------------------------------------------------
    def _layout_extra(self, parts) -> None:
        """Sort the entries of the other terms' blocks by strand: where each block of each element goes."""
        self._extra_parts = [(t, key, e, pair) for t, key, e, _, pair in parts]  # what the layout was made for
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
        self._extra = BlockArgs(rows[order], cols[order], kinds[order], np.zeros((len(order), 3, 3)), starts)

    def _same_parts(self, parts) -> bool:
        """Whether ``parts`` are the blocks the layout was made for: the same terms, keys and elements."""
        kept = self._extra_parts
        return len(parts) == len(kept) and all(
            t is t0 and key == k0 and pair == p0 and e.shape == e0.shape and (e is e0 or np.array_equal(e, e0))
            for (t, key, e, _, pair), (t0, k0, e0, p0) in zip(parts, kept, strict=True)
        )

    def _gather_extra(self, x, v) -> None:
        """The other terms' blocks at (x, v) into their places, checked for symmetry and strand locality."""
        parts = _user_parts(self.with_jacobians, x, v, self.definite)
        if not self._same_parts(parts):
            for t, _, e, _, _ in parts:
                lo, hi = _bounds(e)
                problem = _first_crossing(t.label, e, (lo, hi), self.offsets)
                if problem:
                    raise NotStrandShaped(problem, user_term=type(t) not in SHIPPED_TERMS)
                if int((hi - lo).max(initial=0)) > self.q:
                    raise NotStrandShaped(f"{t.label}'s elements now span more particles than when the plan was made")
            self._layout_extra(parts)
        out = self._extra.blocks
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
                    user_term=type(t) not in SHIPPED_TERMS,
                )

    # -- the step ----------------------------------------------------------------------
    def _arguments(self, system, records) -> tuple[PairArgs, BendArgs, ColliderArgs, FieldArgs]:
        """The native records of this step as the kernel's records (families gathered in strand order)."""
        pairs, bends = records[RadialPairs], records[BendTriples]
        if not (_fits(self._pairs, pairs) and _fits(self._bends, bends)):
            self._layout(system, records)  # the terms' elements changed: lay the strands out afresh
        if self._pairs is not None:
            k, l, p0, p1, kd = self._pairs.arrays([(r.k, r.l, r.p0, r.p1, r.damping) for _, r in pairs])
            P = PairArgs(k, l, self._pairs.kinds, p0, p1, kd, self._pairs.starts)
        else:
            P = PairArgs(_EMPTY_I, _EMPTY_I, _EMPTY_I, _EMPTY_F, _EMPTY_F, _EMPTY_F, self._no_elements)
        if self._bends is not None:
            per_term = [(r.i0, r.i1, r.i2, r.stiffness, r.cos0, r.sin0) for _, r in bends]
            Bd = BendArgs(*self._bends.arrays(per_term), self._bends.starts)
        else:
            Bd = BendArgs(_EMPTY_I, _EMPTY_I, _EMPTY_I, _EMPTY_F, _EMPTY_F, _EMPTY_F, self._no_elements)
        spheres = [r for _, r in records[SphereContact]]
        planes = [r for _, r in records[PlaneContact]]
        C = ColliderArgs(
            np.array([r.center for r in spheres], dtype=float).reshape(-1, 3),
            np.array([r.velocity for r in spheres], dtype=float).reshape(-1, 3),
            np.array([r.radius for r in spheres], dtype=float),
            np.array([r.stiffness for r in spheres], dtype=float),
            np.array([r.damping for r in spheres], dtype=float),
            np.array([r.point for r in planes], dtype=float).reshape(-1, 3),
            np.array([r.normal for r in planes], dtype=float).reshape(-1, 3),
            np.array([r.stiffness for r in planes], dtype=float),
            np.array([r.damping for r in planes], dtype=float),
        )
        F = FieldArgs(
            _summed([r.coefficient for _, r in records[ParticleDrag]], _EMPTY_F),
            _summed([r.force for _, r in records[ParticleForces]], _EMPTY_V),
            self.fext,
        )
        return P, Bd, C, F

    def step(self, system, h: float, dvp: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray] | int:
        """(x1, v1) of one linearised backward Euler step, or the first strand whose matrix is not definite.

        ``dvp`` (n, 3): the prescribed Δv of the driven particles (zero elsewhere), or None.
        The arrays are the plan's buffers, overwritten by the next step.
        """
        x, v = system.x, system.v
        P, Bd, C, F = self._arguments(system, self._records(x))
        if self.others:
            self.fext.fill(0.0)
            for t in self.others:
                t.add_forces(x, v, self.fext)
            if self.with_jacobians:
                self._gather_extra(x, v)
        state = StrandState(x, v, v.reshape(-1), system.masses, system.fixed, _EMPTY_V if dvp is None else dvp,
                            self._box, self.offsets, self.blocks)  # fmt: skip
        strand_step(float(h), self.definite, self.q, *(_frozen(r) for r in (state, P, Bd, C, F, self._extra)),
                    self._work, self._out)  # fmt: skip
        failed = self._out.failed[self._out.failed >= 0]
        if len(failed):
            return int(failed.min())
        return self._out.x1, self._out.v1


def _fits(family: _Family | None, records: list) -> bool:
    """Whether a family (None: absent) was laid out for these (term, record) pairs."""
    if family is None:
        return not records
    return family.same_layout([r for _, r in records])


def _summed(arrays: list[np.ndarray], empty: np.ndarray) -> np.ndarray:
    """The one array, the sum of several, or ``empty``."""
    if not arrays:
        return empty
    return arrays[0] if len(arrays) == 1 else np.sum(arrays, axis=0)


def _user_parts(terms, x, v, definite: bool) -> list[tuple]:
    """Every block contribution of ``terms`` at (x, v), as (term, key, elements, blocks, pair), term by term."""
    out = []
    for t in terms:
        jac = JacobianAccumulator(x.shape[0])
        t.add_jacobians(x, v, jac, definite)
        out += [(t, *part) for part in jac.parts()]
    return out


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
def strand_step(h, definite, q, state, pairs, bends, colliders, fields, extra, work, out):
    """One linearised backward Euler step of every strand (see the module docstring).

    For strand s, particles a0 … a0 + P − 1 and N = 3P unknowns::

        f = Σ_terms f_e,   K = Σ ∂f_e/∂x,   D = Σ ∂f_e/∂v         (element kernels, into the band)
        A = M − h D − h² K,   b = h (f + h K v0)
        fixed and driven unknowns d: b −= A[:, d] Δv_d, then A_dd = I, b_d = Δv_d, A's row and column d cleared
        A Δv = b (band Cholesky),   v1 = v0 + Δv,   x1 = x0 + h v1

    The arguments are the records of this module (:class:`StrandState`, :class:`PairArgs`,
    :class:`BendArgs`, :class:`ColliderArgs`, :class:`FieldArgs`, :class:`BlockArgs`, :class:`Work`,
    :class:`Output`). ``state.dvp`` (n, 3) holds the prescribed Δv of driven particles (zero for fixed
    ones), or is empty (0, 3) when nothing is driven. ``state.box`` is the kernels' periodic box
    (``_kernels.image_box``): pairs and bends measure minimum images in it.

    ``out.failed[block]`` receives the first strand of the block whose A is not
    positive definite (its x1, v1 are then not written), or −1.
    """
    blocks = state.blocks
    failed = out.failed
    # The compiled body is _strand's, so the parallel analysis sees a small loop.
    for blk in prange(blocks.shape[0] - 1):
        failed[blk] = -1
        for s in range(blocks[blk], blocks[blk + 1]):
            ok = _strand(s, blk, h, definite, q, state, pairs, bends, colliders, fields, extra, work, out)
            if not ok and failed[blk] < 0:
                failed[blk] = s


@njit(cache=True, fastmath=kern.CONTRACT)
def _strand(s, blk, h, definite, q, state, pairs, bends, colliders, fields, extra, work, out):
    """Strand s, on the work arrays of thread block ``blk``: False if its matrix is not positive definite."""
    x, v, vflat, m, fixed, dvp, box, offsets = state.x, state.v, state.vflat, state.masses, state.fixed, state.dvp, \
        state.box, state.offsets  # fmt: skip
    f, x1, v1 = out.f, out.x1, out.v1
    tK, tD, t9 = work.tK, work.tD, work.t9
    drag, weights, fext = fields.drag, fields.force, fields.other
    K = work.K[blk]
    D = work.D[blk]
    Kf = K.reshape(K.size)  # the same, flat: block row p is Kf[p·9(q + 1) : (p + 1)·9(q + 1)]
    Df = D.reshape(D.size)
    y = work.rhs[blk, 0]
    inv = work.rhs[blk, 1]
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
            f[i, r] = fr
        if drag.shape[0] > 0:
            F = kern.drag_at(drag[i], v, i)
            for r in range(3):
                f[i, r] += F[r]
                D[li, q, r, r] -= drag[i]
    # radial pairs: springs (note §5) and power laws (note §4)
    pkind, pp0, pp1, pkd = pairs.profile, pairs.p0, pairs.p1, pairs.damping
    for e in range(pairs.start[s], pairs.start[s + 1]):
        i, j = pairs.k[e], pairs.l[e]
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
    bi0, bi1, bi2, bk, bcos0, bsin0 = bends.i0, bends.i1, bends.i2, bends.stiffness, bends.cos0, bends.sin0
    for e in range(bends.start[s], bends.start[s + 1]):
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
    centers, vc, radii, sks, skd = colliders.centers, colliders.velocities, colliders.radii, colliders.sphere_ks, \
        colliders.sphere_kd  # fmt: skip
    for c in range(radii.shape[0]):
        for i in range(a0, a0 + P):
            if kern.contact_free(x, i, centers, c, radii[c]):
                continue  # outside: no force and zero blocks (the CONTACT profile)
            frame = kern.axial_frame(x, v, i, centers, vc, c, kern.OPEN_SPACE)  # a collider: no images
            F0, F1, F2 = kern.axial_force_at(frame, kern.CONTACT, sks[c], radii[c], skd[c])
            f[i, 0] -= F0
            f[i, 1] -= F1
            f[i, 2] -= F2
            kern.axial_blocks_at(frame, kern.CONTACT, sks[c], radii[c], skd[c], definite, tK, tD, blk)
            add_block(K, q, i - a0, i - a0, tK[blk], 1.0)
            add_block(D, q, i - a0, i - a0, tD[blk], 1.0)
    # planes
    qpoints, qnormals, qks, qkd = colliders.points, colliders.normals, colliders.plane_ks, colliders.plane_kd
    for c in range(qks.shape[0]):
        for i in range(a0, a0 + P):
            lam, _ = kern.plane_penalty(x, v, i, qpoints[c], qnormals[c], qks[c], qkd[c])
            for r in range(3):
                f[i, r] -= lam * qnormals[c, r]
            kern.plane_element_blocks(x, v, i, qpoints[c], qnormals[c], qks[c], qkd[c], tK, tD, blk)
            add_block(K, q, i - a0, i - a0, tK[blk], 1.0)
            add_block(D, q, i - a0, i - a0, tD[blk], 1.0)
    # the user's blocks, sorted by strand
    for e in range(extra.start[s], extra.start[s + 1]):
        L = K if extra.kind[e] == 0 else D
        add_block(L, q, extra.rows[e] - a0, extra.cols[e] - a0, extra.blocks[e], 1.0)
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
