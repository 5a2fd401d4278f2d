"""The strand solver's springs, bends and twists on every lane at once: structure of arrays, in vector instructions.

A group of ``LANES`` strands (:mod:`potentia.integrators._strand_pass`) whose radial springs, bend
triples and twist quadruples join the same places along each strand, as in every generated groom, is *uniform*
(:func:`potentia.integrators.strands.uniform_groups` finds such groups once, when the plan is made). For
a uniform group the pass gathers positions and velocities lane by lane (structure of arrays)::

    X[p, r, j] = x[a0_j + p, r],   V[p, r, j] = v[a0_j + p, r]      (strand of lane j starting at a0_j)

and evaluates each element on all ``LANES`` strands in one loop over j, with no branch and unit stride, so
that the compiler turns it into vector instructions. The formulas are the element kernels' own:
``_kernels.axial_frame_of``, ``axial_force_at``, ``axial_block_coefficients`` and ``axial_block_entry`` for
the springs (note §5), ``_bend_kernels.bend_frame_of``, ``bend_force_components``,
``bend_gauss_newton_factors`` and ``bend_gauss_newton_entry`` for the bends (note §6, Gauss–Newton blocks:
the strand solver's ``definite`` Jacobians), ``_twist_kernels.twist_frame_of``, ``twist_gradient``,
``twist_force_weight`` and ``twist_gauss_newton_entry`` for the twists (``ElasticRod``). Only where the
results go differs from the per-strand pass (``_strand_pass._elements``): each element's lanes land in a
scratch ``S`` (rows × lanes), and from there, block by block, into the lanes of the bands and of the forces
F[p, r, j], the same placement as ``_band.add_block``'s (a block above the diagonal is its partner's
transpose, not stored).

Two rules keep the loops vector code (LLVM's loop vectoriser, through Numba): every array a lane loop
indexes is a view whose index along the lanes comes straight from ``range`` (no negative-index wrapping),
and a loop stores into one array only.
"""

from __future__ import annotations

from numba import njit

from ..terms import _bend_kernels as bend_kernels
from ..terms import _kernels as kern
from ..terms import _twist_kernels as twist_kernels
from ._band import LANES

#: Rows of the scratch S (flat, row m of lane j at m · LANES + j: stores at constant distances, which the
#: vectoriser can see apart): the spring's force (3) and blocks of K and D (9 + 9), the bend's forces f0, f2
#: (3 + 3) and its Gauss–Newton factors (21), or the twist's forces (12), stiffness and gradients (1 + 12). The
#: parameters by lane come in a scratch of their own (3 rows).
SCRATCH_ROWS = 30
_K = 3
_D = 12
_FACTORS = 6
_W = LANES


