"""The cutoff pair kernels (compiled): forces, energies and Jacobian blocks of the pairs of a Verlet list.

They walk the half lists of :mod:`potentia.terms._neighbours` (a ``VerletList``: the CSR
``start``/``nbr`` over the particles in cell order, the ``plain[k]`` partners of k listed
without an image first, the slabs ``slab_lo`` and ``next_slab``). For an entry (k, j),
d = x_k − x_j (by minimum image for the entries listed with an image), l = |d|, u = d / l;
pairs at l ≥ rc contribute nothing.

**The lifting.** The kernels make the shared kernels' frame (l, u, Δv = 0) of each
separation (:func:`image_frame`, the minimum-image variant of
:func:`~potentia.terms._kernels.axial_frame`) and lift φ′ and φ″ through
:func:`~potentia.terms._kernels.axial_force_at` and
:func:`~potentia.terms._kernels.axial_blocks_at` with the per-element profile
``_kernels.TABLE``: the formulas of every radial term (note §4), written once. φ′ and φ″
come either from the compiled Lennard-Jones profile (:func:`lj_profile`) or, for a
profile written in NumPy, from per-entry arrays.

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
from ._neighbours import image_separation

#: Where the kernels take φ′ and φ″ from: per-entry arrays (a profile written in NumPy) ...
PER_ENTRY = 0
#: ... or the compiled Lennard-Jones profile, φ = 4ε[(σ/l)¹² − (σ/l)⁶] − U(rc) (:func:`lj_profile`).
LENNARD_JONES = 1

#: Particles per chunk of the block kernel (each chunk has its own scratch blocks).
BLOCK_CHUNK = 256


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
def lj_profile(l, eps4, sigma2, shift):
    """(φ, φ′, φ″) of the Lennard-Jones profile at l > 0, with s = (σ/l)⁶::

        φ   = 4ε (s² − s) − shift
        φ′  = −4ε (12 s² − 6 s) / l
        φ″  = 4ε (156 s² − 42 s) / l²

    ``eps4`` = 4ε, ``sigma2`` = σ², ``shift`` = U(rc) or 0 (Lennard-Jones 1924; Allen &
    Tildesley, *Computer Simulation of Liquids*, §1.4.2).
    """
    inv = 1.0 / l
    s2 = sigma2 * inv * inv
    s6 = s2 * s2 * s2
    s12 = s6 * s6
    phi = eps4 * (s12 - s6) - shift
    dphi = -eps4 * (12.0 * s12 - 6.0 * s6) * inv
    d2phi = eps4 * (156.0 * s12 - 42.0 * s6) * (inv * inv)
    return phi, dphi, d2phi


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


@njit(cache=True, parallel=True)
def pair_forces(xs, nbr, start, plain, slab_lo, next_slab, box, inv_box, rc2, kind, eps4, sigma2, shift, dphi, energy,
                fs, slab_energy):  # fmt: skip
    """fs[k] = Σ the forces of the pairs of k closer than rc; slab_energy[s] = Σ φ over slab s's pairs (if ``energy``).

    For each pair (k, j) of the list with l < rc, the force of the radial φ(l) lifted by
    ``_kernels.axial_force_at``::

        f_k −= φ′(l) u,   f_j += φ′(l) u

    φ′ from :func:`lj_profile` (``kind`` = LENNARD_JONES) or dphi[e] (PER_ENTRY; energy 0
    then, the caller sums φ itself). Even slabs in parallel, then odd slabs: see the module.
    """
    S = slab_lo.shape[0] - 1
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
            U = 0.0
            for k in range(slab_lo[s], slab_lo[s + 1]):
                y0, y1, y2 = xs[k, 0], xs[k, 1], xs[k, 2]  # (entry_separation, with x_k loaded once)
                g0 = 0.0
                g1 = 0.0
                g2 = 0.0
                split = start[k] + plain[k]  # the partners listed with an image of the box follow
                for e in range(start[k], start[k + 1]):
                    j = nbr[e]
                    d0 = y0 - xs[j, 0]
                    d1 = y1 - xs[j, 1]
                    d2 = y2 - xs[j, 2]
                    if e >= split:
                        d0, d1, d2 = kern.minimum_image(d0, d1, d2, box, inv_box)
                    r2 = d0 * d0 + d1 * d1 + d2 * d2
                    if r2 >= rc2:
                        continue
                    frame = image_frame(d0, d1, d2, r2)
                    if kind == LENNARD_JONES:
                        phi, dp, _ = lj_profile(frame[0], eps4, sigma2, shift)
                        if energy:
                            U += phi
                    else:
                        dp = dphi[e]
                    F0, F1, F2 = kern.axial_force_at(frame, kern.TABLE, dp, 0.0, 0.0)
                    g0 -= F0
                    g1 -= F1
                    g2 -= F2
                    fs[j, 0] += F0
                    fs[j, 1] += F1
                    fs[j, 2] += F2
                fs[k, 0] += g0
                fs[k, 1] += g1
                fs[k, 2] += g2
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
