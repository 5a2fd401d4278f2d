"""The strand solver of implicit Euler against the general path, and where it does not apply."""

from __future__ import annotations

import warnings

import numba
import numpy as np
import pytest
from allocations import allocations, in_child

import potentia as pt
from potentia.integrators import _band
from potentia.integrators.implicit import ImplicitEuler
from potentia.scenes import generators

H = 1.0 / 240.0


def mixed_hair(strands=24, points=12, seed=0):
    """Curly strands with bend rest angles, a head, a floor, gravity and drag: every built-in family."""
    st = generators.hair(strands=strands, points=points, curl=0.01, seed=seed)
    s = pt.ParticleSystem(st.positions, masses=st.masses, fixed=st.fixed)
    springs, _, head = st.terms
    s.add(springs)
    s.add(pt.BendSpring.at_rest(st.terms[1].triples, 2e-4, st.positions))  # curly at rest: θ0 > 0
    s.add(head)
    s.add(pt.Plane([0.0, 0.0, -0.12], [0.0, 0.2, 1.0], 500.0, 0.05))
    s.add(pt.Gravity())
    s.add(pt.Drag(2e-5))
    rng = np.random.default_rng(seed)
    s.v = 0.3 * rng.standard_normal(s.x.shape)  # the fixed roots stay at rest
    return s


def run(system, steps, **options):
    sim = pt.Simulator(system, H, integrator="implicit_euler", **options)
    sim.step(steps)
    return sim


def relative(a, b):
    return float(np.abs(a - b).max() / np.abs(b).max())


def test_strand_path_agrees_with_the_general_path_over_100_steps():
    a, b = mixed_hair(), mixed_hair()
    sa, sb = run(a, 100, solver="strands"), run(b, 100, solver="banded")
    assert sa.integrator.last_solver == "strands" and sb.integrator.last_solver == "banded"
    assert np.abs(b.x - mixed_hair().x).max() > 1e-3  # the strands moved (and hit the head and floor)
    assert relative(a.x, b.x) <= 1e-10
    assert relative(a.v, b.v) <= 1e-10


def test_auto_takes_the_strand_path_for_hair():
    sim = run(mixed_hair(), 2)
    assert sim.integrator.last_solver == "strands"


def _advance(threads, steps=20):
    s = mixed_hair(strands=40)
    integ = ImplicitEuler(solver="strands")
    before = numba.get_num_threads()
    numba.set_num_threads(threads)
    try:
        for _ in range(steps):
            x1, v1 = integ.advance(s, H)
            s._commit(x1, v1)
    finally:
        numba.set_num_threads(before)
    return s.x.copy(), s.v.copy()


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs two threads to compare thread counts")
def test_bit_identical_across_runs_and_thread_counts():
    one, again, two = _advance(1), _advance(1), _advance(2)
    for a, b in ((one, again), (one, two)):
        assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])


def strand_steps_allocations(strands: int) -> dict:
    """The allocations of 10 steps of the strand solver after 3 (run in a fresh interpreter: ``tests/allocations.py``)."""
    s = mixed_hair(strands=strands, points=16)
    sim = run(s, 3, solver="strands")  # warm-up: compilation and the plan's buffers
    with allocations() as seen:
        sim.step(10)
    return {**seen, "bytes": s.x.nbytes}


def test_a_step_allocates_nothing_proportional_to_the_scene():
    """The Python objects a step makes (records, views) do not grow with the scene: 4x the strands, the same peak."""
    small, large = in_child(strand_steps_allocations, 500), in_child(strand_steps_allocations, 2000)
    # 288 kB more state: one (n, 3) temporary, or one (m,) array per step, would exceed the bound
    grown = large["peak"] - small["peak"]
    assert grown < 0.05 * (large["bytes"] - small["bytes"]), f"{small['peak']} -> {large['peak']} bytes over 10 steps"


def test_a_spring_between_strands_is_refused_by_name():
    s = mixed_hair(strands=4, points=12)
    s.add(pt.Spring([[13, 40]], 1.0))  # strand 1 to strand 3
    with pytest.raises(ValueError, match=r"Spring element 0 \(particles 13, 40\) couples strand 1 \(particles 12–23\) "
                                         r"and strand 3 \(particles 36–47\)"):  # fmt: skip
        run(s, 1, solver="strands")
    sim = run(s, 1)  # auto: the general path
    assert sim.integrator.last_solver != "strands"


def test_cloth_is_not_strand_shaped():
    st = generators.cloth(nx=6, ny=6)
    with pytest.raises(ValueError, match="not strand-shaped: Spring element .* couples strand"):
        run(st.system(), 1, solver="strands")