@njit(cache=True, fastmath=kern.CONTRACT, error_model="numpy")
def chain_lanes(g, q, P, state, pairs, bends, twists, K, D, X, V, F, S, par, first):
    """The springs, bends and twists of uniform group g, on every lane: forces into F (P, 3, LANES), blocks into
    K, D.

    ``K``, ``D`` (P, q + 1, 3, 3, LANES) are the group's bands (``_band``), X, V, F (P, 3, LANES) work arrays
    (F is cleared here), S (SCRATCH_ROWS · LANES,) and ``par`` (3 · LANES,) scratch, ``first`` (LANES,) int work
    space. Lanes past the group's strands repeat its last strand; their results are not used.
    """
    order, offsets, x, v = state.order, state.offsets, state.x, state.v
    g0 = state.groups[g]
    nl = state.groups[g + 1] - g0
    for j in range(_W):
        a0 = offsets[order[g0 + min(j, nl - 1)]]
        for p in range(P):
            for r in range(3):
                X[p, r, j] = x[a0 + p, r]
                V[p, r, j] = v[a0 + p, r]
                F[p, r, j] = 0.0
    s0 = order[g0]
    a00 = offsets[s0]
    # radial springs (note §5): lane 0's places, every lane's parameters
    _lane_starts(first, pairs.start, order, g0, nl)
    for e in range(pairs.start[s0 + 1] - pairs.start[s0]):
        k = pairs.k[pairs.start[s0] + e] - a00
        l = pairs.l[pairs.start[s0] + e] - a00
        _gather(par, first, e, pairs.p0, pairs.p1, pairs.damping)
        _spring(X[k], X[l], V[k], V[l], par, S)
        _add_rows(F[k], S[: 3 * _W], -1.0)  # f_k = −F, f_l = +F
        _add_rows(F[l], S[: 3 * _W], 1.0)
        for L, row in ((K, _K), (D, _D)):  # the pair's blocks ±B (PAIR_SIGNS), where add_block puts them
            B = S[row * _W : (row + 9) * _W]
            _add_block(L, q, k, k, B, 1.0)
            _add_block(L, q, l, l, B, 1.0)
            _add_block(L, q, k, l, B, -1.0)
            _add_block(L, q, l, k, B, -1.0)
    # bend triples (note §6), Gauss–Newton blocks
    _lane_starts(first, bends.start, order, g0, nl)
    sa, sb = bend_kernels.BEND_SA, bend_kernels.BEND_SB
    for e in range(bends.start[s0 + 1] - bends.start[s0]):
        i0 = bends.i0[bends.start[s0] + e] - a00
        i1 = bends.i1[bends.start[s0] + e] - a00
        i2 = bends.i2[bends.start[s0] + e] - a00
        _gather(par, first, e, bends.stiffness, bends.cos0, bends.sin0)
        _bend(X[i0], X[i1], X[i2], par, S)
        _add_rows(F[i0], S[: 3 * _W], 1.0)  # f0, f2, and f1 = −f0 − f2
        _add_rows(F[i2], S[3 * _W : 6 * _W], 1.0)
        _add_rows(F[i1], S[: 3 * _W], -1.0)
        _add_rows(F[i1], S[3 * _W : 6 * _W], -1.0)
        tri = (i0, i1, i2)
        for al in range(3):
            for be in range(3):
                r, c = tri[al], tri[be]
                if r >= c:
                    block = K[r, c - r + q].reshape(9 * _W)  # contiguous: (3, 3, LANES)
                    _add_bend_block(block, S[_FACTORS * _W :], sa[al], sb[al], sa[be], sb[be])
    # twist quadruples (ElasticRod), Gauss–Newton blocks
    _lane_starts(first, twists.start, order, g0, nl)
    for e in range(twists.start[s0 + 1] - twists.start[s0]):
        at = twists.start[s0] + e
        quad = (twists.i0[at] - a00, twists.i1[at] - a00, twists.i2[at] - a00, twists.i3[at] - a00)
        _gather(par, first, e, twists.stiffness, twists.cos0, twists.sin0)
        _twist(X[quad[0]], X[quad[1]], X[quad[2]], X[quad[3]], par, S)
        for al in range(4):
            _add_rows(F[quad[al]], S[3 * al * _W : 3 * (al + 1) * _W], 1.0)
        for al in range(4):
            for be in range(al + 1):
                r, c = quad[al], quad[be]
                if r >= c:
                    block = K[r, c - r + q].reshape(9 * _W)
                    _add_twist_block(block, S, al, be)


@njit(cache=True)
def same_places(offsets, order, groups, starts, idx, ok):
    """ok[g] = False where a strand of group g has not the elements of the group's first at the same places.

    Strand s's elements are idx[starts[s] : starts[s + 1]], particles counted from offsets[s]: the same places
    are as many elements, idx[starts[s] + e] − offsets[s] equal to the first strand's, for every e.
    """
    for g in range(groups.shape[0] - 1):
        lead = order[groups[g]]
        n = starts[lead + 1] - starts[lead]
        for place in range(groups[g] + 1, groups[g + 1]):
            s = order[place]
            if not ok[g] or starts[s + 1] - starts[s] != n:
                ok[g] = False
                break
            for e in range(n):
                if idx[starts[s] + e] - offsets[s] != idx[starts[lead] + e] - offsets[lead]:
                    ok[g] = False
                    break


