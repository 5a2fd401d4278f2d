"""Wind (linear drag against moving air) and Gust (seeded divergence-free turbulence).

Physics: the exponential approach to the terminal velocity w0 (+ m g / c) under RK4;
exact derivatives at several times (potentia.check_derivatives and independent central
differences); ∇·u = 0, transverse modes, the RMS of each component, seeds; no force on a
particle that moves with the air; one-line messages for bad input.
"""

from __future__ import annotations

import math

import numba
import numpy as np
import pytest
from finite_differences import jacobian, relative_error

import potentia as pt
from potentia.assembly import JacobianAccumulator
from potentia.terms.wind import BAND, Gust, Wind, _cos_sin_array

W0 = np.array([3.0, -1.0, 0.5])
G = np.array([0.0, 0.0, -9.81])


def _gusty_system(n=12, seed=0, coefficient=None, gust=None):
    rng = np.random.default_rng(seed)
    x = rng.uniform(-1.0, 1.0, (n, 3))
    v = rng.normal(0.0, 2.0, (n, 3))
    s = pt.ParticleSystem(x, v, masses=rng.uniform(0.5, 2.0, n))
    c = rng.uniform(0.1, 2.0, n) if coefficient is None else coefficient
    gust = Gust(1.3, length_scale=0.8, time_scale=0.6, seed=seed) if gust is None else gust
    wind = s.add(Wind(W0, c, gust=gust))
    return s, wind


# -- terminal velocity: the closed form of the exponential approach, under RK4 -------------------------


@pytest.mark.parametrize("gravity", [False, True])
def test_uniform_wind_relaxes_to_the_terminal_velocity(gravity):
    """v(t) = v_T + (v0 − v_T) e^{−c t / m}, x(t) = x0 + v_T t + (v0 − v_T) (m / c) (1 − e^{−c t / m}).

    v_T = w0, or w0 + m g / c with gravity. RK4 at c h / m = 0.01 has a relative error per
    step of (c h / m)^5 / 120 ~ 1e-12; over 10 time constants (2500 steps) the error is
    3e-11 of the speeds, and the bound 2e-10 leaves a margin of 7.
    """
    m = np.array([0.5, 1.0, 2.0])
    c = np.array([0.25, 1.0, 0.8])
    v0 = np.array([[0.0, 0.0, 0.0], [-4.0, 2.0, 7.0], [1.0, 1.0, -3.0]])
    x0 = np.array([[0.0, 0.0, 0.0], [1.0, -2.0, 0.5], [3.0, 0.0, 1.0]])
    s = pt.ParticleSystem(x0, v0, masses=m)
    s.add(Wind(W0, c))
    if gravity:
        s.add(pt.Gravity(G))
    tau = m / c
    dt = 0.01 * tau.min()
    steps = int(round(10 * tau.max() / dt))
    traj = pt.Simulator(s, dt, "rk4").run(steps, record_every=50)
    t = traj.times[:, None, None]
    v_T = W0 + (m[:, None] * G / c[:, None] if gravity else 0.0)
    decay = np.exp(-t / tau[:, None])
    v_exact = v_T + (v0 - v_T) * decay
    x_exact = x0 + v_T * t + (v0 - v_T) * tau[:, None] * (1.0 - decay)
    scale = np.abs(v0 - v_T).max()
    assert np.abs(traj.velocities - v_exact).max() <= 2e-10 * scale
    assert np.abs(traj.positions - x_exact).max() <= 2e-10 * scale * tau.max()
    assert np.abs(s.v - v_T).max() <= 1e-4 * scale  # at 10 time constants: e^-10 = 4.5e-5 of the start


def test_implicit_euler_reaches_the_terminal_velocity():
    """Backward Euler with the definite Jacobian (only ∂f/∂v = −c I) has v_T as its fixed point."""
    s = pt.ParticleSystem([[0.0, 0.0, 1.0], [1.0, 0.0, 1.0]], [[0.0, 0.0, 0.0], [5.0, 5.0, 5.0]], masses=0.01)
    s.add(Wind(W0, 0.05))
    s.add(pt.Gravity(G))
    pt.Simulator(s, 0.05, "implicit_euler").step(200)  # c h / m = 0.25: 50 time constants
    assert np.abs(s.v - (W0 + 0.01 * G / 0.05)).max() <= 1e-9