class Tether(pt.Term):
    """A user's zero-length spring between particle pairs, f_k = −k (p_k − p_l), with its exact blocks."""

    def __init__(self, pairs, k):
        self.pairs, self.k = np.asarray(pairs), float(k)
        self._B = np.broadcast_to(-self.k * np.eye(3), (len(self.pairs), 3, 3))

    def energy(self, x, v):
        d = x[self.pairs[:, 0]] - x[self.pairs[:, 1]]
        return 0.5 * self.k * float(np.sum(d * d))

    def add_forces(self, x, v, f):
        d = x[self.pairs[:, 0]] - x[self.pairs[:, 1]]
        np.add.at(f, self.pairs[:, 0], -self.k * d)
        np.add.at(f, self.pairs[:, 1], self.k * d)

    def add_jacobians(self, x, v, jac, definite):
        jac.add_pair_blocks(self.pairs, dfdx=self._B)


def test_a_users_term_within_strands_is_scattered_into_the_band():
    def build():
        s = mixed_hair(strands=6)
        s.add(Tether([[3, 6], [14, 17], [30, 35]], 5.0))  # within strands 0, 1, 2
        return s

    a, b = build(), build()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sa = run(a, 50, solver="auto")
    run(b, 50, solver="direct")
    assert sa.integrator.last_solver == "strands"
    assert relative(a.x, b.x) <= 1e-10 and relative(a.v, b.v) <= 1e-10


def test_a_users_term_across_strands_falls_back_with_one_warning():
    s = mixed_hair(strands=6)
    s.add(Tether([[3, 30]], 5.0))
    sim = pt.Simulator(s, H, integrator="implicit_euler")
    with pytest.warns(RuntimeWarning, match=r"strand solver does not apply \(Tether element 0 .* couples strand 0"):
        sim.step(1)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sim.step(3)  # warned once
    assert sim.integrator.last_solver != "strands"


class Repeller(pt.Term):
    """f = +k (p − c) on every particle: an unstable anchor whose ∂f/∂x = +k I makes M − h² K indefinite."""

    def __init__(self, k):
        self.k = float(k)

    def bind(self, system):
        self._all = np.arange(system.n)

    def energy(self, x, v):
        return -0.5 * self.k * float(np.sum(x * x))

    def add_forces(self, x, v, f):
        f += self.k * x

    def add_jacobians(self, x, v, jac, definite):
        jac.add_particle_blocks(self._all, dfdx=np.broadcast_to(self.k * np.eye(3), (len(x), 3, 3)))


def test_an_indefinite_strand_is_named_or_solved_on_the_general_path():
    def build():
        s = mixed_hair(strands=3)
        s.add(Repeller(2.0 * s.masses.max() / H**2))  # h² k = 2 m: A = M − h² K = −m I
        return s

    sim = pt.Simulator(build(), H, integrator="implicit_euler", solver="strands")
    with pytest.raises(pt.SimulationError, match=r"step 1 .* strand 0 \(particles 0–11\): the matrix .* not positive "
                                                 r"definite"):  # fmt: skip
        sim.step(1)
    auto = pt.Simulator(build(), H, integrator="implicit_euler")
    auto.step(1)
    assert auto.integrator.last_solver == "direct"  # Cholesky fails on the band, SuperLU solves it
    direct = pt.Simulator(build(), H, integrator="implicit_euler", solver="direct")
    direct.step(1)
    assert relative(auto.system.x, direct.system.x) <= 1e-12


def test_exact_jacobians_with_damped_springs_are_refused_by_strands_and_left_to_the_general_path():
    with pytest.raises(ValueError, match="Spring has damping, whose exact Jacobian .* not symmetric"):
        run(mixed_hair(strands=3), 1, solver="strands", definite=False)
    a, b = mixed_hair(strands=3), mixed_hair(strands=3)
    sa = run(a, 5, definite=False)
    run(b, 5, definite=False, solver="direct")
    assert sa.integrator.last_solver == "direct"
    assert relative(a.x, b.x) <= 1e-12


def test_exact_bend_hessians_without_damping_take_the_strand_path():
    def build():
        st = generators.hair(strands=5, points=10, curl=0.01, stretch_damping=0.0, head_damping=0.0)
        s = st.system()
        s.add(pt.Gravity())
        return s

    a, b = build(), build()
    sa = run(a, 30, solver="strands", definite=False)
    run(b, 30, solver="direct", definite=False)
    assert sa.integrator.last_solver == "strands"
    assert relative(a.x, b.x) <= 1e-10