@njit(cache=True, inline="always")
def _lane_starts(first, start, order, g0, nl):
    """first[j] = start[s_j], the first element of lane j's strand (the group's last for a lane without one)."""
    for j in range(_W):
        first[j] = start[order[g0 + min(j, nl - 1)]]


@njit(cache=True, inline="always")
def _gather(par, first, e, a, b, c):
    """par's rows: element first[j] + e of the parameters a, b, c, lane by lane."""
    for j in range(_W):
        par[j] = a[first[j] + e]
        par[_W + j] = b[first[j] + e]
        par[2 * _W + j] = c[first[j] + e]


@njit(cache=True, fastmath=kern.CONTRACT, error_model="numpy")
def _spring(xk, xl, vk, vl, par, S):
    """S's rows: the force F (f_k = −F) and the blocks B of K and D of one spring on every lane.

    xk, xl, vk, vl (3, LANES) are its ends' positions and velocities; ``par`` its ks, L and kd by lane.
    """
    for j in range(_W):
        frame = kern.axial_frame_of(xk[0, j] - xl[0, j], xk[1, j] - xl[1, j], xk[2, j] - xl[2, j],
                                    (vk[0, j] - vl[0, j], vk[1, j] - vl[1, j], vk[2, j] - vl[2, j]))  # fmt: skip
        ks, rest, kd = par[j], par[_W + j], par[2 * _W + j]
        F0, F1, F2 = kern.axial_force_at(frame, kern.SPRING, ks, rest, kd)
        S[j] = F0
        S[_W + j] = F1
        S[2 * _W + j] = F2
        coefficients = kern.axial_block_coefficients(frame, kern.SPRING, ks, rest, kd, True)
        for r in range(3):
            for t in range(3):
                Kv, Dv = kern.axial_block_entry(coefficients, frame[1], r, t)
                S[(_K + 3 * r + t) * _W + j] = Kv
                S[(_D + 3 * r + t) * _W + j] = Dv


@njit(cache=True, fastmath=kern.CONTRACT, error_model="numpy")
def _bend(x0, x1, x2, par, S):
    """S's rows: the forces f0, f2 and the Gauss–Newton factors of one bend triple on every lane.

    x0, x1, x2 (3, LANES) are its points; ``par`` its k, cos θ0 and sin θ0 by lane.
    """
    for j in range(_W):
        frame = bend_kernels.bend_frame_of(x1[0, j] - x0[0, j], x1[1, j] - x0[1, j], x1[2, j] - x0[2, j],
                                           x2[0, j] - x1[0, j], x2[1, j] - x1[1, j], x2[2, j] - x1[2, j])  # fmt: skip
        k, cos0, sin0 = par[j], par[_W + j], par[2 * _W + j]
        for r in range(3):
            f0, f2 = bend_kernels.bend_force_components(frame, k, cos0, sin0, r)
            S[r * _W + j] = f0
            S[(3 + r) * _W + j] = f2
        bent, h, hw, ia, ib, c, ah, bh, ga, gb, n = bend_kernels.bend_gauss_newton_factors(frame, k, cos0, sin0)
        o = _FACTORS * _W + j
        S[o] = bent
        S[o + _W] = h
        S[o + 2 * _W] = hw
        S[o + 3 * _W] = ia
        S[o + 4 * _W] = ib
        S[o + 5 * _W] = c
        for r in range(3):
            S[o + (6 + r) * _W] = ah[r]
            S[o + (9 + r) * _W] = bh[r]
            S[o + (12 + r) * _W] = ga[r]
            S[o + (15 + r) * _W] = gb[r]
            S[o + (18 + r) * _W] = n[r]


