"""Colliders carried by a RigidMotion: exact derivatives, relative damping, carrying, and the static path."""

from __future__ import annotations

import numpy as np
import pytest

import potentia as pt
from potentia.motion import RigidMotion

TIMES = np.array([0.0, 0.4, 1.0, 1.5])
# times before, inside each interval, at a key and after the last
EVALUATION_TIMES = [-0.3, 0.25, 0.4, 0.77, 1.2, 2.0]


def _motion(seed=0):
    """Translation and rotation about an off-origin centre, keys about a radian apart."""
    rng = np.random.default_rng(seed)
    return RigidMotion(TIMES, rng.normal(scale=0.3, size=(4, 3)), rng.normal(size=(4, 3)), center=[0.1, -0.2, 0.3])


def _cloud(seed=0, n=60):
    rng = np.random.default_rng(seed)
    return rng.uniform(-1.2, 1.2, (n, 3)), rng.normal(size=(n, 3))


def _plane(motion, damping=3.0):
    return pt.Plane([0.0, 0.0, 0.1], [0.2, 0.3, 1.0], 50.0, damping, motion=motion)


def _sphere(motion, damping=2.0):
    return pt.Sphere([0.2, 0.1, 0.0], 0.9, 40.0, damping, motion=motion)


def _inside(term, x):
    """Which particles are in contact (C < 0) at the system's time."""
    return term.gap(x) < 0 if isinstance(term, pt.Plane) else term.distance(x) < term.radius


@pytest.mark.parametrize("make", [_plane, _sphere], ids=["Plane", "Sphere"])
@pytest.mark.parametrize("damping", [0.0, 2.5])
@pytest.mark.parametrize("t", EVALUATION_TIMES)
def test_moving_collider_derivatives_are_exact(make, damping, t):
    """check_derivatives: ∂f/∂x (with the −(∂f/∂v)[ω]× of the moving surface) and ∂f/∂v; f = −∇U when undamped."""
    x, v = _cloud(5, n=30)
    s = pt.ParticleSystem(x, v)
    term = s.add(make(_motion(), damping))
    s.time = t
    assert 5 <= _inside(term, x).sum() < len(x)  # some particles in contact, some not
    report = pt.check_derivatives(s)
    assert report.ok, str(report)
    row = report.rows[0]
    # a damped moving surface pushes a particle at rest: that force is not −∇U, and is not compared
    assert np.isnan(row.force) == (damping > 0)
    assert term.has_potential == (damping == 0)


@pytest.mark.parametrize("make", [_plane, _sphere], ids=["Plane", "Sphere"])
@pytest.mark.parametrize("t", [0.25, 0.77, 1.2])
def test_definite_blocks_are_symmetric_negative_semidefinite(make, t):
    x, v = _cloud(2)
    s = pt.ParticleSystem(x, v)
    s.add(make(_motion(), 2.5))
    s.time = t
    K, D = (J.toarray() for J in s.jacobians(definite=True))
    Ke, _ = (J.toarray() for J in s.jacobians())
    for J in (K, D):
        assert np.array_equal(J, J.T)
        assert np.linalg.eigvalsh(J).max() <= 1e-12 * np.abs(J).max()
    assert np.abs(K - Ke).max() > 1e-3 * np.abs(K).max()  # the exact ∂f/∂x is not symmetric


def test_moving_geometry_follows_the_motion():
    """A floor z = 0 turned a quarter turn about x (through the origin) and lifted: its normal is −y."""
    m = RigidMotion([0.0, 1.0], [[0, 0, 0], [0, 0, 0.5]], [[0, 0, 0], [np.pi / 2, 0, 0]])
    s = pt.ParticleSystem([[0.0, -1.0, 0.5], [0.0, 2.0, 0.5], [0.3, 0.0, 0.0]])
    plane = s.add(pt.Plane([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], 1.0, motion=m))
    sphere = s.add(pt.Sphere([0.0, 0.0, 1.0], 0.5, 1.0, motion=m))
    s.time = 0.0
    assert np.allclose(plane.gap(s.x), [0.5, 0.5, 0.0], atol=1e-15)
    assert np.allclose(sphere.distance(s.x), np.linalg.norm(s.x - [0, 0, 1], axis=1), atol=1e-15)
    s.time = 3.0  # held at the last key: n = (0, −1, 0), point (0, 0, 0.5); centre (0, −1, 0.5)
    assert np.allclose(plane.gap(s.x), [1.0, -2.0, -0.0], atol=1e-15)
    assert np.allclose(sphere.distance(s.x), np.linalg.norm(s.x - [0, -1, 0.5], axis=1), atol=1e-15)
    assert np.array_equal(plane.point, [0, 0, 0]) and np.array_equal(sphere.center, [0, 0, 1])  # the rest geometry


