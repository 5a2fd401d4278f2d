"""HairInteraction: grid friction and density repulsion between strands (Petrovic, Henne & Anderson 2005).

Checked against an independent NumPy implementation of the splat and the forces, for
momentum conservation, against central differences (``pt.check_derivatives``), for the
physics of bundles and clumps, for the same bits on 1 and 2 threads and across runs, and
inside implicit Euler's strand solver.
"""

from __future__ import annotations

import hashlib
import subprocess
import sys
import warnings

import numba
import numpy as np
import pytest

import potentia as pt
from potentia.scenes import generators
from potentia.terms import _grid
from potentia.terms.hair_interaction import HairInteraction

CORNERS = np.array([[(q >> 2) & 1, (q >> 1) & 1, q & 1] for q in range(8)])  # o ∈ {0, 1}³, (8, 3)


def reference(x, v, m, h, mu, k, rho0, blocks=False):
    """(f, U, node masses) of the model, written with NumPy from the formulas alone.

    With ``blocks``, also the definite blocks (n, 3, 3): ∂f_i/∂v_i ≈ −μ m_i (1 − Σ_c w_ic² m_i / M_c) I
    and ∂f_i/∂x_i ≈ −k (m_i / h³)² Σ_c [ρ_c > ρ0] ∇w_ic ∇w_icᵀ.
    """
    s = x / h
    a = np.floor(s)
    t = s - a
    nodes = (a[:, None, :] + CORNERS[None]).astype(np.int64)  # (n, 8, 3)
    phi = np.where(CORNERS[None] == 1, t[:, None, :], 1.0 - t[:, None, :])  # (n, 8, 3)
    dphi = np.where(CORNERS[None] == 1, 1.0, -1.0) / h
    w = phi.prod(axis=2)  # (n, 8)
    grad = np.stack([dphi[..., 0] * phi[..., 1] * phi[..., 2],
                     phi[..., 0] * dphi[..., 1] * phi[..., 2],
                     phi[..., 0] * phi[..., 1] * dphi[..., 2]], axis=-1)  # fmt: skip
    _, inv = np.unique(nodes.reshape(-1, 3), axis=0, return_inverse=True)
    inv = inv.reshape(-1, 8)
    wm = w * m[:, None]
    M = np.bincount(inv.ravel(), weights=wm.ravel())
    P = np.stack([np.bincount(inv.ravel(), weights=(wm * v[:, None, d]).ravel()) for d in range(3)], axis=1)
    V = np.divide(P, M[:, None], out=np.zeros_like(P), where=M[:, None] > 0)
    vbar = np.einsum("ic,icd->id", w, V[inv])
    e = np.maximum(M / h**3 - rho0, 0.0)
    f = -mu * m[:, None] * (v - vbar) - k * (m / h**3)[:, None] * np.einsum("ic,icd->id", e[inv], grad)
    if not blocks:
        return f, 0.5 * k * float(np.sum(e**2)), M
    s_i = np.sum(w**2 * m[:, None] / M[inv], axis=1)
    D = (-mu * m * (1.0 - s_i))[:, None, None] * np.eye(3)
    on = (e[inv] > 0.0).astype(float)
    K = -k * (m / h**3)[:, None, None] ** 2 * np.einsum("ic,icr,ict->irt", on, grad, grad)
    return f, 0.5 * k * float(np.sum(e**2)), M, K, D


def random_system(seed, n=40, h=0.1, cells=3, margin=0.15, spread=1.0):
    """n particles in a cube of cells³ cells of size h, each at least ``margin`` h from its cell's faces."""
    rng = np.random.default_rng(seed)
    x = (rng.integers(-1, cells - 1, (n, 3)) + rng.uniform(margin, 1.0 - margin, (n, 3))) * h
    v = spread * rng.standard_normal((n, 3))
    m = rng.uniform(0.5, 2.0, n) * 1e-3
    return x, v, m


def _away_from_faces(x, h, margin):
    t = x / h - np.floor(x / h)
    return bool(((t > margin) & (t < 1.0 - margin)).all())


def _off_faces(x, h, margin=0.05):
    """x with every fractional cell coordinate moved into [margin, 1 − margin]."""
    a = np.floor(x / h)
    return (a + np.clip(x / h - a, margin, 1.0 - margin)) * h