@njit(cache=True, fastmath=kern.CONTRACT, error_model="numpy")
def _twist(x0, x1, x2, x3, par, S):
    """S's rows: the forces f_α (4 × 3), the stiffness and the gradients ∂r/∂p_α (4 × 3) of one twist quadruple
    on every lane (rows 0–11, 12, 13–24).

    x0 … x3 (3, LANES) are its points; ``par`` its K, cos ψ0 and sin ψ0 by lane. A degenerate quadruple (or
    K = 0) has no force and zero blocks: its stiffness row is 0, and its gradient is taken at unit lengths so
    that it stays finite.
    """
    for j in range(_W):
        e0 = (x1[0, j] - x0[0, j], x1[1, j] - x0[1, j], x1[2, j] - x0[2, j])
        e1 = (x2[0, j] - x1[0, j], x2[1, j] - x1[1, j], x2[2, j] - x1[2, j])
        e2 = (x3[0, j] - x2[0, j], x3[1, j] - x2[1, j], x3[2, j] - x2[2, j])
        frame = twist_kernels.twist_frame_of(e0, e1, e2)
        K = par[j]
        if frame[0] == 0.0:
            K = 0.0
            frame = (1.0, 1.0, 1.0, frame[3], frame[4], frame[5])
        gradient = twist_kernels.twist_gradient(frame, par[_W + j], par[2 * _W + j])
        w = twist_kernels.twist_force_weight(gradient[0], K)
        n = (gradient[1], gradient[2], gradient[3], gradient[4])
        S[12 * _W + j] = K
        for a in range(4):
            for r in range(3):
                S[(3 * a + r) * _W + j] = w * n[a][r]
                S[(13 + 3 * a + r) * _W + j] = n[a][r]


@njit(cache=True, fastmath=kern.CONTRACT, error_model="numpy")
def _add_twist_block(out, S, al, be):
    """out (3 · 3 · LANES,) += the block (α, β) of a twist quadruple's Gauss–Newton Jacobian on every lane."""
    a, b = (13 + 3 * al) * _W, (13 + 3 * be) * _W
    for j in range(_W):
        K = S[12 * _W + j]
        na = (S[a + j], S[a + _W + j], S[a + 2 * _W + j])
        nb = (S[b + j], S[b + _W + j], S[b + 2 * _W + j])
        for r in range(3):
            for t in range(3):
                out[(3 * r + t) * _W + j] += twist_kernels.twist_gauss_newton_entry(K, na, nb, r, t)


@njit(cache=True, fastmath=kern.CONTRACT, error_model="numpy")
def _add_bend_block(out, Sf, saa, sba, sab, sbb):
    """out (3 · 3 · LANES,) += the block K[α, β] of a bend triple on every lane, from its factors Sf (rows by lane);
    saa, sba, sab, sbb are s_aα, s_bα, s_aβ, s_bβ."""
    for j in range(_W):
        factors = (Sf[j], Sf[_W + j], Sf[2 * _W + j], Sf[3 * _W + j], Sf[4 * _W + j], Sf[5 * _W + j],
                   (Sf[6 * _W + j], Sf[7 * _W + j], Sf[8 * _W + j]), (Sf[9 * _W + j], Sf[10 * _W + j], Sf[11 * _W + j]),
                   (Sf[12 * _W + j], Sf[13 * _W + j], Sf[14 * _W + j]),
                   (Sf[15 * _W + j], Sf[16 * _W + j], Sf[17 * _W + j]),
                   (Sf[18 * _W + j], Sf[19 * _W + j], Sf[20 * _W + j]))  # fmt: skip
        for r in range(3):
            for t in range(3):
                out[(3 * r + t) * _W + j] += bend_kernels.bend_gauss_newton_entry(factors, saa, sba, sab, sbb, r, t)


@njit(cache=True, fastmath=kern.CONTRACT, error_model="numpy")
def _add_rows(out, rows, sign):
    """out (m, LANES) += sign · rows (m · LANES,)."""
    for i in range(out.shape[0]):
        o = out[i]
        a = rows[i * _W : (i + 1) * _W]
        for j in range(_W):
            o[j] += sign * a[j]


@njit(cache=True, fastmath=kern.CONTRACT, error_model="numpy")
def _add_block(L, q, r, c, B, sign):
    """A[r, c] += sign · B on every lane (B (9 · LANES,) by rows) where r >= c, as ``_band.add_block`` places it."""
    if r < c:
        return
    block = L[r, c - r + q].reshape(9 * _W)
    for i in range(9 * _W):
        block[i] += sign * B[i]