def test_a_particle_resting_on_a_rising_floor_is_carried_along():
    """A floor keyed on the line z = u t (u = 0.2 m/s) lifts a resting particle with it.

    In the steady state the contact's damping sees no relative velocity, so the particle
    rides at the floor's height less its static sink m g / ks, at the floor's speed: to
    within 1 % of the sink (6e-4 of it here) and 1e-3 of the speed, from 0.5 s on, once
    the start-up transient (critical damping, ω = √(ks/m) = 316 rad/s) has decayed.
    """
    times = np.linspace(0.0, 3.0, 31)
    u = 0.2
    floor = RigidMotion(times, times[:, None] * np.array([0.0, 0.0, u]))
    mass, g, ks = 0.01, 9.81, 1e3
    sink = mass * g / ks
    for integrator in ("implicit_euler", "symplectic_euler"):
        s = pt.ParticleSystem([[0.3, -0.1, -sink]], masses=mass)
        s.add(pt.Plane([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], ks, 2 * np.sqrt(ks * mass), motion=floor))
        s.add(pt.Gravity((0.0, 0.0, -g)))
        sim = pt.Simulator(s, dt=1e-3, integrator=integrator)
        for _ in range(25):
            sim.step(100)
            t = s.time
            _, T, _, V = floor.at(t)
            if t >= 0.5:
                assert abs(s.x[0, 2] - (T[2] - sink)) <= 0.01 * sink, (integrator, t)
                assert abs(s.v[0, 2] - V[2]) <= 1e-3 * u, (integrator, t)
        assert s.x[0, 2] > 0.49 and np.array_equal(s.x[0, :2], [0.3, -0.1])  # lifted by 0.5 m, not pushed sideways


@pytest.mark.parametrize("make", [_plane, _sphere], ids=["Plane", "Sphere"])
def test_damping_acts_on_the_velocity_relative_to_the_surface(make):
    """Co-moving with the surface (v = V + ω × (p − c − T)): no damping force; at rest: −kd ∇C ∇C·(0 − v_s)."""
    m = _motion(3)
    x, _ = _cloud(4)
    t = 0.77
    R, T, omega, V = m.at(t)
    v_surface = V + np.cross(omega, x - m.center - T)
    forces = {}
    for kd in (0.0, 2.5):
        s = pt.ParticleSystem(x)
        term = s.add(make(m, kd))
        s.time = t
        inside = _inside(term, x)
        forces[kd] = {"co-moving": s.forces(v=v_surface), "at rest": s.forces(v=np.zeros_like(x))}
    assert inside.sum() >= 5
    co_moving = forces[2.5]["co-moving"] - forces[0.0]["co-moving"]
    assert np.abs(co_moving).max() <= 1e-12 * np.abs(forces[0.0]["co-moving"]).max()
    damping = forces[2.5]["at rest"] - forces[0.0]["at rest"]
    # ∇C at the moving surface: n(t) for the plane, u = (p − centre(t)) / |p − centre(t)| for the sphere
    if make is _plane:
        n = R @ term.normal
        grad = np.broadcast_to(n, x.shape)
    else:
        c = m.apply(term.center[None], t)[0][0]
        grad = (x - c) / np.linalg.norm(x - c, axis=1)[:, None]
    expected = np.where(inside[:, None], -2.5 * grad * np.sum(grad * (0.0 - v_surface), axis=1)[:, None], 0.0)
    assert np.abs(damping).max() > 0.1 * np.abs(forces[0.0]["at rest"]).max()
    assert np.allclose(damping, expected, rtol=0, atol=1e-12 * np.abs(expected).max())


