"""The compiled pass of the strand solver (:mod:`potentia.integrators.strands`): one step of every strand.

The pass takes its arguments as the records below, one per concern (NamedTuples
of arrays reach Numba as typed tuples). It takes the strands in groups of
``_band.LANES``, sorted by length, one strand per lane of the bands (structure
of arrays), one thread block of groups at a time. Each strand's elements are
evaluated with the element kernels of :mod:`potentia.terms._kernels` and added
into its lane of the bands (``_band.add_block``), except that in a uniform group
the springs, bends and twists run on every lane at once
(:mod:`._strand_lanes`); forming A and b (``_band.symv``) and factoring and
solving the bands (``_band.cholesky``, ``_band.cholesky_solve``) run on every
lane at once, in vector instructions.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit, prange

from ..terms import _bend_kernels as bend_kernels
from ..terms import _kernels as kern
from ..terms import _twist_kernels as twist_kernels
from ._band import LANES, add_block, cholesky, cholesky_solve, symv
from ._strand_lanes import SCRATCH_ROWS, chain_lanes


# -- the kernel's arguments, grouped: a record per concern (NamedTuples of arrays reach Numba as typed tuples) --
class StrandState(NamedTuple):
    """The state and the layout: x, v (n, 3), the velocities K multiplies in the right-hand side (3n,; v0, or zero),
    masses (n,), fixed (n,), driven Δv (n, 3) or (0, 3), the kernels' box (2, 3), strand offsets (S + 1,), the
    strands in group order (S,), each group's first place in that order (G + 1,; a group holds ``LANES`` strands,
    one per lane, sorted by length, the last group fewer), whether each group is uniform (G,; its springs and bends
    then run on every lane at once, :mod:`._strand_lanes`) and the groups of each thread block (B + 1,)."""

    x: np.ndarray
    v: np.ndarray
    vflat: np.ndarray
    masses: np.ndarray
    fixed: np.ndarray
    dvp: np.ndarray
    box: np.ndarray
    offsets: np.ndarray
    order: np.ndarray
    groups: np.ndarray
    uniform: np.ndarray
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
    """:class:`BendTriples` of every term in strand order, and each strand's first triple (S + 1,).

    The fields are the record's (the pass's typed tuple of them), as :class:`PairArgs`'s are :class:`RadialPairs`'s.
    """

    i0: np.ndarray
    i1: np.ndarray
    i2: np.ndarray
    stiffness: np.ndarray
    cos0: np.ndarray
    sin0: np.ndarray
    start: np.ndarray


class TwistArgs(NamedTuple):
    """:class:`TwistQuads` of every term in strand order, and each strand's first quadruple (S + 1,)."""

    i0: np.ndarray
    i1: np.ndarray
    i2: np.ndarray
    i3: np.ndarray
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
    """Per-thread-block work arrays for a group of ``LANES`` strands of at most P particles, one per lane: the bands
    of K and D (B, P, q + 1, 3, 3, LANES), the right-hand sides, the velocities K multiplies and the pivots'
    reciprocals (B, 3, 3P, LANES), each lane's first bad pivot (B, LANES), the Cholesky's work space
    (B, 9, LANES), element blocks (pairs' tK, tD (B, 3, 3), triples' t9 (B, 3, 3, 3, 3), quadruples'
    t16 (B, 4, 4, 3, 3)), and a uniform group's positions, velocities and forces by lane (B, P, 3, LANES) and
    scratch (B, SCRATCH_ROWS · LANES) and (B, 3 · LANES) (:mod:`._strand_lanes`)."""

    K: np.ndarray
    D: np.ndarray
    rhs: np.ndarray
    first: np.ndarray
    scratch: np.ndarray
    tK: np.ndarray
    tD: np.ndarray
    t9: np.ndarray
    t16: np.ndarray
    X: np.ndarray
    V: np.ndarray
    F: np.ndarray
    S: np.ndarray
    par: np.ndarray