def test_rk4_in_a_gust_converges_at_fourth_order():
    """The gust is evaluated at each stage's time (t + h/2, t + h): halving h divides the error by ~16.

    A field frozen at the step's start would make the error first order (a ratio of 2).
    """

    def run(dt, duration=2.0):
        s = pt.ParticleSystem([[0.1, 0.2, 0.3], [1.0, -0.5, 0.2]], [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]], [1.0, 0.5])
        s.add(Wind((1.0, 0.0, 0.0), [2.0, 1.0], gust=Gust(1.0, 1.0, 0.5, seed=2)))
        pt.Simulator(s, dt, "rk4").step(int(round(duration / dt)))
        return np.concatenate([s.x, s.v])

    reference = run(1e-3)
    errors = [np.abs(run(dt) - reference).max() for dt in (0.02, 0.01)]
    assert 12.0 <= errors[0] / errors[1] <= 20.0  # measured: 16.5


def test_a_particle_moving_with_the_air_feels_no_force():
    """v = w(x, t) gives f = c (w − v) = 0, with and without a gust, at several times."""
    for gust in (None, Gust(2.0, 0.3, 0.7, seed=4)):
        s = pt.ParticleSystem(np.random.default_rng(0).uniform(-1.0, 1.0, (50, 3)))
        wind = s.add(Wind(W0, np.linspace(0.5, 2.0, 50), gust=gust))
        for t in (0.0, 0.37, 12.5):
            s.time = t
            w = wind.air_velocity(s.x)
            # the kernel adds w0 + u to the same bits as air_velocity's u + w0: exactly zero
            assert np.array_equal(s.forces(v=w), np.zeros_like(w))
            assert np.abs(s.forces(v=w + 1.0)).max() > 0.1  # and moving through it does


def test_forces_follow_the_system_time():
    """f = c (w0 + u(x, t) − v) at t = system.time, read at every evaluation."""
    s, wind = _gusty_system()
    c = wind.coefficient[:, None]
    for t in (0.0, 0.25, 3.0):
        s.time = t
        expected = c * (W0 + wind.gust.velocity(s.x, t) - s.v)
        np.testing.assert_allclose(s.forces(), expected, rtol=0, atol=1e-14 * np.abs(expected).max())
    s.time = 0.0
    f0 = s.forces()
    s.time = 0.3
    assert np.abs(s.forces() - f0).max() > 0.1 * np.abs(f0).max()


# -- derivatives ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("t", [0.0, 0.41, 7.3, 250.0])
def test_check_derivatives_passes_with_a_gust(t):
    s, _ = _gusty_system(seed=3)
    s.time = t
    report = pt.check_derivatives(s)
    assert report.ok, str(report)


def test_exact_jacobians_against_independent_differences():
    """∂f/∂x = c ∇u(x, t) and ∂f/∂v = −c I, against tests/finite_differences.py."""
    s, wind = _gusty_system(n=5, seed=1)
    s.time = 1.7
    K, D = s.jacobians()
    x0, v0 = s.x.copy(), s.v.copy()
    fd_x = jacobian(lambda y: s.forces(x=y, v=v0), x0, 1e-6)
    fd_v = jacobian(lambda w: s.forces(x=x0, v=w), v0, 1e-4)
    assert relative_error(K.toarray(), fd_x) <= 1e-7
    assert relative_error(D.toarray(), fd_v) <= 1e-9
    grad = wind.gust.gradient(x0, 1.7)
    blocks = np.stack([K.toarray()[3 * i : 3 * i + 3, 3 * i : 3 * i + 3] for i in range(s.n)])
    np.testing.assert_allclose(blocks, wind.coefficient[:, None, None] * grad, rtol=1e-14, atol=1e-14)
    assert np.abs(grad - grad.transpose(0, 2, 1)).max() > 1e-2 * np.abs(grad).max()  # not symmetric