def test_a_spinning_sphere_damps_nothing_at_rest():
    """A sphere turning about its own centre moves no point of its surface along the normal: frictionless."""
    c = np.array([0.2, -0.1, 0.4])
    spin = RigidMotion([0.0, 1.0, 2.0], rotations=[[0, 0, 0], [0.5, 1.0, -2.0], [1.0, 2.0, -4.0]], center=c)
    x, _ = _cloud(5)
    x = c + 0.9 * (x - c)
    s0, s1 = pt.ParticleSystem(x), pt.ParticleSystem(x)
    t0 = s0.add(pt.Sphere(c, 1.0, 40.0, 0.0, motion=spin))
    s1.add(pt.Sphere(c, 1.0, 40.0, 2.5, motion=spin))
    s0.time = s1.time = 1.3
    assert (t0.distance(x) < 1.0).sum() >= 10 and np.linalg.norm(spin.at(1.3)[2]) > 1.0
    assert np.allclose(s1.forces(), s0.forces(), rtol=0, atol=1e-12 * np.abs(s0.forces()).max())


@pytest.mark.parametrize("make", [_plane, _sphere], ids=["Plane", "Sphere"])
def test_an_identity_motion_is_bit_identical_to_a_static_collider(make):
    x, v = _cloud(6)
    results = []
    for motion in (None, RigidMotion([0.0, 1.0, 2.0]), RigidMotion([0.5], center=[1.0, 2.0, 3.0])):
        s = pt.ParticleSystem(x, v)
        term = s.add(make(motion))
        s.time = 0.7
        K, D = s.jacobians()
        Kd, Dd = s.jacobians(definite=True)
        results.append([s.potential_energy(), s.forces(), K.toarray(), D.toarray(), Kd.toarray(), Dd.toarray()])
        assert term.motion is motion and term.has_potential == (motion is None)
    for other in results[1:]:
        for a, b in zip(results[0], other, strict=True):
            assert np.array_equal(a, b)


def test_static_colliders_keep_their_formulas():
    """motion=None: f = −(ks C + kd n·v) n and f = −(ks (r − R) + kd u·v) u while inside, the attributes as before."""
    x, v = _cloud(7)
    n0 = np.array([0.2, 0.3, 1.0]) / np.linalg.norm([0.2, 0.3, 1.0])
    s = pt.ParticleSystem(x, v)
    plane = s.add(_plane(None))
    C = (x - [0.0, 0.0, 0.1]) @ n0
    f = np.where((C < 0)[:, None], -(50.0 * C + 3.0 * (v @ n0))[:, None] * n0, 0.0)
    assert np.allclose(s.forces(terms=[plane]), f, rtol=0, atol=1e-13)
    sphere = s.add(_sphere(None))
    d = x - [0.2, 0.1, 0.0]
    r = np.linalg.norm(d, axis=1)
    u = d / r[:, None]
    f = np.where((r < 0.9)[:, None], -(40.0 * (r - 0.9) + 2.0 * np.sum(u * v, axis=1))[:, None] * u, 0.0)
    assert np.allclose(s.forces(terms=[sphere]), f, rtol=0, atol=1e-13)
    assert plane.motion is None and sphere.motion is None
    assert np.array_equal(plane.normal, n0) and np.array_equal(sphere.center, [0.2, 0.1, 0.0])
    coefficients = (plane.stiffness, plane.damping, sphere.radius, sphere.stiffness, sphere.damping)
    assert coefficients == (50.0, 3.0, 0.9, 40.0, 2.0)


@pytest.mark.parametrize("cls", [pt.Plane, pt.Sphere])
def test_motion_must_be_a_rigid_motion(cls):
    args = ([0, 0, 0], [0, 0, 1], 1.0) if cls is pt.Plane else ([0, 0, 0], 1.0, 1.0)
    message = f"{cls.__name__}: motion must be a potentia.RigidMotion or None, got dict"
    with pytest.raises(ValueError, match=message):
        cls(*args, motion={"times": [0.0]})
