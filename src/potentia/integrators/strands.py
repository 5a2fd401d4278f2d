"""The strand solver: implicit Euler for systems that fall apart into independent chains.

Hair strands, ropes and chains number their particles along themselves, and
every element (a stretch spring, a bend triple, a collider acting on one
particle) joins particles of one strand. The implicit system
(M − h D − h² K) Δv = h (f0 + h K v0) of :class:`~.implicit.ImplicitEuler`
is then block diagonal, one block per strand, and each block is a band of
3x3 particle blocks, of half-bandwidth q particles for elements that span q
particles (q = 2 with bend triples, 3 with the twist quadruples of ``ElasticRod``; ``_band.py``). This module solves it
in groups of ``_band.LANES`` strands side by side, one strand per lane of the
work arrays (structure of arrays):

* strands are sorted by length and cut into groups of ``LANES``
  (:func:`strand_groups`); a group's bands have the length of its longest
  strand, and the rows past a shorter strand hold A = I, b = 0;
* each strand's terms' elements are evaluated as each term describes them
  through :meth:`~potentia.Term.elements` (the records of
  :mod:`potentia.terms.elements`: radial pairs, bend triples, sphere and plane
  contacts, drag, constant forces, twist quadruples), with the element kernels the general path
  uses (``terms/_kernels.py``: ``axial_frame``, ``axial_force_at``,
  ``axial_blocks_at``, ``bend_frame``, ``bend_forces_at``, ``bend_blocks*_at``,
  ``plane_penalty``, ``plane_element_blocks``, ``drag_at``), each element's
  geometry computed once for its forces and its blocks, and added straight
  into the strand's lane of the band (``_band.add_block``), with the right-hand side;
* in a *uniform* group, whose strands have one length and their springs, bends
  and twists at the same places (:func:`uniform_groups`: every generated
  groom), those elements are evaluated on every lane at once instead, in
  vector instructions, through the same kernels' pure pieces
  (:mod:`potentia.integrators._strand_lanes`);
* the bands of the whole group are factored (``_band.cholesky``) and solved
  on every lane at once, still in cache;
* groups are cut into one block per thread, with no element shared between
  blocks, so the threads never write the same particle, and a strand's
  arithmetic is the same whichever group, lane or thread takes it: the same
  bits on every run and on any number of threads.

No sparse matrix is formed, and a step allocates nothing proportional to the
scene: the bands of one group per thread are kept between steps. The plan asks
every term for its elements on every step, so a parameter changed between
steps (a plane's stiffness) is seen at once, as on the general path; the
arrays are the terms' own where one term holds a family's elements in strand
order (every generator), and copies gathered in strand order otherwise. Index
arrays that change make the plan lay the strands out afresh.

A term without elements (``elements()`` returns None, as for a
:class:`~potentia.Term` of the user's own that does not describe itself) keeps
working: its forces are added by its own ``add_forces`` before the pass, and
its Jacobian blocks, from its ``add_jacobians``, are sorted by strand once per
pattern and added into the band in the pass.

This module makes the plan: the strands, the families of elements in strand
order, the layout of the other terms' blocks and the work arrays. The compiled
pass it calls, and the records it passes (:class:`~._strand_pass.StrandState`,
``PairArgs``, ``BendArgs``, ``ColliderArgs``, ``FieldArgs``, ``BlockArgs``,
``Work``, ``Output``), are in :mod:`potentia.integrators._strand_pass`.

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

from ..assembly import JacobianAccumulator
from ..terms import SHIPPED_TERMS
from ..terms import _kernels as kern
from ..terms.base import Term
from ..terms.elements import (
    BendTriples,
    ParticleDrag,
    ParticleForces,
    PlaneContact,
    RadialPairs,
    SphereContact,
    TwistQuads,
)
from ._band import LANES
from ._strand_lanes import same_places
from ._strand_pass import (
    BendArgs,
    BlockArgs,
    ColliderArgs,
    FieldArgs,
    Output,
    PairArgs,
    StrandState,
    TwistArgs,
    element_bounds,
    frozen,
    gather_elements,
    gather_pair,
    strand_step,
    work_arrays,
)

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
    element_bounds(e, lo, hi)
    return lo, hi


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


def strand_groups(offsets: np.ndarray, lanes: int) -> tuple[np.ndarray, np.ndarray]:
    """(order (S,), groups (G + 1,)): the strands by length (stably), cut into groups of ``lanes`` (the last fewer).

    Group g holds the strands order[groups[g]] … order[groups[g + 1] − 1], which the pass solves side by side,
    one per lane, each padded to the group's longest (the last of the group, by the sort); strands of equal length
    keep their order. Sorted by length, a group's strands are of one length except where lengths change.
    """
    lengths = np.diff(offsets)
    order = np.argsort(lengths, kind="stable").astype(np.int64)
    return order, np.append(np.arange(0, len(order), lanes), len(order)).astype(np.int64)


def uniform_groups(offsets: np.ndarray, order: np.ndarray, groups: np.ndarray, families: list) -> np.ndarray:
    """(G,) bool: whether each group's strands have one length and elements at the same places along each.

    ``families`` holds, for the springs, bends and twists, (starts (S + 1,), index arrays in strand order, kinds
    (the pairs' profiles, or None)). A group is uniform when every strand of it has its first's length, as
    many elements of each family, each joining the same particles counted from the strand's first, and
    every pair a spring (``_kernels.SPRING``): the pass then runs those elements on every lane at once
    (:mod:`._strand_lanes`). Compiled, in place: no array the size of the elements is made.
    """
    lengths = np.diff(offsets)[order]
    lead = np.repeat(lengths[groups[:-1]], np.diff(groups))  # each place's group's first strand's length
    ok = np.logical_and.reduceat(lengths == lead, groups[:-1]) if len(groups) > 1 else np.zeros(0, dtype=bool)
    for starts, indices, kinds in families:
        for idx in indices:
            same_places(offsets, order, groups, starts, idx, ok)
        if kinds is not None and np.any(kinds != kern.SPRING):
            strands = np.searchsorted(starts, np.flatnonzero(kinds != kern.SPRING), side="right") - 1
            place = np.empty(len(order), dtype=np.int64)
            place[order] = np.arange(len(order))
            ok[np.searchsorted(groups, place[strands], side="right") - 1] = False
    return ok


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
NATIVE = (RadialPairs, BendTriples, TwistQuads, SphereContact, PlaneContact, ParticleDrag, ParticleForces)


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
        #: each pair's profile, in strand order, laid out once (None for a family without profiles: bends)
        self.kinds = None
        if isinstance(records[0], RadialPairs):
            self.kinds = self.arrays([(np.full(len(r.k), r.profile, dtype=np.int64),) for r in records])[0]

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
    if isinstance(record, RadialPairs):
        return record.k, record.l
    if isinstance(record, TwistQuads):
        return record.i0, record.i1, record.i2, record.i3
    return record.i0, record.i1, record.i2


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
        pairs, bends, twists = records[RadialPairs], records[BendTriples], records[TwistQuads]
        if not definite:
            damped = [t for t, r in pairs if np.any(r.damping)] + [t for t, r in records[SphereContact] if r.damping]
            if damped:
                raise NotStrandShaped(
                    f"{damped[0].label} has damping, whose exact Jacobian (definite=False) is not symmetric; the "
                    "strand solver needs a symmetric matrix: use definite=True"
                )
        # the other terms' blocks, evaluated once here to learn their elements
        extra = _user_parts(self.with_jacobians, system.x, system.v, definite)
        labelled = [(t, r.particles()) for t, r in pairs + bends + twists] + [(t, e) for t, _, e, _, _ in extra]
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
        # families, in strand order (``bounds`` holds the pairs' first, then the bends', then the twists')
        lows = [lo for lo, _ in bounds]
        self._no_elements = np.zeros(S + 1, dtype=np.int64)  # the starts of an absent family
        cuts = np.cumsum([0, len(pairs), len(bends), len(twists)])
        self._pairs, self._bends, self._twists = (
            _Family(self.offsets, [r for _, r in family], lows[a:b]) if family else None
            for family, a, b in zip((pairs, bends, twists), cuts[:-1], cuts[1:], strict=True)
        )
        # the other terms' blocks, by strand
        self._extra_parts = None
        self._extra = BlockArgs(_EMPTY_I, _EMPTY_I, _EMPTY_I, np.zeros((0, 3, 3)), self._no_elements)
        if extra:
            self._layout_extra(extra)
        # groups of LANES strands, by length, one per lane; blocks of groups per thread, balanced by padded size
        P = int(np.diff(self.offsets).max())
        self.order, self.groups = strand_groups(self.offsets, LANES)
        G = len(self.groups) - 1
        padded = np.diff(self.offsets)[self.order][self.groups[1:] - 1]  # each group's longest strand: its P
        upto = np.concatenate([[0], np.cumsum(padded)])  # the padded rows of the groups before each
        B = max(1, min(numba.config.NUMBA_NUM_THREADS, G))
        cut = np.searchsorted(upto, upto[-1] * np.arange(1, B) / B, side="left")
        self.blocks = np.unique(np.concatenate([[0], cut, [G]])).astype(np.int64)
        B = len(self.blocks) - 1
        self.uniform = np.zeros(G, dtype=bool)
        if definite and system.box is None:  # the lanes take the definite blocks, with no minimum image
            chain = [(family.starts, family.arrays([_indices(r) for _, r in records[kind]]), family.kinds)
                     for family, kind in ((self._pairs, RadialPairs), (self._bends, BendTriples),
                                          (self._twists, TwistQuads)) if family is not None]  # fmt: skip
            self.uniform = uniform_groups(self.offsets, self.order, self.groups, chain)
        self._work = work_arrays(B, P, self.q)
        self._out = Output(np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3)), np.full(B, -1, dtype=np.int64))
        self.fext = np.zeros((n, 3)) if self.others else _EMPTY_V
        self._box = kern.image_box(system.box)
        self._colliders: ColliderArgs | None = None  # buffers of the colliders' values, filled every step
        self._vflat: np.ndarray | None = None
        self._frozen_records: dict[type, tuple] = {}  # each record kind's last (record, read-only record)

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
                asym = gather_pair(blocks, slots, out)
            else:
                asym = gather_elements(blocks.reshape(e.shape[0], e.shape[1], e.shape[1], 3, 3), slots, out)
            if asym > SYMMETRY_TOLERANCE:
                raise NotStrandShaped(
                    f"the Jacobian blocks of {t.label} are not symmetric (relative asymmetry {asym:.1e}); the "
                    "strand solver needs a symmetric matrix",
                    user_term=type(t) not in SHIPPED_TERMS,
                )

    # -- the step ----------------------------------------------------------------------
    def _arguments(self, system, records) -> tuple[PairArgs, BendArgs, TwistArgs, ColliderArgs, FieldArgs]:
        """The native records of this step as the kernel's records (families gathered in strand order)."""
        pairs, bends, twists = records[RadialPairs], records[BendTriples], records[TwistQuads]
        if not (_fits(self._pairs, pairs) and _fits(self._bends, bends) and _fits(self._twists, twists)):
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
        if self._twists is not None:
            per_term = [(r.i0, r.i1, r.i2, r.i3, r.stiffness, r.cos0, r.sin0) for _, r in twists]
            Tw = TwistArgs(*self._twists.arrays(per_term), self._twists.starts)
        else:
            Tw = TwistArgs(_EMPTY_I, _EMPTY_I, _EMPTY_I, _EMPTY_I, _EMPTY_F, _EMPTY_F, _EMPTY_F, self._no_elements)
        spheres = [r for _, r in records[SphereContact]]
        planes = [r for _, r in records[PlaneContact]]
        C = self._colliders
        if C is None or len(C.radii) != len(spheres) or len(C.plane_ks) != len(planes):
            c, p = len(spheres), len(planes)
            C = self._colliders = ColliderArgs(np.zeros((c, 3)), np.zeros((c, 3)), np.zeros(c), np.zeros(c),
                                               np.zeros(c), np.zeros((p, 3)), np.zeros((p, 3)), np.zeros(p),
                                               np.zeros(p))  # fmt: skip
        for k, r in enumerate(spheres):  # the records' values of this step, into buffers kept between steps
            C.centers[k], C.velocities[k] = r.center, r.velocity
            C.radii[k], C.sphere_ks[k], C.sphere_kd[k] = r.radius, r.stiffness, r.damping
        for k, r in enumerate(planes):
            C.points[k], C.normals[k], C.plane_ks[k], C.plane_kd[k] = r.point, r.normal, r.stiffness, r.damping
        F = FieldArgs(
            _summed([r.coefficient for _, r in records[ParticleDrag]], _EMPTY_F),
            _summed([r.force for _, r in records[ParticleForces]], _EMPTY_V),
            self.fext,
        )
        return P, Bd, Tw, C, F

    def _frozen(self, record):
        """:func:`frozen` of a record, reused while the record holds the same arrays as the last step's."""
        kept = self._frozen_records.get(type(record))
        if kept is not None and all(a is b for a, b in zip(kept[0], record, strict=True)):
            return kept[1]
        out = frozen(record)
        self._frozen_records[type(record)] = (record, out)
        return out

    def step(
        self, system, h: float, dvp: np.ndarray | None = None, *, at=None, extra_force: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray] | int:
        """(x1, v1) of one linearised backward Euler step, or the first strand whose matrix is not definite.

        ``dvp`` (n, 3): the prescribed Δv of the driven particles (zero elsewhere), or None.
        The arrays are the plan's buffers, overwritten by the next step.

        A Newton correction (:mod:`potentia.integrators.newton`) passes ``at`` = (x, v), the state
        to evaluate at instead of the system's, and ``extra_force`` (n, 3): the pass then solves
        A δ = h (f(x, v) + extra_force) with no h K v term, returns v + δ as v1, and :attr:`f`
        holds f(x, v) + extra_force.
        """
        x, v = (system.x, system.v) if at is None else at
        P, Bd, Tw, C, F = self._arguments(system, self._records(x))
        if self.others:
            self.fext.fill(0.0)
            for t in self.others:
                t.add_forces(x, v, self.fext)
            if self.with_jacobians:
                self._gather_extra(x, v)
        if extra_force is not None:
            if self.others:
                self.fext += extra_force
            else:
                F = F._replace(other=np.ascontiguousarray(extra_force, dtype=np.float64))
            vflat = np.zeros(3 * system.n)  # no h K v in the right-hand side
        else:
            if self._vflat is None or self._vflat.base is not v:
                self._vflat = v.reshape(-1)  # a view of the same buffer, made once
            vflat = self._vflat
        state = StrandState(x, v, vflat, system.masses, system.fixed, _EMPTY_V if dvp is None else dvp,
                            self._box, self.offsets, self.order, self.groups, self.uniform, self.blocks)  # fmt: skip
        strand_step(float(h), self.definite, self.q, *(self._frozen(r) for r in (state, P, Bd, Tw, C, F, self._extra)),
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
