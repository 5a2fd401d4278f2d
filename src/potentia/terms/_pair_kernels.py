"""The cutoff pair kernels (compiled): forces, energies and Jacobian blocks of the pairs of a Verlet list.

They walk the half lists of :mod:`potentia.terms._neighbours` (a ``VerletList``: the CSR
``start``/``nbr`` over the particles in cell order, the ``plain[k]`` partners of k listed
without an image first, the slabs ``slab_lo`` and ``next_slab``). For an entry (k, j),
d = x_k − x_j (by minimum image for the entries listed with an image), l = |d|, u = d / l;
pairs at l ≥ rc contribute nothing.

**The lifting.** The block kernel makes the shared kernels' frame (l, u, Δv = 0) of each
separation (:func:`image_frame`, the minimum-image variant of
:func:`~potentia.terms._kernels.axial_frame`) and lifts φ′ and φ″ through
:func:`~potentia.terms._kernels.axial_blocks_at` with the per-element profile
``_kernels.TABLE``: the formulas of every radial term (note §4), written once. The force
kernel, the hot loop of molecular dynamics, writes that lifting's force, f_k = −φ′(l) u =
−(φ′/l) d, out in its own vectorised loop (:func:`pair_forces`). φ′ and φ″ come either from
the compiled Lennard-Jones profile, one formula in r² (:func:`lj_squared`, and
:func:`lj_profile` of it in l), or, for a profile written in NumPy, from per-entry arrays.

**Parallel and deterministic.** A pair is kept by a particle of slab s and joins it to slab
s or ``next_slab[s]``, so slab s writes only into those two. With S even in a periodic box
(a ring), the even slabs write into pairwise disjoint particles, and so do the odd ones:
:func:`pair_forces` adds the even slabs in parallel, then the odd ones. No two threads ever
add into one particle, and every particle receives its contributions in one fixed order,
the same bits on any number of threads.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from . import _kernels as kern
from ._neighbour_search import image_separation

#: Where the kernels take φ′ and φ″ from: per-entry arrays (a profile written in NumPy) ...
PER_ENTRY = 0
#: ... or the compiled Lennard-Jones profile, φ = 4ε[(σ/l)¹² − (σ/l)⁶] − U(rc) (:func:`lj_profile`).
LENNARD_JONES = 1

#: Particles per chunk of the block kernel (each chunk has its own scratch blocks).
BLOCK_CHUNK = 256

#: List entries per chunk of the force kernel (:func:`pair_forces`): four scratch rows of this many float64 stay
#: in the first-level cache, and the chunk is long enough that the vectorised profile runs on whole SIMD vectors.
CHUNK = 256

#: r² at or below which two points are coincident (``_kernels.COINCIDENT`` squared): no force.
COINCIDENT2 = kern.COINCIDENT**2


# -- separations and profiles ----------------------------------------------------------
@njit(cache=True, inline="always")
def entry_separation(xs, k, j, image, box, inv_box):
    """d = xs[k] − xs[j] of a list entry, by minimum image if the entry is one listed with an ``image``."""
    return image_separation(xs, k, xs, j, box, inv_box, image)


@njit(cache=True, inline="always")
def image_frame(d0, d1, d2, r2):
    """The shared kernels' frame (l, u, Δv) of :func:`~potentia.terms._kernels.axial_frame` for a separation d.

    l = √r2 with r2 = |d|², u = d (1 / l), Δv = 0 (cutoff pairs have no damping); u = 0 for
    coincident points (l ≤ COINCIDENT), where the lifting gives no force and zero blocks.
    The separation is given (a minimum image, say) rather than taken from two positions.
    """
    l = math.sqrt(r2)
    if l <= kern.COINCIDENT:
        return l, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    inv = 1.0 / l
    return l, (d0 * inv, d1 * inv, d2 * inv), (0.0, 0.0, 0.0)


@njit(cache=True, inline="always")
def lj_squared(r2, eps4, sigma2, shift):
    """(φ, φ′/l, φ″) of the Lennard-Jones profile as functions of r² = l² > 0: the one formula of every LJ path.

    With r⁻² = 1 / r² and s = (σ² r⁻²)³ = (σ/l)⁶::

        φ      = 4ε (s² − s) − shift
        φ′/l   = −4ε (12 s² − 6 s) r⁻²
        φ″     = 4ε (156 s² − 42 s) r⁻²

    no square root and one division (the form of LAMMPS's ``lj/cut``). The force of a pair
    on k is f_k = −(φ′/l) d, d = x_k − x_j; the blocks need φ′ = l (φ′/l) and φ″.
    ``eps4`` = 4ε, ``sigma2`` = σ², ``shift`` = U(rc) or 0 (Lennard-Jones 1924; Allen &
    Tildesley, *Computer Simulation of Liquids*, §1.4.2). At r² = ∞ all three are 0 (and
    φ = −shift): the force kernel gives the pairs beyond rc that r² to make them vanish.
    """
    r2i = 1.0 / r2
    s6 = sigma2 * r2i
    s6 = s6 * s6 * s6
    phi = eps4 * (s6 * s6 - s6) - shift
    dphi_l = -eps4 * (12.0 * s6 * s6 - 6.0 * s6) * r2i
    d2phi = eps4 * (156.0 * s6 * s6 - 42.0 * s6) * r2i
    return phi, dphi_l, d2phi


@njit(cache=True, inline="always")
def lj_profile(l, eps4, sigma2, shift):
    """(φ, φ′, φ″) of the Lennard-Jones profile at l > 0: :func:`lj_squared` at r² = l², with φ′ = l (φ′/l)."""
    phi, dphi_l, d2phi = lj_squared(l * l, eps4, sigma2, shift)
    return phi, dphi_l * l, d2phi


@njit(cache=True)
def lj_profiles(l, eps4, sigma2):
    """(φ, φ′, φ″) of :func:`lj_profile`, unshifted, at every length of the (m,) array l: three (m,) arrays."""
    out = np.empty((3, l.shape[0]))
    for e in range(l.shape[0]):
        out[0, e], out[1, e], out[2, e] = lj_profile(l[e], eps4, sigma2, 0.0)
    return out


# -- evaluation ---------------------------------------------------------------------------
@njit(cache=True, parallel=True)
def entry_lengths(xs, nbr, start, plain, box, inv_box, rc2, out):
    """out[e] = l of list entry e when |d|² < rc2, else −1 (beyond the cutoff): the lengths for a NumPy profile."""
    for k in prange(start.shape[0] - 1):
        for e in range(start[k], start[k + 1]):
            d0, d1, d2 = entry_separation(xs, k, nbr[e], e >= start[k] + plain[k], box, inv_box)
            r2 = d0 * d0 + d1 * d1 + d2 * d2
            out[e] = math.sqrt(r2) if r2 < rc2 else -1.0


@njit(cache=True, parallel=True, fastmath=kern.CONTRACT)
def pair_forces(xs, nbr, start, slab_lo, next_slab, box, inv_box, rc2, kind, eps4, sigma2, shift, dphi, energy, fs,
                slab_energy):  # fmt: skip
    """fs[k] = Σ the forces of the pairs of k closer than rc; slab_energy[s] = Σ φ over slab s's pairs (if ``energy``).

    For each pair (k, j) of the list with l < rc, the force of the radial φ(l)::

        f_k −= (φ′(l) / l) d,   f_j += (φ′(l) / l) d,   d = x_k − x_j

    (``_kernels.axial_force_at``'s φ′ u, with u = d / l), φ′/l from :func:`lj_squared`
    (``kind`` = LENNARD_JONES) or dphi[e] / l (PER_ENTRY; energy 0 then, the caller sums
    φ itself). Coincident pairs (l <= ``COINCIDENT``) exert no force. ``nbr`` is the list's
    partners as unsigned integers (``nbr.view(np.uint32)``). In a periodic box every entry
    is rounded to its minimum image, which leaves those listed without an image (``plain``)
    as they are: their |d_r| < L_r / 2 while the list is valid, unless the pair is beyond rc
    in both images.

    **Vectorised.** Each slab's entries, contiguous in ``nbr``, are taken CHUNK at a time
    in three passes: the separations gathered into a chunk of scratch (the partners of
    each k in turn), the profile over the whole chunk with no branch (the pairs beyond rc
    masked by giving them r² = ∞), which LLVM vectorises across SIMD lanes, and the forces
    added into fs, in the order of the list. Even slabs in parallel, then odd slabs: see
    the module; the chunks are fixed by the list, and so are the bits, on any number of threads.
    """
    S = slab_lo.shape[0] - 1
    periodic = box[0] != 0.0
    L0, L1, L2 = box[0], box[1], box[2]
    i0, i1, i2 = inv_box[0], inv_box[1], inv_box[2]
    for colour in range(2):
        for t in prange((S - colour + 1) // 2):
            s = 2 * t + colour
            if colour == 0:  # slab s and the next are written by s first: s clears them (every slab is one of them)
                for q in (s, next_slab[s]):
                    if q >= 0:
                        for k in range(slab_lo[q], slab_lo[q + 1]):
                            fs[k, 0] = 0.0
                            fs[k, 1] = 0.0
                            fs[k, 2] = 0.0
            D0 = np.empty(CHUNK)  # d, then the force on k, of each entry of the chunk
            D1 = np.empty(CHUNK)
            D2 = np.empty(CHUNK)
            E = np.empty(CHUNK)  # φ of each entry
            U = 0.0
            ka = slab_lo[s]  # the first particle with entries in the chunk
            kend = slab_lo[s + 1]
            last = start[kend]
            for ea in range(start[ka], last, CHUNK):
                eb = min(ea + CHUNK, last)
                m = eb - ea
                while start[ka + 1] <= ea:
                    ka += 1
                # 1. the separations x_k − x_j (unsigned indices: no negative-index wrap in the gathers)
                k = ka
                while k < kend and start[k] < eb:
                    y0, y1, y2 = xs[k, 0], xs[k, 1], xs[k, 2]
                    for e in range(np.uint64(max(start[k], ea)), np.uint64(min(start[k + 1], eb))):
                        j = nbr[e]
                        a = e - np.uint64(ea)
                        D0[a] = y0 - xs[j, 0]
                        D1[a] = y1 - xs[j, 1]
                        D2[a] = y2 - xs[j, 2]
                    k += 1
                # 2. the profile, branch-free over the chunk (one loop of each kind: ``kind`` is loop-invariant)
                for a in range(m):
                    d0, d1, d2 = D0[a], D1[a], D2[a]
                    if periodic:  # _kernels.minimum_image, with the box in registers
                        d0, d1, d2 = d0 - L0 * np.rint(d0 * i0), d1 - L1 * np.rint(d1 * i1), d2 - L2 * np.rint(d2 * i2)
                    r2 = d0 * d0 + d1 * d1 + d2 * d2
                    inside = r2 < rc2
                    if kind == LENNARD_JONES:
                        phi, dphi_l, _ = lj_squared(r2 if inside else np.inf, eps4, sigma2, shift)
                        E[a] = phi if inside else 0.0
                    else:
                        dphi_l = dphi[ea + a] / math.sqrt(r2 if inside else 1.0)
                    w = -dphi_l if r2 > COINCIDENT2 else 0.0
                    D0[a] = w * d0 if inside else 0.0
                    D1[a] = w * d1 if inside else 0.0
                    D2[a] = w * d2 if inside else 0.0
                # 3. the forces, in the order of the list
                k = ka
                while k < kend and start[k] < eb:
                    g0 = 0.0
                    g1 = 0.0
                    g2 = 0.0
                    for e in range(np.uint64(max(start[k], ea)), np.uint64(min(start[k + 1], eb))):
                        j = nbr[e]
                        a = e - np.uint64(ea)
                        F0, F1, F2 = D0[a], D1[a], D2[a]
                        g0 += F0
                        g1 += F1
                        g2 += F2
                        fs[j, 0] -= F0
                        fs[j, 1] -= F1
                        fs[j, 2] -= F2
                    fs[k, 0] += g0
                    fs[k, 1] += g1
                    fs[k, 2] += g2
                    k += 1
                if energy and kind == LENNARD_JONES:
                    for a in range(m):
                        U += E[a]
            slab_energy[s] = U


@njit(cache=True, parallel=True)
def pair_blocks(xs, nbr, start, plain, box, inv_box, rc2, kind, eps4, sigma2, dphi, d2phi, definite, K):
    """K[e] = ∂f_k/∂p_k of every list entry e = (k, j), by ``_kernels.axial_blocks_at`` (zero beyond rc)::

        ∂f_k/∂p_k = −[φ″(l) u uᵀ + (φ′(l) / l) (I − u uᵀ)]

    With ``definite`` φ″ and φ′/l are clamped at 0 (negative semi-definite). The other
    blocks of the pair are ±K[e] (``assembly.PAIR_SIGNS``).
    """
    n = start.shape[0] - 1
    for c in prange((n + BLOCK_CHUNK - 1) // BLOCK_CHUNK):
        Kt = np.empty((1, 3, 3))
        Dt = np.empty((1, 3, 3))
        for k in range(c * BLOCK_CHUNK, min(n, (c + 1) * BLOCK_CHUNK)):
            for e in range(start[k], start[k + 1]):
                d0, d1, d2 = entry_separation(xs, k, nbr[e], e >= start[k] + plain[k], box, inv_box)
                r2 = d0 * d0 + d1 * d1 + d2 * d2
                if r2 >= rc2:
                    for r in range(3):
                        for q in range(3):
                            K[e, r, q] = 0.0
                    continue
                frame = image_frame(d0, d1, d2, r2)
                if kind == LENNARD_JONES:
                    _, dp, d2p = lj_profile(frame[0], eps4, sigma2, 0.0)
                else:
                    dp, d2p = dphi[e], d2phi[e]
                kern.axial_blocks_at(frame, kern.TABLE, dp, d2p, 0.0, definite, Kt, Dt, 0)
                for r in range(3):
                    for q in range(3):
                        K[e, r, q] = Kt[0, r, q]


@njit(cache=True, parallel=True)
def scatter_add(fs, order, f):
    """f[order[k]] += fs[k] (order is a permutation: no two threads write one row)."""
    for k in prange(order.shape[0]):
        i = order[k]
        f[i, 0] += fs[k, 0]
        f[i, 1] += fs[k, 1]
        f[i, 2] += fs[k, 2]
