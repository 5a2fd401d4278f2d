"""The systems the gradient tests differentiate, each built afresh from its parameters' values."""

from __future__ import annotations

import numpy as np

import potentia as pt

TOL = 1e-13


def chain(values=None, solver="auto"):
    """A damped spring chain of 6 particles under gravity, its first fixed: (simulator, {key: spec})."""
    n = 6
    v = {
        "positions": np.c_[1.1 * np.arange(n), np.zeros(n), 0.05 * np.arange(n) ** 2],
        "velocities": 0.1 * np.random.default_rng(1).normal(size=(n, 3)),
        "masses": np.linspace(0.1, 0.2, n),
        "stiffness": np.linspace(40.0, 60.0, n - 1),
        "damping": np.full(n - 1, 0.3),
        "rest_length": np.full(n - 1, 1.0),
        "acceleration": np.array([0.0, 0.5, -9.81]),
    }
    v.update(values or {})
    s = pt.ParticleSystem(v["positions"], v["velocities"], masses=v["masses"], fixed=[0])
    pairs = np.c_[np.arange(n - 1), np.arange(1, n)]
    spring = s.add(pt.Spring(pairs, stiffness=v["stiffness"], damping=v["damping"], rest_length=v["rest_length"]))
    gravity = s.add(pt.Gravity(v["acceleration"]))
    sim = pt.Simulator(s, 0.02, integrator=pt.ImplicitEuler(solver=solver, newton_tol=TOL))
    specs = {"positions": "positions", "velocities": "velocities", "masses": "masses",
             "stiffness": (spring, "stiffness"), "damping": (spring, "damping"),
             "rest_length": (spring, "rest_length"), "acceleration": (gravity, "acceleration")}  # fmt: skip
    return sim, specs, v


P = 32
_S = np.linspace(0.0, 1.0, P)
CURVE = np.c_[0.05 * _S, 0.005 * np.sin(3 * _S), -0.005 * _S**2]
MATERIAL = pt.StrandMaterial(young_modulus=1e8, radius=1e-4, damping_ratio=0.3)
SPHERE_RADIUS = 0.01


def hair(values=None, solver="auto"):
    """A strand of 32 points (bend springs), its root driven by a RigidMotion, resting on a moving Sphere."""
    st = pt.strands(CURVE[None], MATERIAL, model="bend-spring")
    v = {
        "positions": st.positions,
        "velocities": np.zeros((P, 3)),
        "masses": st.masses,
        "root_translations": np.array([[0, 0, 0], [2e-4, 0, 1e-4], [0.0, 2e-4, 0]]),
        "root_rotations": np.array([[0, 0, 0], [0, 0, 0.01], [0.005, 0, 0.005]]),
        "sphere_translations": np.array([[0, 0, 0], [0, 0, 1e-4]]),
        "sphere_rotations": np.array([[0, 0, 0], [0, 0.02, 0]]),
    }
    v.update(values or {})
    s = pt.ParticleSystem(v["positions"], v["velocities"], v["masses"], st.fixed)
    terms = [s.add(t) for t in st.terms]
    root = pt.RigidMotion([0.0, 0.01, 0.02], v["root_translations"], v["root_rotations"])
    s.drive(np.arange(2), root)
    center = CURVE[-4] - np.array([0.0, 0.0, SPHERE_RADIUS - 1e-4])
    carrier = pt.RigidMotion([0.0, 0.02], v["sphere_translations"], v["sphere_rotations"])
    sphere = s.add(pt.Sphere(center, SPHERE_RADIUS, stiffness=v.get("sphere_stiffness", 2.0), damping=1e-4,
                             motion=carrier))  # fmt: skip
    sim = pt.Simulator(s, 1e-3, integrator=pt.ImplicitEuler(solver=solver, newton_tol=TOL, max_newton=40))
    bend = next(t for t in terms if isinstance(t, pt.BendSpring))
    if "bend_stiffness" in v:
        bend.set_parameter("stiffness", v["bend_stiffness"])
    specs = {"positions": "positions", "velocities": "velocities", "masses": "masses",
             "root_translations": (root, "translations"), "root_rotations": (root, "rotations"),
             "sphere_translations": (carrier, "translations"), "sphere_rotations": (carrier, "rotations"),
             "bend_stiffness": (bend, "stiffness"), "sphere_stiffness": (sphere, "stiffness")}  # fmt: skip
    v["sphere_stiffness"] = sphere.get_parameter("stiffness")
    v["bend_stiffness"] = bend.get_parameter("stiffness")
    return sim, specs, v


def cluster(values=None, solver="auto"):
    """Seven Lennard-Jones atoms near their minimum, every pair inside the (shifted) cutoff."""
    rng = np.random.default_rng(3)
    base = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0], [1, 0, 1], [0, 1, 1]]) * 1.12
    v = {"positions": base + 0.03 * rng.normal(size=(7, 3)), "velocities": 0.05 * rng.normal(size=(7, 3)),
         "masses": np.linspace(1.0, 1.5, 7), "epsilon": np.array(1.0), "sigma": np.array(1.0)}  # fmt: skip
    v.update(values or {})
    s = pt.ParticleSystem(v["positions"], v["velocities"], masses=v["masses"])
    lj = s.add(pt.LennardJones(epsilon=float(v["epsilon"]), sigma=float(v["sigma"]), cutoff=6.0, shift=True))
    sim = pt.Simulator(s, 0.01, integrator=pt.ImplicitEuler(solver=solver, newton_tol=TOL))
    specs = {"positions": "positions", "velocities": "velocities", "masses": "masses", "epsilon": (lj, "epsilon"),
             "sigma": (lj, "sigma")}  # fmt: skip
    return sim, specs, v


SOFT = {"young_modulus": 1e5, "radius": 1e-4, "damping_ratio": 0.3, "bend_damping": 1e-3, "density": 1320.0}


def material(values=None, solver="auto"):
    """A soft strand of 32 points built by pt.strands from a StrandMaterial, its root driven."""
    v = {key: np.array(value) for key, value in SOFT.items()}
    v.update(values or {})
    mat = pt.StrandMaterial(**{key: float(value) for key, value in v.items()})
    s = pt.strands(CURVE[None], mat, model="bend-spring").system()
    s.drive(np.arange(2), pt.RigidMotion([0.0, 0.01], [[0, 0, 0], [1e-4, 0, 1e-4]]))
    sim = pt.Simulator(s, 1e-3, integrator=pt.ImplicitEuler(solver=solver, newton_tol=TOL, max_newton=40))
    return sim, {key: (mat, key) for key in SOFT}, v