def test_definite_jacobians_keep_only_the_drag():
    """definite=True: ∂f/∂x dropped, ∂f/∂v = −c I (symmetric, negative semi-definite)."""
    s, wind = _gusty_system(seed=2)
    s.time = 0.9
    K, D = s.jacobians(definite=True)
    assert np.abs(K.toarray()).max() == 0.0
    np.testing.assert_array_equal(D.toarray(), np.diag(-np.repeat(wind.coefficient, 3)))


def test_no_gust_caches_the_drag_blocks_and_has_no_position_derivative():
    s = pt.ParticleSystem(np.zeros((4, 3)), masses=1.0)
    wind = s.add(Wind(W0, [0.0, 1.0, 2.0, 3.0]))
    acc = JacobianAccumulator(s.n)
    wind.add_jacobians(s.x, s.v, acc, definite=False)
    ((key, _, blocks, _),) = acc.parts()
    assert key == "dfdv" and blocks is wind._D  # the same array every step: nothing allocated
    assert pt.check_derivatives(s).ok


# -- the gust field ----------------------------------------------------------------------------------


@pytest.mark.parametrize("modes", [1, 2, 3, 32, 100])
def test_gust_is_divergence_free(modes):
    g = Gust(1.0, 0.25, 1.0, seed=modes, modes=modes)
    x = np.random.default_rng(0).uniform(-3.0, 3.0, (20_000, 3))
    for t in (0.0, 2.5, 40.0):
        grad = g.gradient(x, t)
        div = np.trace(grad, axis1=1, axis2=2)
        assert np.abs(div).max() <= 1e-14 * np.abs(grad).max() * math.sqrt(modes)
    size = np.linalg.norm(g.wave_vectors, axis=1) * np.linalg.norm(g.amplitudes, axis=1)
    assert np.all(np.abs(np.sum(g.wave_vectors * g.amplitudes, axis=1)) <= 4e-15 * size)  # a_j ⊥ k_j


def test_gust_gradient_is_the_derivative_of_its_velocity():
    """Central differences of u with h = 1e-5 L: truncation (k h)² / 6 ~ 7e-10, rounding ~1e-11."""
    L = 0.4
    g = Gust(1.5, L, 0.8, seed=11)
    x = np.random.default_rng(1).uniform(-2.0, 2.0, (200, 3))
    h = 1e-5 * L
    for t in (0.0, 1.3):
        fd = np.stack([(g.velocity(x + h * e, t) - g.velocity(x - h * e, t)) / (2 * h) for e in np.eye(3)], axis=-1)
        assert relative_error(g.gradient(x, t), fd) <= 1e-8


def test_gust_is_smooth_in_time():
    """∂u/∂t = Σ_j a_j ω_j sin(θ_j) against central differences in t (C∞: no jumps)."""
    g = Gust(1.0, 0.5, 0.3, seed=5)
    x = np.random.default_rng(2).uniform(-1.0, 1.0, (100, 3))
    t, h = 2.0, 1e-6
    theta = x @ g.wave_vectors.T - g.frequencies * t + g.phases
    exact = (np.sin(theta) * g.frequencies) @ g.amplitudes
    fd = (g.velocity(x, t + h) - g.velocity(x, t - h)) / (2 * h)
    assert relative_error(exact, fd) <= 1e-7


def test_gust_spectrum_lies_in_its_bands():
    L, T, m = 0.3, 2.0, 64
    g = Gust(1.0, L, T, seed=9, modes=m)
    k = np.linalg.norm(g.wave_vectors, axis=1) * L / (2 * np.pi)
    w = g.frequencies * T / (2 * np.pi)
    for ratio in (k, w):
        assert ratio.min() >= 2 ** (-BAND / 2) and ratio.max() <= 2 ** (BAND / 2)
    np.testing.assert_allclose(np.linalg.norm(g.amplitudes, axis=1), math.sqrt(6 / m))
    np.testing.assert_allclose(np.sum((g.amplitudes / np.sqrt(6 / m)) ** 2, axis=0), m / 3)  # Σ â_a² = m/3
    assert g.phases.min() >= 0 and g.phases.max() < 2 * np.pi