def work_arrays(blocks: int, P: int, q: int) -> Work:
    """The :class:`Work` of ``blocks`` thread blocks, for strands of at most P particles and half-bandwidth q."""
    band = np.zeros((2, blocks, P, q + 1, 3, 3, LANES))
    t3 = np.zeros((2, blocks, 3, 3))
    return Work(band[0], band[1], np.zeros((blocks, 3, 3 * P, LANES)), np.zeros((blocks, LANES), dtype=np.int64),
                np.zeros((blocks, 9, LANES)), t3[0], t3[1], np.zeros((blocks, 3, 3, 3, 3)),
                np.zeros((blocks, 4, 4, 3, 3)), np.zeros((blocks, P, 3, LANES)), np.zeros((blocks, P, 3, LANES)),
                np.zeros((blocks, P, 3, LANES)), np.zeros((blocks, SCRATCH_ROWS * LANES)),
                np.zeros((blocks, 3 * LANES)))  # fmt: skip


class Output(NamedTuple):
    """What the pass writes: forces f, x1, v1 (n, 3), and each thread block's first failed strand (B,)."""

    f: np.ndarray
    x1: np.ndarray
    v1: np.ndarray
    failed: np.ndarray


def frozen(record):
    """The record with read-only views of its arrays: one compiled kernel for any mix of the inputs' flags."""
    fields = []
    for a in record:
        a = np.ascontiguousarray(a)
        if a.flags.writeable:
            a = a.view()
            a.flags.writeable = False
        fields.append(a)
    return type(record)(*fields)


@njit(cache=True)
def element_bounds(e, lo, hi):
    for k in range(e.shape[0]):
        a, b = np.iinfo(np.int64).max, -1
        for i in e[k]:
            if i >= 0:
                a = min(a, i)
                b = max(b, i)
        lo[k], hi[k] = a, b


