"""Pair potentials with a cutoff: Lennard-Jones and CutoffPair on cell-list Verlet lists, in open space and in boxes.

Physics checks: the fcc lattice sum, a pair across the box's boundary, momentum and
energy conservation under velocity Verlet, exact derivatives; and the machinery: the
lists against brute force, the rebuild criterion, the Jacobian's pattern across
rebuilds under implicit Euler, the same bits on one thread and two, bad input.
"""

from __future__ import annotations

import itertools

import numba
import numpy as np
import pytest

import potentia as pt
from potentia.terms import _neighbours as nb
from potentia.terms.cutoff import CutoffPair, LennardJones

RHO = 0.8442  # reduced density of the Lennard-Jones liquid benchmark (LAMMPS "in.lj")
TEMPERATURE = 1.44
RC = 2.5


def fcc(cells: int, density: float = RHO) -> tuple[np.ndarray, float]:
    """(positions (4 cells³, 3), box edge) of a perfect fcc lattice of ``cells``³ unit cells."""
    a = (4.0 / density) ** (1.0 / 3.0)
    basis = np.array([[0.0, 0.0, 0.0], [0.5, 0.5, 0.0], [0.5, 0.0, 0.5], [0.0, 0.5, 0.5]])
    grid = np.stack(np.meshgrid(*[np.arange(cells)] * 3, indexing="ij"), axis=-1).reshape(-1, 1, 3)
    return ((grid + basis).reshape(-1, 3) + 0.25) * a, a * cells  # a quarter cell in: no atom on a face


def maxwell_boltzmann(n: int, temperature: float, seed: int) -> np.ndarray:
    """Velocities of unit masses at ``temperature`` (k_B = 1), zero net momentum, scaled to 3(n − 1)/2 T exactly."""
    v = np.random.default_rng(seed).standard_normal((n, 3))
    v -= v.mean(axis=0)
    return v * np.sqrt(3 * (n - 1) * temperature / np.sum(v * v))


def lj_phi(l, epsilon=1.0, sigma=1.0):
    s6 = (sigma / l) ** 6
    return 4 * epsilon * (s6 * s6 - s6)


def separations(x: np.ndarray, box) -> np.ndarray:
    """All d_ij = x_i − x_j (n, n, 3), by minimum image in a box."""
    d = x[:, None, :] - x[None, :, :]
    if box is not None:
        d -= box * np.round(d / box)
    return d


def brute_energy(x, box, rc=RC, shift=False, exclude=()):
    r = np.linalg.norm(separations(x, box), axis=-1)
    i, j = np.triu_indices(len(x), 1)
    keep = r[i, j] < rc
    for a, b in exclude:
        keep &= ~(((i == a) & (j == b)) | ((i == b) & (j == a)))
    l = r[i, j][keep]
    return float(np.sum(lj_phi(l) - (lj_phi(rc) if shift else 0.0)))


def brute_pairs(x, box, reach) -> set:
    r = np.linalg.norm(separations(x, box), axis=-1)
    i, j = np.triu_indices(len(x), 1)
    keep = r[i, j] < reach
    return set(zip(i[keep].tolist(), j[keep].tolist(), strict=True))


def listed(term) -> list:
    return [tuple(sorted(p)) for p in term.pairs.tolist()]


def liquid(cells: int = 4, shift: bool = False, seed: int = 7):
    """An fcc lattice at ρ* = 0.8442 with Maxwell–Boltzmann velocities at T* = 1.44, in its periodic box."""
    x, L = fcc(cells)
    s = pt.ParticleSystem(x, maxwell_boltzmann(len(x), TEMPERATURE, seed), box=(L, L, L))
    return s, s.add(LennardJones(cutoff=RC, shift=shift))


def far_from_cutoff(x, box, rc=RC, gap=1e-3) -> bool:
    """Whether no pair is within ``gap`` of the cutoff (where the truncated potential is not differentiable)."""
    r = np.linalg.norm(separations(x, box), axis=-1)[np.triu_indices(len(x), 1)]
    return bool(np.all(np.abs(r - rc) > gap))


