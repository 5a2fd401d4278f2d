"""The vectorised cutoff pair kernel (``_pair_kernels.pair_forces``) against a direct sum over all pairs.

Every pair i < j closer than rc, by minimum image in a box, in NumPy (O(n²)): the energy and
forces of ``LennardJones`` (the r² profile ``lj_squared``) and of ``CutoffPair`` (a profile in
NumPy, through the same kernel) agree with it to 1e-12 of the sum of the magnitudes that enter
each, whatever the chunks of the kernel cut through (particles with more partners than a
chunk); coincident particles push nothing; the bits are the same on one thread and two; and a
hypothesis fuzz over random gases, boxes, cutoffs and profiles.
"""

from __future__ import annotations

import numba
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import potentia as pt
from potentia.terms import _pair_kernels as pk
from potentia.terms.cutoff import CutoffPair, LennardJones

TOL = 1e-12


def direct(x, box, rc, epsilon=1.0, sigma=1.0, shift=False):
    """(U, f, |f| scale per particle, |U| scale) of Lennard-Jones summed over every pair closer than rc."""
    n = len(x)
    d = x[:, None, :] - x[None, :, :]
    if box is not None:
        d -= box * np.round(d / box)  # round half to even, as rint
    i, j = np.triu_indices(n, 1)
    dd = d[i, j]
    r2 = np.einsum("ij,ij->i", dd, dd)
    keep = r2 < rc * rc
    i, j, dd, r2 = i[keep], j[keep], dd[keep], r2[keep]
    s6 = (sigma * sigma / r2) ** 3
    cut = 4 * epsilon * ((sigma / rc) ** 12 - (sigma / rc) ** 6) if shift else 0.0
    phi = 4 * epsilon * (s6 * s6 - s6) - cut
    F = (24 * epsilon * (2 * s6 * s6 - s6) / r2)[:, None] * dd  # the force on i: −φ′(l) d / l
    f = np.zeros((n, 3))
    np.add.at(f, i, F)
    np.add.at(f, j, -F)
    scale = np.zeros(n)
    norms = np.linalg.norm(F, axis=1)
    np.add.at(scale, i, norms)
    np.add.at(scale, j, norms)
    return float(phi.sum()), f, scale, float(np.abs(phi).sum())


def numpy_lj(cutoff, epsilon=1.0, sigma=1.0, shift=False, skin=0.3):
    """Lennard-Jones as a CutoffPair of NumPy functions: the per-entry path of the kernel."""

    def phi(l):
        s6 = (sigma / l) ** 6
        return 4 * epsilon * (s6 * s6 - s6)

    def dphi(l):
        s6 = (sigma / l) ** 6
        return -24 * epsilon * (2 * s6 * s6 - s6) / l

    def d2phi(l):
        s6 = (sigma / l) ** 6
        return 24 * epsilon * (26 * s6 * s6 - 7 * s6) / l**2

    return CutoffPair(cutoff, phi, dphi, d2phi, shift=shift, skin=skin)


def agrees(s, x, box, rc, epsilon=1.0, sigma=1.0, shift=False):
    """Assert the system's energy and forces at x are the direct sum's, to TOL of the magnitudes summed."""
    U, f, scale, U_scale = direct(np.asarray(x, dtype=float), box, rc, epsilon, sigma, shift)
    assert abs(s.potential_energy(x=x) - U) <= TOL * U_scale
    err = np.linalg.norm(s.forces(x=x) - f, axis=1)
    assert np.all(err <= TOL * scale + 1e-300), err.max()


def perturbed_fcc(cells, density=0.8442, jitter=0.15, seed=0):
    a = (4.0 / density) ** (1.0 / 3.0)
    basis = np.array([[0.0, 0.0, 0.0], [0.5, 0.5, 0.0], [0.5, 0.0, 0.5], [0.0, 0.5, 0.5]])
    grid = np.stack(np.meshgrid(*[np.arange(cells)] * 3, indexing="ij"), axis=-1).reshape(-1, 1, 3)
    x = ((grid + basis).reshape(-1, 3) + 0.25) * a
    return x + np.random.default_rng(seed).uniform(-jitter, jitter, x.shape), a * cells