@njit(cache=True, parallel=True)
def gather_elements(blocks, slots, out):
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
def gather_pair(B, slots, out):
    """The four blocks ±B[e] (PAIR_SIGNS) of each pair into out[slots[e, a, b]]; the largest asymmetry of B.

    Pairs in parallel, as in :func:`gather_elements`.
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
def strand_step(h, definite, q, state, pairs, bends, twists, colliders, fields, extra, work, out):
    """One linearised backward Euler step of every strand (see the module docstring).

    For strand s, particles a0 … a0 + P − 1 and N = 3P unknowns::

        f = Σ_terms f_e,   K = Σ ∂f_e/∂x,   D = Σ ∂f_e/∂v         (element kernels, into the band)
        A = M − h D − h² K,   b = h (f + h K v0)
        fixed and driven unknowns d: b −= A[:, d] Δv_d, then A_dd = I, b_d = Δv_d, A's row and column d cleared
        A Δv = b (band Cholesky),   v1 = v0 + Δv,   x1 = x0 + h v1

    Strands go through it in groups of ``LANES`` (``state.order``, ``state.groups``), one strand per lane of the
    bands (``_band``): the elements lane by lane, the band's arithmetic on every lane at once (:func:`_group`).

    The arguments are the records of this module (:class:`StrandState`, :class:`PairArgs`,
    :class:`BendArgs`, :class:`TwistArgs`, :class:`ColliderArgs`, :class:`FieldArgs`, :class:`BlockArgs`, :class:`Work`,
    :class:`Output`). ``state.dvp`` (n, 3) holds the prescribed Δv of driven particles (zero for fixed
    ones), or is empty (0, 3) when nothing is driven. ``state.box`` is the kernels' periodic box
    (``_kernels.image_box``): pairs and bends measure minimum images in it.

    ``out.failed[block]`` receives the first strand of the block whose A is not
    positive definite (its x1, v1 are then not written), or −1.
    """
    blocks = state.blocks
    failed = out.failed
    # The compiled body is _group's, so the parallel analysis sees a small loop.
    for blk in prange(blocks.shape[0] - 1):
        failed[blk] = -1
        for g in range(blocks[blk], blocks[blk + 1]):
            bad = _group(g, blk, h, definite, q, state, pairs, bends, twists, colliders, fields, extra, work, out)
            if bad >= 0 and (failed[blk] < 0 or bad < failed[blk]):
                failed[blk] = bad


@njit(cache=True, fastmath=kern.CONTRACT, error_model="numpy")
def _group(g, blk, h, definite, q, state, pairs, bends, twists, colliders, fields, extra, work, out):
    """Group g of strands, one per lane, on the work arrays of thread block ``blk``: its first strand whose matrix
    is not positive definite, or −1.

    Each strand's elements add into its lane of the bands (``K[..., j]``, a strided view); forming A and b, and
    the band's factorisation and solves, run on every lane at once. Rows past a lane's strand (it is shorter
    than the group's longest, or the lane has none) hold A = I, b = 0, so that every lane runs the same code.
    """
    x, v, vflat, fixed, dvp, offsets = state.x, state.v, state.vflat, state.fixed, state.dvp, state.offsets
    f, x1, v1 = out.f, out.x1, out.v1
    K, D = work.K[blk], work.D[blk]
    y, u, inv = work.rhs[blk, 0], work.rhs[blk, 1], work.rhs[blk, 2]
    first, sw = work.first[blk], work.scratch[blk]
    g0 = state.groups[g]
    nl = state.groups[g + 1] - g0
    last = state.order[g0 + nl - 1]
    P = offsets[last + 1] - offsets[last]  # the group's longest strand (strands come sorted by length)
    for p in range(P):
        for t in range(q + 1):
            for a in range(3):
                for b in range(3):
                    for j in range(LANES):
                        K[p, t, a, b, j] = 0.0
                        D[p, t, a, b, j] = 0.0
        for r in range(3 * p, 3 * p + 3):
            for j in range(LANES):
                u[r, j] = 0.0
    lanes = state.uniform[g]  # springs, bends and twists on every lane at once
    for j in range(nl):
        s = state.order[g0 + j]
        a0 = offsets[s]
        _elements(s, blk, definite, q, state, pairs, bends, twists, colliders, fields, extra, work, out, K[..., j],
                  D[..., j], not lanes)  # fmt: skip
        for r in range(3 * (offsets[s + 1] - a0)):
            u[r, j] = vflat[3 * a0 + r]
    if lanes:
        F = work.F[blk]
        chain_lanes(g, q, P, state, pairs, bends, twists, K, D, work.X[blk], work.V[blk], F, work.S[blk], work.par[blk],
                    first)  # fmt: skip
        for j in range(nl):
            a0 = offsets[state.order[g0 + j]]
            for p in range(P):
                for r in range(3):
                    f[a0 + p, r] += F[p, r, j]
    # b = h (f + h K v0), A = M − h D − h² K, on every lane
    symv(K, q, P, u, y)
    for p in range(P):
        for t in range(q + 1):
            for a in range(3):
                for b in range(3):
                    for j in range(LANES):
                        K[p, t, a, b, j] = -h * h * K[p, t, a, b, j] - h * D[p, t, a, b, j]
    for j in range(LANES):
        Pj = 0
        if j < nl:
            s = state.order[g0 + j]
            Pj = offsets[s + 1] - offsets[s]
            _constrain(s, h, q, Pj, state, f, K[..., j], y[:, j])
        for p in range(Pj, P):  # past the strand (or a lane without one, which the lanes filled): A = I, b = 0
            for t in range(q + 1):
                for a in range(3):
                    for b in range(3):
                        K[p, t, a, b, j] = 1.0 if t == q and a == b else 0.0
            for a in range(3):
                y[3 * p + a, j] = 0.0
    cholesky(K, q, P, inv, sw, first)
    cholesky_solve(K, q, P, inv, y)
    bad = -1
    for j in range(nl):
        s = state.order[g0 + j]
        if first[j] >= 0:
            bad = s if bad < 0 or s < bad else bad
            continue
        a0 = offsets[s]
        for li in range(offsets[s + 1] - a0):
            i = a0 + li
            for r in range(3):
                dv = (dvp[i, r] if dvp.shape[0] > 0 else 0.0) if fixed[i] else y[3 * li + r, j]
                v1[i, r] = v[i, r] + dv
                x1[i, r] = x[i, r] + h * v1[i, r]
    return bad


@njit(cache=True, fastmath=kern.CONTRACT)
def _constrain(s, h, q, P, state, f, K, y):
    """Strand s's right-hand side b = h (f + h y) (y = K v0 on entry), A += M, and its fixed and driven unknowns.

    ``K`` and ``y`` are the strand's lane of the band (A − M on entry) and of the right-hand side.
    """
    m, fixed, dvp, a0 = state.masses, state.fixed, state.dvp, state.offsets[s]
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


@njit(cache=True, fastmath=kern.CONTRACT)
def _elements(s, blk, definite, q, state, pairs, bends, twists, colliders, fields, extra, work, out, K, D, chain):
    """Strand s's forces into out.f, and its blocks of K and D into its lanes ``K``, ``D`` of the bands (zero on
    entry); its radial pairs, bend triples and twist quadruples only if ``chain`` (else
    :func:`._strand_lanes.chain_lanes` takes them)."""
    x, v, offsets, box = state.x, state.v, state.offsets, state.box
    f = out.f
    tK, tD, t9, t16 = work.tK, work.tD, work.t9, work.t16
    drag, weights, fext = fields.drag, fields.force, fields.other
    a0 = offsets[s]
    P = offsets[s + 1] - a0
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
    if chain:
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
                if pkd[e] == 0.0:
                    break  # no damping: ∂f/∂v is zero
        # bend triples (note §6)
        bi0, bi1, bi2, bk, bcos0, bsin0 = bends.i0, bends.i1, bends.i2, bends.stiffness, bends.cos0, bends.sin0
        for e in range(bends.start[s], bends.start[s + 1]):
            frame = bend_kernels.bend_frame(x, bi0[e], bi1[e], bi2[e], box)
            bend_kernels.bend_forces_at(frame, bi0[e], bi1[e], bi2[e], bk[e], bcos0[e], bsin0[e], f)
            if definite:
                bend_kernels.bend_blocks_gauss_newton_at(frame, bk[e], bcos0[e], bsin0[e], t9, blk)
            else:
                bend_kernels.bend_blocks_at(frame, bk[e], bcos0[e], bsin0[e], t9, blk)
            tri = (bi0[e] - a0, bi1[e] - a0, bi2[e] - a0)
            for al in range(3):
                for be in range(3):
                    add_block(K, q, tri[al], tri[be], t9[blk, al, be], 1.0)
        # twist quadruples (ElasticRod)
        ti0, ti1, ti2, ti3, tks, tcos0, tsin0 = twists.i0, twists.i1, twists.i2, twists.i3, twists.stiffness, \
            twists.cos0, twists.sin0  # fmt: skip
        for e in range(twists.start[s], twists.start[s + 1]):
            frame = twist_kernels.twist_frame(x, ti0[e], ti1[e], ti2[e], ti3[e], box)
            if frame[0] == 0.0 or tks[e] == 0.0:
                continue  # no force, zero blocks
            quad = (ti0[e] - a0, ti1[e] - a0, ti2[e] - a0, ti3[e] - a0)
            if definite:  # the gradient once, for the forces and the Gauss–Newton blocks on and below the diagonal
                gradient = twist_kernels.twist_gradient(frame, tcos0[e], tsin0[e])
                twist_kernels.twist_forces_from(gradient, ti0[e], ti1[e], ti2[e], ti3[e], tks[e], f)
                for al in range(4):
                    for be in range(al + 1):
                        twist_kernels.twist_gauss_newton_block(gradient, tks[e], al, be, tK[blk])
                        add_block(K, q, quad[al], quad[be], tK[blk], 1.0)
                continue
            twist_kernels.twist_forces_at(frame, ti0[e], ti1[e], ti2[e], ti3[e], tks[e], tcos0[e], tsin0[e], f)
            twist_kernels.twist_blocks_at(frame, tks[e], tcos0[e], tsin0[e], definite, t16, blk)
            for al in range(4):
                for be in range(al + 1):
                    add_block(K, q, quad[al], quad[be], t16[blk, al, be], 1.0)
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