# -- the lattice sum and the box -------------------------------------------------------------------
@pytest.mark.parametrize("cells", [4, 6])  # 4: a box of few cells (cell-by-cell search), 6: the search by rows
@pytest.mark.parametrize("shift", [False, True])
def test_fcc_lattice_energy_is_its_lattice_sum(cells, shift):
    x, L = fcc(cells)
    s = pt.ParticleSystem(x, box=(L, L, L))
    s.add(LennardJones(cutoff=RC, shift=shift))
    # the lattice sum, independently: ½ Σ φ(|R|) over the lattice vectors R ≠ 0 within rc of one atom
    a = (4.0 / RHO) ** (1.0 / 3.0)
    basis = np.array([[0.0, 0.0, 0.0], [0.5, 0.5, 0.0], [0.5, 0.0, 0.5], [0.0, 0.5, 0.5]])
    m = int(np.ceil(RC / a)) + 1
    R = (np.array(list(itertools.product(range(-m, m + 1), repeat=3)))[:, None, :] + basis).reshape(-1, 3) * a
    l = np.linalg.norm(R, axis=1)
    l = l[(l > 0) & (l < RC)]
    per_atom = 0.5 * np.sum(lj_phi(l) - (lj_phi(RC) if shift else 0.0))
    assert len(l) == 12 + 6 + 24 + 12  # the fcc shells within 2.5σ at this density (a/√2, a, a√1.5, a√2)
    assert s.potential_energy() / s.n == pytest.approx(per_atom, rel=1e-12)
    assert np.abs(s.forces()).max() < 1e-12  # every atom a centre of symmetry


def test_a_pair_across_the_boundary_is_the_pair_moved_inside():
    box = np.array([8.0, 9.0, 10.0])
    # 0 and 1 meet across x, y and z; binary fractions, so that both placements give the same separations exactly
    across = np.array([[0.375, 8.875, 0.25], [7.625, 0.125, 9.75], [4.0, 4.5, 5.0]])
    inside = across + np.array([3.0, -4.0, 4.0])  # everything moved rigidly, and 1 brought back into the box
    inside[1] -= box * np.array([1, -1, 1])
    assert np.all((inside >= 0) & (inside < box))
    assert np.linalg.norm(inside[0] - inside[1]) < RC
    systems = []
    for x in (across, inside):
        s = pt.ParticleSystem(x, box=box)
        s.add(LennardJones(cutoff=RC))
        systems.append(s)
    a, b = systems
    assert a.potential_energy() == pytest.approx(b.potential_energy(), rel=1e-15, abs=0)
    assert a.potential_energy() == pytest.approx(brute_energy(across, box), rel=1e-14)
    fa, fb = a.forces(), b.forces()
    assert np.abs(fa[:2]).max() > 1.0  # a close pair, pushing hard
    np.testing.assert_allclose(fa, fb, rtol=0, atol=1e-15 * np.abs(fa).max())
    np.testing.assert_allclose(a.jacobians()[0].toarray(), b.jacobians()[0].toarray(), rtol=0,
                               atol=1e-15 * np.abs(b.jacobians()[0].data).max())  # fmt: skip
    open_space = pt.ParticleSystem(inside)
    open_space.add(LennardJones(cutoff=RC))
    assert open_space.potential_energy() == pytest.approx(b.potential_energy(), rel=1e-15)


def test_the_lists_hold_exactly_the_pairs_within_cutoff_plus_skin():
    rng = np.random.default_rng(3)
    searches = set()
    for trial in range(12):
        n = int(rng.integers(2, 700))
        if trial % 3 == 0:
            box, x = None, rng.uniform(0.0, rng.uniform(1.0, 15.0), (n, 3))
        else:
            box = rng.uniform(5.6, 14.0, 3)  # from two cells along an axis (cell by cell) to several (rows)
            x = rng.uniform(-0.3, 1.3, (n, 3)) * box  # some outside the box: wrapped by the system
        s = pt.ParticleSystem(x, box=box)
        lj = s.add(LennardJones(cutoff=RC, skin=0.3))
        U = s.potential_energy()
        pairs = listed(lj)
        assert len(pairs) == len(set(pairs))
        assert set(pairs) == brute_pairs(s.x, s.box, RC + 0.3), f"trial {trial}"
        assert U == pytest.approx(brute_energy(s.x, s.box), rel=1e-12, abs=1e-12)
        searches.add(lj._list.grid.by_rows)
    assert searches == {True, False}  # both searches ran: by rows, and cell by cell in the small boxes