def _rest_density_in_a_gap(M, h):
    """A ρ0 midway in the widest gap between node densities (away from the kink of max(ρ − ρ0, 0))."""
    rho = np.sort(M / h**3)
    i = int(np.argmax(np.diff(rho[len(rho) // 4 :]))) + len(rho) // 4
    return 0.5 * (rho[i] + rho[i + 1]), 0.5 * (rho[i + 1] - rho[i])


# -- input -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"cell_size": 0.0}, "cell_size"),
        ({"cell_size": -0.01}, "cell_size"),
        ({"cell_size": float("nan")}, "cell_size"),
        ({"cell_size": float("inf")}, "cell_size"),
        ({"cell_size": "1 cm"}, "cell_size"),
        ({"friction": -1.0}, "friction"),
        ({"friction": float("nan")}, "friction"),
        ({"repulsion": -1e-6}, "repulsion"),
        ({"repulsion": float("inf")}, "repulsion"),
        ({"rest_density": 0.0}, "rest_density"),
        ({"rest_density": -3.0}, "rest_density"),
        ({"rest_density": float("nan")}, "rest_density"),
    ],
)
def test_bad_input_is_refused_in_one_line_naming_the_argument(kwargs, name):
    args = {"cell_size": 0.01, "friction": 1.0, "repulsion": 1.0, "rest_density": None} | kwargs
    with pytest.raises(ValueError, match=rf"HairInteraction: {name}") as err:
        HairInteraction(**args)
    assert "\n" not in str(err.value)


def test_a_grid_too_large_for_the_box_is_refused_naming_cell_size():
    s = pt.ParticleSystem([[0.0, 0.0, 0.0], [10.0, 10.0, 10.0]])
    with pytest.raises(ValueError, match=r"HairInteraction: cell_size = 0\.001 m lays .* MAX_NODES") as err:
        s.add(HairInteraction(1e-3, 1.0, 1.0))
    assert "\n" not in str(err.value)


def test_a_periodic_box_is_refused_since_the_grid_has_no_images():
    s = pt.ParticleSystem([[0.1, 0.1, 0.1], [0.9, 0.9, 0.9]], box=(1.0, 1.0, 2.0))
    with pytest.raises(ValueError, match=r"HairInteraction: its grid does not wrap round a periodic box \(box = "
                       r"1 × 1 × 2\); use it in open space") as err:  # fmt: skip
        s.add(HairInteraction(0.1, 1.0, 1.0))
    assert "\n" not in str(err.value)


# -- the model, against NumPy ----------------------------------------------------------------


@pytest.mark.parametrize("seed", range(4))
def test_forces_energy_and_default_rest_density_match_an_independent_numpy_implementation(seed):
    rng = np.random.default_rng(seed)
    n, h = 300, 0.05
    x = rng.uniform(-0.2, 0.3, (n, 3))
    v = rng.standard_normal((n, 3))
    m = rng.uniform(0.5, 2.0, n) * 1e-4
    s = pt.ParticleSystem(x, v, masses=m)
    term = s.add(HairInteraction(h, friction=3.0, repulsion=2e-9))
    _, _, M = reference(x, v, m, h, 0.0, 0.0, 0.0)
    assert term.rest_density == pytest.approx(np.sum(M**2) / (h**3 * np.sum(M)), rel=1e-12)
    f, U, _ = reference(x, v, m, h, 3.0, 2e-9, term.rest_density)
    assert U > 0.0
    np.testing.assert_allclose(s.forces(), f, rtol=1e-11, atol=1e-12 * np.abs(f).max())
    assert s.potential_energy() == pytest.approx(U, rel=1e-11)
    g = term._grid  # the splat ran in several chunks of slabs, with private boundary planes
    assert _grid._chunks(g.cd, g.starts, np.empty(_grid.CHUNKS + 1, dtype=np.int64)) > 2


# -- friction ------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(5))
def test_friction_conserves_linear_momentum_exactly(seed):
    rng = np.random.default_rng(seed)
    n = 2000
    x = rng.normal(0.0, 0.1, (n, 3)) + rng.uniform(-1, 1, 3)
    v = rng.standard_normal((n, 3)) + rng.uniform(-1, 1, 3)
    m = rng.uniform(0.1, 3.0, n) * 1e-6
    s = pt.ParticleSystem(x, v, masses=m)
    s.add(HairInteraction(rng.uniform(0.01, 0.05), friction=rng.uniform(1.0, 100.0), repulsion=0.0))
    f = s.forces()
    assert np.abs(f).sum() > 0.0
    assert np.abs(f.sum(axis=0)).max() <= 1e-12 * np.abs(f).sum()


def test_a_uniform_velocity_field_feels_no_friction():
    rng = np.random.default_rng(3)
    n = 500
    u = np.array([0.7, -1.3, 2.1])
    s = pt.ParticleSystem(rng.normal(0.0, 0.05, (n, 3)), np.tile(u, (n, 1)), masses=rng.uniform(1.0, 2.0, n) * 1e-6)
    mu = 50.0
    s.add(HairInteraction(0.02, friction=mu, repulsion=0.0))
    f = s.forces()
    assert np.abs(f).max() <= 1e-12 * mu * s.masses.max() * np.abs(u).max()


def _bundles(points=12, per_side=4, speed=0.2, material=False):
    """Two interleaved bundles of straight strands along x, one moving at +speed, the other at −speed.

    Human hair (``material``: stiff, for implicit Euler) or soft chains of 1 mg beads on 0.5 N/m
    springs (for an explicit integrator at 1e-4 s). Returns (system, mask of the + bundle, h).
    """
    h = 0.01
    curves, signs = [], []
    for a in range(per_side):
        for b in range(per_side):
            y, z = 0.0031 + 0.0047 * a, 0.0029 + 0.0043 * b
            for sign, dy in ((1.0, 0.0), (-1.0, 0.0021)):
                xs = np.linspace(0.0013, 0.1013, points)
                curves.append(np.stack([xs, np.full(points, y + dy), np.full(points, z)], axis=1))
                signs.append(sign)
    if material:
        s = pt.strands(np.array(curves), pt.StrandMaterial(), fixed_root_points=0).system()
    else:
        s = pt.ParticleSystem(np.concatenate(curves), masses=1e-6)
        first = np.arange(len(curves) * points).reshape(len(curves), points)[:, :-1].ravel()
        s.add(pt.Spring(np.stack([first, first + 1], axis=1), 0.5, 0.0))
    sign = np.repeat(signs, points)
    s.v = np.outer(sign, [speed, 0.0, 0.0])
    return s, sign > 0, h


def test_friction_damps_the_relative_motion_of_interpenetrating_bundles_and_keeps_their_momentum():
    s, a, h = _bundles()
    mu = 40.0
    s.add(HairInteraction(h, friction=mu, repulsion=0.0))
    m = s.masses[:, None]
    p0 = (m * s.v).sum(axis=0)
    scale = (m * np.abs(s.v)).sum()

    def relative_velocity():
        return float(np.average(s.v[a, 0], weights=s.masses[a]) - np.average(s.v[~a, 0], weights=s.masses[~a]))

    u0 = relative_velocity()
    dt = 1e-4  # explicit friction, far below its time scale 1/μ
    sim = pt.Simulator(s, dt, "symplectic_euler")
    sim.step(500)  # t = 0.05 s = 2/μ
    u1 = relative_velocity()
    assert 0.0 < u1 < 0.5 * u0  # the bundles slow each other down ...
    assert np.abs((m * s.v).sum(axis=0) - p0).max() <= 1e-12 * scale  # ... and keep their total momentum


def test_friction_also_damps_relative_motion_under_implicit_euler_on_the_strand_solver():
    s, a, h = _bundles(material=True)
    s.add(HairInteraction(h, friction=40.0, repulsion=0.0))
    u0 = s.v[a, 0].mean() - s.v[~a, 0].mean()
    sim = pt.Simulator(s, 1.0 / 240.0, "implicit_euler", solver="strands")
    sim.step(12)  # 0.05 s
    assert sim.integrator.last_solver == "strands"
    assert 0.0 < s.v[a, 0].mean() - s.v[~a, 0].mean() < 0.5 * u0


# -- repulsion ------------------------------------------------------------------------------


def test_repulsion_pushes_a_compressed_clump_apart_and_its_energy_falls_along_the_force():
    rng = np.random.default_rng(7)
    n, h = 400, 0.01
    x = _off_faces(rng.normal(0.0, 0.006, (n, 3)) + 0.0037, h)  # a clump a few cells across
    s = pt.ParticleSystem(x, masses=np.full(n, 1e-6))
    term = s.add(HairInteraction(h, friction=0.0, repulsion=1e-9, rest_density=0.05 * n * 1e-6 / h**3))
    U0 = s.potential_energy()
    f = s.forces()
    assert U0 > 0.0
    outward = np.einsum("ij,ij->", f, x - x.mean(axis=0))
    assert outward > 0.0  # the forces point out of the clump
    # along the force, U falls, at the rate −|f|² (directional derivative of U along f: −∇U · f = |f|²)
    eps = 1e-4 * h / np.abs(f).max()
    assert s.potential_energy(x + eps * f) < U0
    slope = (s.potential_energy(x + eps * f) - s.potential_energy(x - eps * f)) / (2 * eps)
    assert slope == pytest.approx(-np.sum(f * f), rel=1e-3)
    # and the clump spreads while its energy drops
    spread0 = np.sqrt(((x - x.mean(axis=0)) ** 2).sum(axis=1).mean())
    pt.Simulator(s, 1e-3, "symplectic_euler").step(200)
    assert np.sqrt(((s.x - s.x.mean(axis=0)) ** 2).sum(axis=1).mean()) > 1.2 * spread0
    assert term.energy(s.x, s.v) < 0.5 * U0


# -- derivatives --------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(3))
def test_exact_jacobians_pass_check_derivatives_with_friction_and_repulsion_on(seed):
    h = 0.1
    x, v, m = random_system(seed, n=40, h=h, cells=3, margin=0.15)
    assert _away_from_faces(x, h, 0.1)
    _, _, M = reference(x, v, m, h, 0.0, 0.0, 0.0)
    rho0, gap = _rest_density_in_a_gap(M, h)
    assert gap > 1e-3 * rho0  # no node density near the kink at ρ0
    s = pt.ParticleSystem(x, v, masses=m)
    s.add(HairInteraction(h, friction=5.0, repulsion=1e-3, rest_density=rho0))
    report = pt.check_derivatives(s)
    assert report.ok, str(report)
    # the exact blocks couple particles that share a node, and ∂f/∂v is symmetric
    K, D = s.jacobians()
    assert D.nnz > 9 * s.n and K.nnz > 9 * s.n
    Dd = D.toarray()
    np.testing.assert_allclose(Dd, Dd.T, atol=1e-15 * np.abs(Dd).max())


def test_definite_blocks_are_per_particle_symmetric_negative_semidefinite_and_the_exact_self_part():
    h = 0.1
    x, v, m = random_system(11, n=60, h=h, cells=3)
    _, _, M = reference(x, v, m, h, 0.0, 0.0, 0.0)
    s = pt.ParticleSystem(x, v, masses=m)
    s.add(HairInteraction(h, friction=5.0, repulsion=1e-3, rest_density=float(np.median(M)) / h**3))
    Kd, Dd = (A.toarray() for A in s.jacobians(definite=True))
    Ke, De = (A.toarray() for A in s.jacobians(definite=False))
    blocks = np.arange(3 * s.n).reshape(-1, 3)
    for A in (Kd, Dd):
        off = A.copy()
        for b in blocks:
            off[np.ix_(b, b)] = 0.0
        assert not off.any()  # per-particle blocks only
        np.testing.assert_allclose(A, A.T, atol=1e-14 * np.abs(A).max())
        assert np.linalg.eigvalsh(A).max() <= 1e-12 * np.abs(A).max()
    for b in blocks:  # friction: the self part of the exact ∂f/∂v
        np.testing.assert_allclose(Dd[np.ix_(b, b)], De[np.ix_(b, b)], rtol=1e-12, atol=1e-18)
    assert np.abs(Kd).max() > 0.0 and np.abs(Dd).max() > 0.0
    # both against the formulas, in NumPy
    *_, K, D = reference(x, v, m, h, 5.0, 1e-3, s.terms[0].rest_density, blocks=True)
    diagonal = [A[np.ix_(b, b)] for A in (Kd, Dd) for b in blocks]
    np.testing.assert_allclose(np.array(diagonal[: s.n]), K, rtol=1e-12, atol=1e-15 * np.abs(K).max())
    np.testing.assert_allclose(np.array(diagonal[s.n :]), D, rtol=1e-12, atol=1e-15 * np.abs(D).max())


# -- determinism ---------------------------------------------------------------------------------


def _hair(strands=100, points=16, seed=0):
    s = generators.hair(strands=strands, points=points, material=pt.StrandMaterial()).system()
    rng = np.random.default_rng(seed)
    moving = ~s.fixed
    s.x = s.x + 2e-3 * rng.standard_normal(s.x.shape) * moving[:, None]
    s.v = 0.2 * rng.standard_normal(s.x.shape)
    return s


def _fingerprint(s) -> str:
    term = s.terms[-1]
    digest = hashlib.sha256()
    digest.update(s.forces(terms=[term]).tobytes())
    digest.update(np.float64(s.potential_energy(terms=[term])).tobytes())
    for definite in (True, False):
        K, D = s.jacobians(definite=definite, terms=[term])
        digest.update(K.data.tobytes() + D.data.tobytes())
    return digest.hexdigest()


PROBE = """
import sys
sys.path.insert(0, {path!r})
from test_hair_interaction import _hair, _fingerprint
from potentia.terms.hair_interaction import HairInteraction
s = _hair(strands=60)
s.add(HairInteraction(0.01, 30.0, 1e-7))
print(_fingerprint(s))
"""


def test_same_bits_on_one_and_two_threads_and_across_runs():
    threads = numba.get_num_threads()
    s = _hair(strands=100)
    s.add(HairInteraction(0.01, friction=30.0, repulsion=1e-7))
    prints = set()
    try:
        for t in (1, min(2, numba.config.NUMBA_NUM_THREADS), 1, numba.config.NUMBA_NUM_THREADS):  # 1, 2, 1, all
            numba.set_num_threads(t)
            prints.add(_fingerprint(s))
    finally:
        numba.set_num_threads(threads)
    assert len(prints) == 1
    # a fresh process gives the same bits as this one
    small = _hair(strands=60)
    small.add(HairInteraction(0.01, 30.0, 1e-7))
    probe = PROBE.format(path=str(__import__("pathlib").Path(__file__).parent))
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True).stdout.strip()
    assert out == _fingerprint(small)


# -- the strand solver ------------------------------------------------------------------------------


def test_implicit_euler_on_the_strand_solver_takes_the_term_without_warnings():
    def build():
        s = generators.hair(strands=100, points=16, material=pt.StrandMaterial()).system()
        s.add(pt.Gravity())
        s.add(HairInteraction(0.01, friction=10.0, repulsion=1e-7))
        return s

    a, b = build(), build()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sim = pt.Simulator(a, 1.0 / 240.0, "implicit_euler", solver="strands")
        sim.step(2)
        # the same two linear systems, solved by the general path's sparse direct solver (stiff hair is
        # ill-conditioned: the two drift apart over many steps, with the term or without it)
        pt.Simulator(b, 1.0 / 240.0, "implicit_euler", solver="direct").step(2)
        assert np.abs(a.x - b.x).max() <= 1e-11 * np.abs(b.x).max()
        sim.step(22)
    assert sim.integrator.last_solver == "strands"
    assert np.isfinite(a.x).all() and np.abs(a.x - build().x).max() > 1e-3  # the hair fell


def test_non_finite_positions_give_non_finite_forces_not_an_exception():
    s = pt.ParticleSystem(np.zeros((3, 3)) + [[0.0, 0.0, 0.0], [0.01, 0.0, 0.0], [0.0, 0.01, 0.0]])
    s.add(HairInteraction(0.01, 1.0, 1.0, rest_density=1.0))
    x = s.x.copy()
    x[1, 2] = np.nan
    assert np.isnan(s.forces(x)).all()
    assert np.isnan(s.potential_energy(x))
