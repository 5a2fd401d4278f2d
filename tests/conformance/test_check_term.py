"""pt.check_term, the conformance test of the term protocol, on every built-in term and on a user's terms."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from user_terms import Morse

import potentia as pt

S, P = 3, 7  # strands x points
ROOTS = np.arange(0, S * P, P)


def _strands(seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Three wavy strands hanging in z, away from every kink; (x, v, pairs, triples)."""
    rng = np.random.default_rng(seed)
    x, pairs, triples = [], [], []
    for s in range(S):
        z = -0.02 * np.arange(P)
        pts = np.stack([0.03 * s + 0.004 * np.sin(7 * z + s), 0.003 * np.cos(5 * z), 0.6 + z], 1)
        x.append(pts + rng.normal(scale=1e-4, size=pts.shape))
        a = s * P
        pairs += [[a + i, a + i + 1] for i in range(P - 1)]
        triples += [[a + i, a + i + 1, a + i + 2] for i in range(P - 2)]
    x = np.concatenate(x)
    return x, rng.normal(scale=0.05, size=x.shape), np.array(pairs), np.array(triples)


def _system(term_of, seed: int = 0) -> tuple[pt.ParticleSystem, pt.Term]:
    """The strands held by springs and bends, with the term under test added last."""
    x, v, pairs, triples = _strands(seed)
    s = pt.ParticleSystem(x, v, masses=1e-4, fixed=ROOTS)
    s.add(pt.Spring(pairs, 50.0, 0.01))
    s.add(pt.BendSpring.at_rest(triples, 1e-3, x))
    term = s.add(term_of(x, pairs, triples))
    return s, term


def _lengths(x, pairs):
    return np.linalg.norm(x[pairs[:, 0]] - x[pairs[:, 1]], axis=1)


def _ball():
    mesh = trimesh.creation.icosphere(subdivisions=3, radius=0.05).apply_translation([0.03, 0.0, 0.42])
    return mesh.vertices, mesh.faces


BUILT_IN = {
    "Spring": lambda x, p, t: pt.Spring(p, 20.0, 0.02, rest_length=0.9 * _lengths(x, p)),
    "ZeroLengthSpring": lambda x, p, t: pt.ZeroLengthSpring(p, 3.0, 0.01),
    "DistanceSquared": lambda x, p, t: pt.DistanceSquared(p, 2.0),
    "Distance": lambda x, p, t: pt.Distance(p, 0.5),
    "PowerLaw": lambda x, p, t: pt.PowerLaw(p, -1.0, -1e-4),
    "BendSpring": lambda x, p, t: pt.BendSpring(t, 2e-3, 0.3),
    "BendDamper": lambda x, p, t: pt.BendDamper(t, 1e-5),
    "Sphere": lambda x, p, t: pt.Sphere([0.03, 0.0, 0.42], 0.05, 200.0, 0.5),
    "Plane": lambda x, p, t: pt.Plane([0.0, 0.0, 0.49], [0.0, 0.0, 1.0], 300.0, 0.2),
    "Gravity": lambda x, p, t: pt.Gravity(),
    "Drag": lambda x, p, t: pt.Drag(1e-4),
    "Wind": lambda x, p, t: pt.Wind([0.5, 0.2, 0.0], 1e-5),
    "MeshCollider": lambda x, p, t: pt.MeshCollider(_ball(), 200.0),
    "HairInteraction": lambda x, p, t: pt.HairInteraction(0.02, 0.1, 1e-3),
    "Constraint": lambda x, p, t: pt.Constraint(
        p[:2], lambda q: np.sqrt(np.sum((q[:, 0] - q[:, 1]) ** 2, axis=-1)) - 0.02, 5.0, 0.01
    ),
    "LennardJones": lambda x, p, t: pt.LennardJones(1e-6, 0.01, cutoff=2.5, exclude=p),
    "AllPairsPowerLaw": lambda x, p, t: pt.AllPairsPowerLaw(-1.0, -1e-6),
}


@pytest.mark.parametrize("name", BUILT_IN)
def test_every_built_in_term_passes(name):
    s, term = _system(BUILT_IN[name])
    report = pt.check_term(term, s)
    assert report.ok, str(report)
    assert report["derivatives"].ok and report["definite blocks"].ok, str(report)


@pytest.mark.parametrize("name", ["Spring", "PowerLaw", "BendSpring", "Sphere", "Plane", "Gravity", "Drag"])
def test_the_terms_with_elements_are_checked_on_the_strand_path(name):
    """Terms that describe themselves take the strand solver's pass, and their records are checked there."""
    s, term = _system(BUILT_IN[name])
    report = pt.check_term(term, s)
    assert report["elements"].ok is True and report["strand and general paths"].ok is True, str(report)