@pytest.mark.parametrize("seed, modes", [(0, 32), (1, 32), (2, 31), (3, 1), (4, 2), (5, 100)])
def test_gust_rms_of_each_component_is_the_amplitude(seed, modes):
    """Sample mean of u_a² over 200,000 points in a box of 50 length scales and 50 times in 50 periods.

    The modes' cross terms and cos² − 1/2 average out over such a box; their residue and
    the sampling error leave the RMS within 0.3 % of the amplitude in practice (6 seeds
    and mode counts). Tolerance: 2 % on each component's RMS, and 2 % of the amplitude on
    its mean.
    """
    A, L, T = 1.5, 0.2, 0.5
    g = Gust(A, L, T, seed=seed, modes=modes)
    rng = np.random.default_rng(100 + seed)
    x = rng.uniform(0.0, 50 * L, (200_000, 3))
    times = rng.uniform(0.0, 50 * T, 50)
    u = np.concatenate([g.velocity(x[i::50], t) for i, t in enumerate(times)])
    np.testing.assert_allclose(np.sqrt(np.mean(u**2, axis=0)), A, rtol=0.02)
    assert np.abs(u.mean(axis=0)).max() <= 0.02 * A


def test_gust_seed_reproducibility():
    x = np.random.default_rng(3).uniform(-1.0, 1.0, (1000, 3))
    a, b, c = Gust(1.0, 0.5, 1.0, seed=42), Gust(1.0, 0.5, 1.0, seed=42), Gust(1.0, 0.5, 1.0, seed=43)
    for name in ("wave_vectors", "frequencies", "phases", "amplitudes"):
        assert np.array_equal(getattr(a, name), getattr(b, name))
    assert np.array_equal(a.velocity(x, 0.7), b.velocity(x, 0.7))
    assert np.array_equal(a.gradient(x, 0.7), b.gradient(x, 0.7))
    assert np.abs(a.velocity(x, 0.7) - c.velocity(x, 0.7)).max() > 0.5


def test_gust_bits_do_not_depend_on_threads_or_chunks():
    """The modes are summed in order for every point: same bits with 1 thread, or for a sub-array."""
    g = Gust(1.0, 0.5, 1.0, seed=8)
    x = np.random.default_rng(4).uniform(-5.0, 5.0, (3001, 3))
    u, grad = g.velocity(x, 1.1), g.gradient(x, 1.1)
    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        assert np.array_equal(g.velocity(x, 1.1), u) and np.array_equal(g.gradient(x, 1.1), grad)
    finally:
        numba.set_num_threads(threads)
    assert np.array_equal(g.velocity(x[7:300], 1.1), u[7:300])
    assert np.array_equal(g.velocity(x[5], 1.1), u[5])  # a single point (3,)


def test_gust_agrees_with_numpy_trigonometry():
    """The kernels' own cos/sin against NumPy: within 2 ulp of 1 up to |θ| = 1e6."""
    theta = np.concatenate([np.random.default_rng(5).uniform(-r, r, 100_000) for r in (1.0, 1e2, 1e4, 1e6)])
    theta = np.concatenate([theta, np.arange(-40, 41) * (np.pi / 4)])  # the quadrant boundaries
    c, s = _cos_sin_array(theta)
    assert np.abs(c - np.cos(theta)).max() <= 4.5e-16
    assert np.abs(s - np.sin(theta)).max() <= 4.5e-16
    g = Gust(1.0, 0.5, 1.0, seed=6)
    x = np.random.default_rng(6).uniform(-3.0, 3.0, (500, 3))
    K, psi = g.wave_vectors, g.phases - g.frequencies * 2.0
    theta = ((K[:, 0] * x[:, :1] + K[:, 1] * x[:, 1:2]) + K[:, 2] * x[:, 2:]) + psi  # the kernel's order
    np.testing.assert_allclose(g.velocity(x, 2.0), np.cos(theta) @ g.amplitudes, rtol=0, atol=1e-14)
    grad = -np.einsum("km,ma,mb->kab", np.sin(theta), g.amplitudes, g.wave_vectors)
    np.testing.assert_allclose(g.gradient(x, 2.0), grad, rtol=0, atol=1e-13)