@pytest.mark.parametrize("numpy_profile", [False, True])
@pytest.mark.parametrize("shift", [False, True])
def test_a_liquid_in_a_box_is_the_direct_sum_before_and_after_its_atoms_move_and_wrap(numpy_profile, shift):
    x, L = perturbed_fcc(5, seed=3)
    box = np.array([L, L, L])
    s = pt.ParticleSystem(x, box=box)
    term = s.add(numpy_lj(2.5, shift=shift) if numpy_profile else LennardJones(cutoff=2.5, shift=shift))
    agrees(s, x, box, 2.5, shift=shift)
    # moved less than half the skin (the same list, continued), some across the box's faces and wrapped
    moved = x + np.random.default_rng(4).uniform(-0.08, 0.08, x.shape)
    moved[::7] += box * np.array([1, -1, 0])
    builds = term.builds
    agrees(s, moved, box, 2.5, shift=shift)
    assert term.builds == builds
    assert (term._list.plain < np.diff(term._list.start)).any()  # some partners listed with an image


@pytest.mark.parametrize("periodic", [False, True])
def test_particles_with_more_partners_than_a_chunk_of_the_kernel(periodic):
    rng = np.random.default_rng(5)
    box = np.array([6.0, 6.2, 6.4])
    x = rng.uniform(0.0, 1.0, (1500, 3)) * box
    s = pt.ParticleSystem(x, box=box if periodic else None)
    term = s.add(LennardJones(epsilon=0.7, sigma=0.25, cutoff=2.5))
    agrees(s, x, box if periodic else None, 2.5, epsilon=0.7, sigma=0.25)
    assert np.diff(term._list.start).max() > pk.CHUNK  # one particle's partners span two chunks


def test_coincident_particles_push_nothing_on_each_other():
    x = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [1.5, 0.0, 0.0]])
    for term in (LennardJones(), numpy_lj(2.5)):
        s = pt.ParticleSystem(x)
        s.add(term)
        f = s.forces()
        _, f_pair, _, _ = direct(x[1:], None, 2.5)  # the pair (1, 2) alone; (0, 2) is the same pair
        np.testing.assert_allclose(f[0], f_pair[0], rtol=1e-14)
        np.testing.assert_allclose(f[1], f_pair[0], rtol=1e-14)
        np.testing.assert_allclose(f[2], 2 * f_pair[1], rtol=1e-14)


def test_the_lennard_jones_profile_in_r_squared_is_the_textbook_one():
    l = np.linspace(0.8, 2.5, 50)
    s6 = l**-6.0
    phi, dphi, d2phi = pk.lj_profiles(l, 4.0, 1.0)
    np.testing.assert_allclose(phi, 4 * (s6 * s6 - s6), rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(dphi, -24 * (2 * s6 * s6 - s6) / l, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(d2phi, 24 * (26 * s6 * s6 - 7 * s6) / l**2, rtol=1e-13, atol=1e-15)


@pytest.mark.parametrize("numpy_profile", [False, True])
def test_the_same_bits_on_one_thread_and_two(numpy_profile):
    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("one thread only")
    x, L = perturbed_fcc(13, seed=6)  # 8788 atoms: the term's kernels run on every thread
    threads = numba.get_num_threads()
    out = []
    try:
        for k in (1, 2):
            numba.set_num_threads(k)
            s = pt.ParticleSystem(x, box=(L, L, L))
            s.add(numpy_lj(2.5) if numpy_profile else LennardJones(cutoff=2.5))
            out.append((s.forces(), s.potential_energy()))
            numba.set_num_threads(threads)
    finally:
        numba.set_num_threads(threads)
    np.testing.assert_array_equal(out[0][0], out[1][0])
    assert out[0][1] == out[1][1]


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(2, 160), periodic=st.booleans(), shift=st.booleans(),
       numpy_profile=st.booleans(), rc=st.floats(1.0, 3.0), sigma=st.floats(0.3, 1.2),
       epsilon=st.floats(0.1, 3.0))  # fmt: skip
def test_fuzz_random_gases_are_the_direct_sum(seed, n, periodic, shift, numpy_profile, rc, sigma, epsilon):
    rng = np.random.default_rng(seed)
    skin = 0.3
    box = 2 * (rc + skin) * rng.uniform(1.0, 2.0, 3)
    x = rng.uniform(-0.2, 1.2, (n, 3)) * box  # some outside the box, to be wrapped
    s = pt.ParticleSystem(x, box=box if periodic else None)
    if numpy_profile:
        s.add(numpy_lj(rc, epsilon, sigma, shift=shift, skin=skin))
    else:
        s.add(LennardJones(epsilon=epsilon, sigma=sigma, cutoff=rc, shift=shift, skin=skin))
    agrees(s, s.x, box if periodic else None, rc, epsilon, sigma, shift)