@pytest.mark.parametrize("periodic", [False, True])
def test_a_list_that_outgrows_its_first_estimate_is_searched_again_whole(periodic):
    # a dense drop in a wide box: the first build expects the box's mean density, some thirty times too few
    rng = np.random.default_rng(11)
    x = rng.uniform(0.0, 3.2, (300, 3)) + 1.0
    x = np.concatenate([x, rng.uniform(0.0, 16.0, (40, 3))])
    box = np.full(3, 16.0) if periodic else None
    s = pt.ParticleSystem(x, box=box)
    lj = s.add(LennardJones(cutoff=RC, skin=0.3))
    U = s.potential_energy()
    pairs = listed(lj)
    assert len(pairs) == len(set(pairs))
    assert set(pairs) == brute_pairs(s.x, s.box, RC + 0.3)
    assert U == pytest.approx(brute_energy(s.x, s.box), rel=1e-12)


def test_excluded_pairs_do_not_interact():
    x, L = fcc(4)
    x = x + 0.05 * np.random.default_rng(0).standard_normal(x.shape)
    exclude = np.array([[0, 1], [5, 2], [17, 200], [30, 31]])
    s = pt.ParticleSystem(x, box=(L, L, L))
    lj = s.add(LennardJones(cutoff=RC, exclude=exclude))
    assert s.potential_energy() == pytest.approx(brute_energy(s.x, s.box, exclude=exclude.tolist()), rel=1e-12)
    assert not set(listed(lj)) & {tuple(sorted(p)) for p in exclude.tolist()}
    assert pt.check_derivatives(s).ok


# -- dynamics --------------------------------------------------------------------------------------
def test_energy_is_conserved_with_the_shifted_potential_and_the_lists_are_rebuilt_rarely():
    """256 atoms, fcc at ρ* = 0.8442 and T* = 1.44, dt = 0.005: 10⁴ steps of velocity Verlet (it melts)."""
    s, lj = liquid(4, shift=True)
    p0 = s.v.sum(axis=0)
    sim = pt.Simulator(s, 0.005, "verlet")
    traj = sim.run(10_000, record_every=100)
    E = traj.kinetic_energy + traj.potential_energy
    E0 = abs(E[0])
    slope = np.polyfit(traj.times, E, 1)[0]  # the trend, by least squares: the fluctuation about it averages out
    drift = abs(slope) * (traj.times[-1] - traj.times[0]) / E0
    assert drift < 1e-4, drift  # 7e-5 here; LAMMPS (pair_modify shift yes) on the same atoms drifts as much
    assert np.abs(E - E[0]).max() / E0 < 3e-4  # Verlet's O(dt²) fluctuation and the force's step at rc
    assert 0 < lj.builds < 10_000 // 5  # a rebuild every 10 or so steps
    p = s.v.sum(axis=0)
    assert np.abs(p - p0).max() < 1e-10 * np.abs(s.v).sum()  # Newton's third law, pair by pair
    assert s.potential_energy() == pytest.approx(brute_energy(s.x, s.box, shift=True), rel=1e-12)


def test_momentum_is_conserved_to_rounding_in_open_space():
    x, _ = fcc(3)
    s = pt.ParticleSystem(x, maxwell_boltzmann(len(x), TEMPERATURE, 1))
    s.add(LennardJones(cutoff=RC))
    sim = pt.Simulator(s, 0.005, "verlet")
    sim.step(500)
    assert np.abs(s.v.sum(axis=0)).max() < 1e-12 * np.abs(s.v).sum()