@pytest.mark.parametrize("name", ["Spring", "DistanceSquared", "BendSpring", "BendDamper", "LennardJones"])
def test_terms_that_declare_rigid_invariance_are_checked_for_it(name):
    s, term = _system(BUILT_IN[name])
    assert pt.check_term(term, s)["rigid motion"].ok is True


def test_a_users_radial_pair_gets_the_native_path_and_passes():
    s, term = _system(lambda x, p, t: Morse(p, D=2e-3, a=40.0, r0=0.9 * _lengths(x, p)))
    report = pt.check_term(term, s)
    assert report.ok and report["elements"].ok is True, str(report)
    plan = pt.Simulator(s, 1e-3, "implicit_euler", solver="strands").integrator
    plan.advance(s, 1e-3)
    assert any(t is term for t in plan._plan.native)


class LyingSpring(pt.Term):
    """A user's term whose elements claim a stiffer spring than its own forces: check_term must catch it."""

    def __init__(self, pairs, rest):
        self.inner = pt.Spring(pairs, 10.0, 0.0, rest_length=rest)

    def bind(self, system):
        self.inner.bind(system)

    def energy(self, x, v):
        return self.inner.energy(x, v)

    def add_forces(self, x, v, f):
        self.inner.add_forces(x, v, f)

    def add_jacobians(self, x, v, jac, definite):
        self.inner.add_jacobians(x, v, jac, definite)

    def elements(self, x):
        (r,) = self.inner.elements(x)
        return (pt.terms.elements.RadialPairs(r.k, r.l, r.profile, 2.0 * r.p0, r.p1, r.damping),)


def test_elements_that_do_not_match_the_forces_fail():
    s, term = _system(lambda x, p, t: LyingSpring(p, 0.9 * _lengths(x, p)))
    report = pt.check_term(term, s)
    assert report["elements"].ok is False and report["strand and general paths"].ok is False
    assert not report.ok and "FAIL" in str(report)


class Unsymmetric(pt.Term):
    """A user's term whose 'definite' block is not symmetric."""

    def energy(self, x, v):
        return 0.0

    def add_forces(self, x, v, f):
        pass

    def add_jacobians(self, x, v, jac, definite):
        jac.add_particle_blocks(np.array([1]), dfdx=np.array([[[-1.0, 0.5, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]]]))


def test_unsymmetric_definite_blocks_fail():
    s, term = _system(lambda x, p, t: Unsymmetric())
    assert pt.check_term(term, s)["definite blocks"].ok is False


class FalselyInvariant(pt.Term):
    """A field that declares itself rigid-invariant but is not: U = k |p_0|²/2 about the origin."""

    rigid_invariant = True

    def energy(self, x, v):
        return 0.5 * float(x[1] @ x[1])

    def add_forces(self, x, v, f):
        f[1] -= x[1]

    def add_jacobians(self, x, v, jac, definite):
        jac.add_particle_blocks(np.array([1]), dfdx=-np.eye(3)[None])


def test_a_false_declaration_of_rigid_invariance_fails():
    s, term = _system(lambda x, p, t: FalselyInvariant())
    report = pt.check_term(term, s)
    assert report["derivatives"].ok and report["rigid motion"].ok is False


def test_a_plane_whose_stiffness_changes_mid_run_gives_the_same_answer_on_both_paths():
    """Issue 20: the strand plan read a Plane's stiffness once; now it asks the term on every step."""
    out = {}
    for solver in ("strands", "general"):
        s, plane = _system(BUILT_IN["Plane"])
        s.add(pt.Gravity())
        sim = pt.Simulator(s, 1 / 240, "implicit_euler", solver=solver)
        sim.step(20)
        plane.stiffness = 20.0 * plane.stiffness
        sim.step(40)
        out[solver] = s.x.copy()
    assert np.abs(out["strands"] - out["general"]).max() < 1e-9
    assert np.abs(out["strands"] - _unchanged_plane()).max() > 1e-6  # the change matters


def _unchanged_plane():
    s, _ = _system(BUILT_IN["Plane"])
    s.add(pt.Gravity())
    pt.Simulator(s, 1 / 240, "implicit_euler", solver="strands").step(60)
    return s.x.copy()


def test_a_term_not_in_the_system_is_refused_in_one_line():
    s, _ = _system(BUILT_IN["Gravity"])
    with pytest.raises(ValueError, match="not a term of the system"):
        pt.check_term(pt.Drag(1.0), s)