def block_band(P, q, rng):
    """A random symmetric positive definite matrix of P x P blocks and block half-bandwidth q, dense and as bands."""
    N = 3 * P
    M = rng.standard_normal((N, N))
    p = np.arange(N) // 3
    inside = np.abs(p[:, None] - p[None, :]) <= q
    A = (M @ M.T) * inside + N * np.eye(N)
    L = np.zeros((P, q + 1, 3, 3))
    for r in range(P):
        for t in range(q + 1):
            c = r - q + t
            if c >= 0:
                L[r, t] = A[3 * r : 3 * r + 3, 3 * c : 3 * c + 3]
    return A, L


def lane_bands(P, q, seed):
    """``_band.LANES`` random bands side by side, (P, q + 1, 3, 3, LANES), and their dense matrices."""
    rng = np.random.default_rng(seed)
    dense, bands = zip(*(block_band(P, q, rng) for _ in range(_band.LANES)), strict=True)
    return dense, np.ascontiguousarray(np.stack(bands, axis=-1))


@pytest.mark.parametrize("P,q", [(1, 1), (7, 1), (12, 2), (9, 3)])
def test_block_band_cholesky_solves_like_dense_linear_algebra(P, q):
    """Every lane of the band kernels is its own matrix: A_j x_j, and A_j y_j = b_j, as dense linear algebra."""
    W = _band.LANES
    dense, L = lane_bands(P, q, P + q)
    rng = np.random.default_rng(7)
    x = rng.standard_normal((3 * P, W))
    y = np.zeros((3 * P, W))
    _band.symv(L, q, P, x, y)
    for j, A in enumerate(dense):
        assert np.allclose(y[:, j], A @ x[:, j], rtol=0, atol=1e-12 * np.abs(A).max() * np.abs(x).max() * 3 * P)
    inv, work, first = np.zeros((3 * P, W)), np.zeros((9, W)), np.zeros(W, dtype=np.int64)
    _band.cholesky(L, q, P, inv, work, first)
    assert (first == -1).all()
    b = rng.standard_normal((3 * P, W))
    y = b.copy()
    _band.cholesky_solve(L, q, P, inv, y)
    for j, A in enumerate(dense):
        assert np.allclose(y[:, j], np.linalg.solve(A, b[:, j]), rtol=1e-12, atol=1e-14)


def test_block_band_cholesky_reports_the_first_bad_pivot_of_its_lane_alone():
    W = _band.LANES
    dense, L = lane_bands(6, 2, 1)
    L[4, 2, :, :, 3] -= 1e6 * np.eye(3)  # lane 3's particle 4 diagonal block made negative
    b = np.random.default_rng(2).standard_normal((18, W))
    inv, work, first = np.zeros((18, W)), np.zeros((9, W)), np.zeros(W, dtype=np.int64)
    _band.cholesky(L, 2, 6, inv, work, first)
    assert first[3] == 12 and (np.delete(first, 3) == -1).all()
    y = b.copy()
    _band.cholesky_solve(L, 2, 6, inv, y)
    for j in set(range(W)) - {3}:  # the other lanes' solutions are untouched by lane 3's NaNs
        assert np.allclose(y[:, j], np.linalg.solve(dense[j], b[:, j]), rtol=1e-12, atol=1e-14)


def test_per_particle_blocks_of_a_user_term_are_laid_out_once(monkeypatch):
    """add_particle_blocks hands the strand plan the same (m, 1) elements each step, so its layout is kept."""
    from potentia.integrators import strands as strand_module
    from potentia.scenes import generators

    s = generators.hair(strands=20, points=8, material=pt.StrandMaterial()).system()
    s.add(pt.Gravity())
    s.add(pt.Wind([0.5, 0.0, 0.0], 1e-6))  # per-particle ∂f/∂v blocks through add_particle_blocks
    layouts = []
    original = strand_module.StrandPlan._layout_extra
    monkeypatch.setattr(
        strand_module.StrandPlan, "_layout_extra", lambda self, p: (layouts.append(1), original(self, p))
    )
    pt.Simulator(s, 1 / 240, "implicit_euler", solver="strands").step(10)
    assert len(layouts) == 1


def test_a_system_coupled_far_along_its_numbering_is_not_a_strand():
    """A liquid numbered as one chain would be one band as wide as the system: the general path takes it."""
    from potentia.integrators.strands import MAX_BANDWIDTH

    x = np.stack([np.arange(40.0), np.zeros(40), np.zeros(40)], axis=1)
    pairs = np.array([[i, i + 1] for i in range(39)] + [[0, MAX_BANDWIDTH + 5]])
    s = pt.ParticleSystem(x)
    s.add(pt.Spring(pairs, 1.0))
    with pytest.raises(ValueError, match=rf"Spring couples particles {MAX_BANDWIDTH + 5} places apart"):
        pt.Simulator(s, 0.01, "implicit_euler", solver="strands").step()
    sim = pt.Simulator(s, 0.01, "implicit_euler")
    sim.step()
    assert sim.integrator.last_solver != "strands"