def test_zero_amplitude_gust_is_still_air():
    s = pt.ParticleSystem(np.random.default_rng(0).uniform(0, 1, (3, 3)), np.ones((3, 3)))
    s.add(Wind(W0, 2.0, gust=Gust(0.0, 1.0, 1.0)))
    s.time = 0.5
    np.testing.assert_array_equal(s.forces(), 2.0 * (W0 - 1.0) * np.ones((3, 1)))


# -- bad input ---------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda: Wind([1.0, 2.0], 1.0), r"^Wind: velocity must be three finite numbers \(m/s\), got shape \(2,\)$"),
        (lambda: Wind([1.0, np.nan, 0.0], 1.0), r"^Wind: velocity must be .*, got velocity\[1\] = nan$"),
        (lambda: Wind("east", 1.0), r"^Wind: velocity must be three finite numbers \(m/s\), got 'east'$"),
        (lambda: Wind(W0, -0.5), "^Wind: coefficient = -0.5 must be >= 0$"),
        (lambda: Wind(W0, np.inf), "^Wind: coefficient = inf is not finite$"),
        (lambda: Wind(W0, 1.0, gust={"amplitude": 1}), "^Wind: gust must be a Gust or None, got dict$"),
        (lambda: Gust(-1.0, 1.0, 1.0), "^Gust: amplitude = -1 must be >= 0$"),
        (lambda: Gust(1.0, 0.0, 1.0), "^Gust: length_scale = 0 must be > 0$"),
        (lambda: Gust(1.0, 1.0, -2.0), "^Gust: time_scale = -2 must be > 0$"),
        (lambda: Gust(1.0, np.inf, 1.0), "^Gust: length_scale = inf is not finite$"),
        (lambda: Gust("strong", 1.0, 1.0), "^Gust: amplitude must be a real number, got 'strong'$"),
        (lambda: Gust(1.0, 1.0, 1.0, seed=-1), "^Gust: seed = -1 must be >= 0$"),
        (lambda: Gust(1.0, 1.0, 1.0, seed=1.5), "^Gust: seed must be an integer, got 1.5$"),
        (lambda: Gust(1.0, 1.0, 1.0, modes=0), "^Gust: modes = 0 must be >= 1$"),
        (lambda: Gust(1.0, 1.0, 1.0, modes=True), "^Gust: modes must be an integer, got True$"),
        (lambda: Gust(1.0, 1.0, 1.0).velocity(np.zeros((4, 2)), 0.0), r"^Gust.velocity: x must have shape"),
        (lambda: Gust(1.0, 1.0, 1.0).gradient([[0.0, np.nan, 0.0]], 0.0), r"^Gust.gradient: x\[0, 1\] = nan"),
        (lambda: Gust(1.0, 1.0, 1.0).velocity(np.zeros((1, 3)), np.nan), "^Gust.velocity: t = nan is not finite$"),
    ],
)
def test_bad_input_is_refused_in_one_line(make, message):
    with pytest.raises(ValueError, match=message) as info:
        make()
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(
    "coefficient, message",
    [
        ([1.0, 2.0, -3.0, 4.0], r"^Wind: coefficient\[2\] = -3 must be >= 0$"),
        ([1.0, 2.0], r"^Wind: coefficient must be a scalar or have shape \(4,\), got \(2,\)$"),
    ],
)
def test_add_refuses_coefficients_that_do_not_fit(coefficient, message):
    s = pt.ParticleSystem(np.zeros((4, 3)))
    with pytest.raises(ValueError, match=message):
        s.add(Wind(W0, coefficient))
    assert s.terms == []


def test_an_unbound_wind_has_no_time():
    with pytest.raises(ValueError, match="^Wind: the term is not in a system yet"):
        Wind(W0, 1.0, gust=Gust(1.0, 1.0, 1.0)).air_velocity(np.zeros((1, 3)))