# auto: the strand solver, all atoms one band; general: a sparse factorisation on the cached pattern; cg: the same, CG
@pytest.mark.parametrize("solver", ["auto", "general", "cg"])
def test_implicit_euler_steps_across_rebuilds_with_new_patterns(solver):
    s, lj = liquid(4)
    sim = pt.Simulator(s, 0.005, "implicit_euler", solver=solver)
    pairs = []
    for _ in range(40):
        sim.step(1)
        pairs.append((lj.builds, lj.pairs))
    assert lj.builds >= 2
    for (b0, p0), (b1, p1) in itertools.pairwise(pairs):
        assert (p1 is p0) == (b1 == b0)  # the same index array between builds, a new one after each
    K = s.jacobians(definite=True)[0]
    fresh = pt.ParticleSystem(s.x, box=s.box)
    fresh.add(LennardJones(cutoff=RC))
    K_fresh = fresh.jacobians(definite=True)[0]
    np.testing.assert_allclose(K.toarray(), K_fresh.toarray(), rtol=0, atol=1e-12 * np.abs(K.data).max())
    assert np.isfinite(s.x).all() and np.isfinite(s.v).all()
    assert s.kinetic_energy() < 1.5 * (s.n - 1) * TEMPERATURE  # implicit Euler damps


# -- derivatives -----------------------------------------------------------------------------------
def clustered(n: int, extent: float, seed: int, box=None, spacing: float = 0.95, rc: float = RC) -> np.ndarray:
    """n points at least ``spacing`` apart (by minimum image in a box), no pair within 2e-3 of the cutoff rc."""
    rng = np.random.default_rng(seed)
    pts = []
    while len(pts) < n:
        p = rng.uniform(0.0, extent, 3)
        d = np.array(pts) - p if pts else np.zeros((0, 3))
        if box is not None:
            d -= box * np.round(d / box)
        r = np.linalg.norm(d, axis=1)
        if np.all(r > spacing) and np.all(np.abs(r - rc) > 2e-3):
            pts.append(p)
    return np.array(pts)


@pytest.mark.parametrize("shift", [False, True])
def test_derivatives_are_exact_in_open_space_and_in_a_box(shift):
    x = clustered(40, 4.0, 1, rc=2.2)
    assert far_from_cutoff(x, None, rc=2.2)
    s = pt.ParticleSystem(x)
    s.add(LennardJones(epsilon=1.3, sigma=0.9, cutoff=2.2, shift=shift))
    report = pt.check_derivatives(s)
    assert report.ok, report
    box = np.array([6.0, 6.5, 7.0])
    x = clustered(60, 6.0, 2, box=box)
    s = pt.ParticleSystem(x, box=box)
    s.add(LennardJones(cutoff=RC, shift=shift))
    assert far_from_cutoff(s.x, s.box)
    report = pt.check_derivatives(s)
    assert report.ok, report


def test_a_profile_of_ones_own_is_lifted_as_lennard_jones_is():
    box = np.array([6.0, 6.0, 6.0])
    x = clustered(60, 6.0, 4, box=box)
    s_np, s_lj = (pt.ParticleSystem(x, box=box) for _ in range(2))
    s_np.add(CutoffPair(RC, lj_phi, lambda l: -24 * (2 * l**-13 - l**-7), lambda l: 24 * (26 * l**-14 - 7 * l**-8)))
    s_lj.add(LennardJones(cutoff=RC))
    assert s_np.potential_energy() == pytest.approx(s_lj.potential_energy(), rel=1e-13)
    np.testing.assert_allclose(s_np.forces(), s_lj.forces(), rtol=0, atol=1e-12 * np.abs(s_lj.forces()).max())
    for definite in (False, True):
        A, B = s_np.jacobians(definite=definite)[0], s_lj.jacobians(definite=definite)[0]
        np.testing.assert_allclose(A.toarray(), B.toarray(), rtol=0, atol=1e-12 * np.abs(B.data).max())
    assert pt.check_derivatives(s_np).ok

    class Morse(CutoffPair):  # or subclass, as for RadialPair
        def phi(self, l):
            return (1 - np.exp(-2 * (l - 1.2))) ** 2

        def dphi(self, l):
            e = np.exp(-2 * (l - 1.2))
            return 4 * e * (1 - e)

        def d2phi(self, l):
            e = np.exp(-2 * (l - 1.2))
            return -8 * e + 16 * e * e

    s = pt.ParticleSystem(x, box=box)
    s.add(Morse(RC, shift=True))
    assert pt.check_derivatives(s).ok


def test_definite_blocks_are_negative_semi_definite():
    x = clustered(30, 3.5, 5, spacing=0.9)
    s = pt.ParticleSystem(x)
    s.add(LennardJones(cutoff=RC))
    K_exact = s.jacobians()[0].toarray()
    K = s.jacobians(definite=True)[0].toarray()
    assert np.linalg.eigvalsh(K_exact).max() > 1e-3  # attractive pairs: the exact ∂f/∂x is indefinite
    assert np.linalg.eigvalsh(K).max() <= 1e-12 * np.abs(K).max()
    assert np.allclose(K, K.T)


def test_the_energy_jumps_at_the_cutoff_unless_shifted():
    for shift, jump in ((False, -lj_phi(RC)), (True, 0.0)):
        s = pt.ParticleSystem([[0.0, 0.0, 0.0], [RC - 1e-9, 0.0, 0.0]])
        s.add(LennardJones(cutoff=RC, shift=shift))
        before = s.potential_energy()
        after = s.potential_energy(x=[[0.0, 0.0, 0.0], [RC + 1e-9, 0.0, 0.0]])
        assert after == 0.0
        assert after - before == pytest.approx(jump, abs=1e-9)
        assert np.abs(s.forces(x=[[0.0, 0.0, 0.0], [RC, 0.0, 0.0]])).max() == 0.0  # at rc: no longer a pair


# -- the lists' machinery --------------------------------------------------------------------------
def test_a_list_is_rebuilt_only_when_a_particle_has_moved_half_the_skin():
    s, lj = liquid(4)
    f0 = s.forces()
    assert lj.builds == 1
    x = s.x.copy()
    x[3, 0] += 0.149  # less than skin / 2 = 0.15
    s.forces(x=x)
    assert lj.builds == 1
    x[3, 0] += 0.002
    s.forces(x=x)
    assert lj.builds == 2
    f1 = s.forces()  # back: particle 3 is 0.151 from where the last build saw it
    assert lj.builds == 3
    np.testing.assert_allclose(f1, f0, rtol=0, atol=1e-13 * np.abs(f0).max())
    # whole box lengths are no move at all: the same forces, no build
    x = s.x.copy()
    x[10] += s.box * np.array([1, -2, 0])
    x[11, 2] -= s.box[2]
    np.testing.assert_array_equal(s.forces(x=x), f1)
    assert lj.builds == 3


def test_wrapping_into_the_box_triggers_no_rebuild():
    s, lj = liquid(4)
    sim = pt.Simulator(s, 0.005, "verlet")
    sim.step(200)
    assert np.abs(s.images).sum() > 0  # particles have left the box and been wrapped back
    unwrapped = s.unwrapped()
    builds = lj.builds
    f = s.forces()
    np.testing.assert_allclose(s.forces(x=unwrapped), f, rtol=0, atol=1e-12 * np.abs(f).max())
    assert lj.builds == builds


@pytest.mark.parametrize("where", ["first", "last"])
def test_a_move_of_any_one_particle_is_seen_and_its_forces_evaluated_anew(where):
    """The cached forces are kept only for the same state: the first particles of the list's order are
    compared one by one (``nb.FIRST_LOOK``), the rest in parallel, and a move of one particle anywhere
    in that order, first or last, gives the forces of a term that never saw the old state."""
    s, lj = liquid(4)
    s.forces()
    k = lj._list.order[0 if where == "first" else -1]
    assert lj._list.order.shape[0] > nb.FIRST_LOOK
    x = s.x.copy()
    x[k, 1] += 0.01  # within the skin: the same list, new forces
    builds = lj.builds
    f = s.forces(x=x)
    assert lj.builds == builds
    fresh, _ = liquid(4)
    expected = fresh.forces(x=x)
    np.testing.assert_allclose(f, expected, rtol=0, atol=1e-12 * np.abs(expected).max())
    assert np.abs(f[k] - s.forces()[k]).max() > 1e-6  # and the move changed the particle's force


def test_the_same_bits_on_one_thread_and_on_two():
    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("one thread only")
    threads = numba.get_num_threads()
    x, L = fcc(13)  # 8788 atoms: the simulator steps them on every thread (PARALLEL_MIN_PARTICLES)
    v = maxwell_boltzmann(len(x), TEMPERATURE, 3)
    results = []
    try:
        for k in (1, 2):
            numba.set_num_threads(k)
            s = pt.ParticleSystem(x, v, box=(L, L, L))
            lj = s.add(LennardJones(cutoff=RC))
            sim = pt.Simulator(s, 0.005, "verlet")
            sim.step(30)
            numba.set_num_threads(k)
            K = s.jacobians()[0]
            results.append((s.x.copy(), s.v.copy(), s.potential_energy(), K.data.copy(), lj.pairs.copy(), lj.builds))
        assert lj._list.grid.slabs >= 4  # slabs of both colours ran in parallel
    finally:
        numba.set_num_threads(threads)
    (x1, v1, U1, K1, p1, b1), (x2, v2, U2, K2, p2, b2) = results
    assert b1 == b2 > 1
    np.testing.assert_array_equal(x1, x2)
    np.testing.assert_array_equal(v1, v2)
    assert U1 == U2
    np.testing.assert_array_equal(K1, K2)
    np.testing.assert_array_equal(p1, p2)


def test_builds_are_counted_and_timed():
    s, lj = liquid(4)
    assert lj.builds == 0 and lj.build_seconds == 0.0
    s.forces()
    assert lj.builds == 1 and lj.build_seconds > 0.0
    assert isinstance(lj._list, nb.VerletList)


# -- bad input -------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"epsilon": 0.0}, r"LennardJones: epsilon = 0 must be > 0"),
        ({"epsilon": -1.0}, r"LennardJones: epsilon = -1 must be > 0"),
        ({"sigma": 0.0}, r"LennardJones: sigma = 0 must be > 0"),
        ({"cutoff": -2.5}, r"LennardJones: cutoff = -2.5 must be > 0"),
        ({"skin": -0.1}, r"LennardJones: skin = -0.1 must be >= 0"),
        ({"cutoff": np.inf}, r"LennardJones: cutoff = inf is not finite"),
        ({"exclude": [[0, 0]]}, r"LennardJones: exclude\[0\] = \[0, 0\] names particle 0 twice"),
    ],
)
def test_bad_parameters_are_refused_in_one_line(kwargs, message):
    with pytest.raises(ValueError, match=message) as info:
        LennardJones(**kwargs)
    assert "\n" not in str(info.value)


def test_bad_input_at_binding_is_refused_in_one_line():
    x, L = fcc(4)
    s = pt.ParticleSystem(x, box=(L, L, 5.5))
    with pytest.raises(ValueError, match=r"LennardJones: box\[2\] = 5.5 is shorter than 2 \(cutoff \+ skin\) = 5.6"):
        s.add(LennardJones(cutoff=RC, skin=0.3))
    s.add(LennardJones(cutoff=2.4, skin=0.3))  # 5.4: long enough
    s = pt.ParticleSystem(x)
    with pytest.raises(ValueError, match=r"LennardJones: exclude\[1, 1\] = 256 is out of range for a system of 256"):
        s.add(LennardJones(exclude=[[0, 1], [2, 256]]))
    with pytest.raises(ValueError, match=r"CutoffPair: give phi, dphi and d2phi"):
        CutoffPair(2.0)
    with pytest.raises(ValueError, match=r"CutoffPair: cutoff = 0 must be > 0"):
        CutoffPair(0.0, lj_phi, lj_phi, lj_phi)
    with pytest.raises(ValueError, match=r"not part of a system"):
        LennardJones().energy(x, x)
