"""∂f/∂θ of every built-in term's parameters against central differences, and the protocol's set/get and errors."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

import potentia as pt
from potentia.terms.parameters import contract, contract_masses, parameter_jacobian

S, P = 3, 7  # strands x points
ROOTS = np.arange(0, S * P, P)


def _strands(seed: int):
    """Three wavy strands hanging in z, moving at random: (x, v, pairs, triples, strands)."""
    rng = np.random.default_rng(seed)
    x, pairs, triples = [], [], []
    for s in range(S):
        z = -0.02 * np.arange(P)
        pts = np.stack([0.03 * s + 0.004 * np.sin(7 * z + s + seed), 0.003 * np.cos(5 * z + seed), 0.6 + z], 1)
        x.append(pts + rng.normal(scale=1e-4, size=pts.shape))
        a = s * P
        pairs += [[a + i, a + i + 1] for i in range(P - 1)]
        triples += [[a + i, a + i + 1, a + i + 2] for i in range(P - 2)]
    x = np.concatenate(x)
    strands = [np.arange(s * P, (s + 1) * P) for s in range(S)]
    return x, rng.normal(scale=0.05, size=x.shape), np.array(pairs), np.array(triples), strands


def _lengths(x, pairs):
    return np.linalg.norm(x[pairs[:, 0]] - x[pairs[:, 1]], axis=1)


#: Every built-in term with parameters, made for the strands (x, pairs, triples, strands); the coefficients vary
#: from element to element so that a derivative given to the wrong entry is seen.
TERMS = {
    "Spring": lambda x, p, t, s: pt.Spring(
        p,
        np.linspace(10, 30, len(p)),
        np.linspace(0.01, 0.03, len(p)),
        rest_length=np.linspace(0.8, 1.1, len(p)) * _lengths(x, p),
    ),
    "ZeroLengthSpring": lambda x, p, t, s: pt.ZeroLengthSpring(p, np.linspace(1, 3, len(p)), 0.01),
    "DistanceSquared": lambda x, p, t, s: pt.DistanceSquared(p, np.linspace(-1, 2, len(p))),
    "Distance": lambda x, p, t, s: pt.Distance(p, np.linspace(0.2, 0.5, len(p))),
    "PowerLaw": lambda x, p, t, s: pt.PowerLaw(p, np.linspace(-1.5, 2.5, len(p)), -1e-4),
    "Gravity": lambda x, p, t, s: pt.Gravity((0.3, -0.2, -9.81)),
    "Drag": lambda x, p, t, s: pt.Drag(np.linspace(1e-4, 3e-4, len(x))),
    "BendSpring": lambda x, p, t, s: pt.BendSpring(t, np.linspace(1e-3, 3e-3, len(t)), np.linspace(0.1, 0.5, len(t))),
    "BendDamper": lambda x, p, t, s: pt.BendDamper(t, np.linspace(1e-5, 3e-5, len(t))),
    "Sphere": lambda x, p, t, s: pt.Sphere([0.03, 0.0, 0.47], 0.05, 200.0, 0.5),
    "moving Sphere": lambda x, p, t, s: pt.Sphere([0.03, 0.0, 0.47], 0.05, 200.0, 0.5, motion=_turning()),
    "Plane": lambda x, p, t, s: pt.Plane([0.0, 0.0, 0.5], [0.1, 0.0, 1.0], 300.0, 0.2),
    "moving Plane": lambda x, p, t, s: pt.Plane([0.0, 0.0, 0.5], [0.1, 0.0, 1.0], 300.0, 0.2, motion=_turning()),
    "MeshCollider": lambda x, p, t, s: pt.MeshCollider(_ball(), 200.0, 0.3, cell_size=0.004),
    "LennardJones": lambda x, p, t, s: pt.LennardJones(1e-6, 0.01, cutoff=0.03, exclude=p),
    "shifted LennardJones": lambda x, p, t, s: pt.LennardJones(1e-6, 0.012, cutoff=0.03, shift=True, skin=0.01),
    "Wind": lambda x, p, t, s: pt.Wind([0.5, 0.2, 0.0], np.linspace(1e-5, 3e-5, len(x))),
    "gusty Wind": lambda x, p, t, s: pt.Wind([0.5, 0.2, 0.0], 2e-5, gust=pt.Gust(1.0, 0.05, 0.5, seed=3)),
    "HairInteraction": lambda x, p, t, s: pt.HairInteraction(0.02, 0.1, 1e-3),
    "AllPairsPowerLaw": lambda x, p, t, s: pt.AllPairsPowerLaw(-1.0, -1e-6, np.linspace(1.0, 2.0, len(x))),
    "Constraint": lambda x, p, t, s: pt.Constraint(
        p[:4], lambda q: np.sqrt(np.sum((q[:, 0] - q[:, 1]) ** 2, axis=-1)) - 0.015, np.linspace(3, 5, 4), 0.01
    ),
    "ElasticRod": lambda x, p, t, s: pt.ElasticRod(
        s, pt.StrandMaterial(radius=1e-3), rest=_bent(x), straight_radius=1.0
    ),
}


def _turning():
    """A motion that turns and moves its body at t = 0 (the systems' time)."""
    return pt.RigidMotion([-1.0, 1.0], [[0, 0, -0.01], [0, 0, 0.01]], [[0, 0, -0.3], [0, 0, 0.3]], center=[0.0, 0, 0.5])


def _ball():
    mesh = trimesh.creation.icosphere(subdivisions=3, radius=0.05).apply_translation([0.03, 0.0, 0.47])
    return mesh.vertices, mesh.faces


def _bent(x):
    """A rest shape near x, curled differently: every bend and twist of x is away from its rest value."""
    z = x[:, 2] - 0.6
    return x + np.stack([0.003 * np.cos(40 * z), 0.003 * np.sin(40 * z), 0.0 * z], 1)


def _system(name: str, seed: int):
    x, v, pairs, triples, strands = _strands(seed)
    s = pt.ParticleSystem(x, v, masses=np.linspace(1e-4, 2e-4, len(x)), fixed=ROOTS)
    s.add(pt.Spring(pairs, 50.0, 0.01))
    return s, s.add(TERMS[name](x, pairs, triples, strands))


@pytest.mark.parametrize("seed", [1, 2])
@pytest.mark.parametrize("name", TERMS)
def test_parameter_derivatives_match_differences(name, seed):
    s, term = _system(name, seed)
    report = pt.check_term(term, s, seed=seed)
    check = report["parameters"]
    assert check.ok is True, str(report)
    assert all(p in check.detail for p in term.parameters)


@pytest.mark.parametrize("name", TERMS)
def test_set_parameter_round_trip(name):
    s, term = _system(name, 1)
    f0 = s.forces(terms=[term])
    for p in term.parameters:
        theta = term.get_parameter(p)
        assert theta is not term.get_parameter(p)  # a copy
        changed = theta * 1.1 + 0.01
        term.set_parameter(p, changed)
        np.testing.assert_array_equal(term.get_parameter(p), changed)
        if not np.array_equal(changed, theta):
            assert not np.array_equal(s.forces(terms=[term]), f0)
        term.set_parameter(p, theta)
    np.testing.assert_array_equal(s.forces(terms=[term]), f0)


#: Terms that couple the strands to each other: the strand solver declines them.
ACROSS_STRANDS = {"LennardJones", "shifted LennardJones", "AllPairsPowerLaw"}


@pytest.mark.parametrize(
    ("name", "solver"), [(n, "general") for n in TERMS] + [(n, "strands") for n in TERMS if n not in ACROSS_STRANDS]
)
def test_every_path_reads_the_new_values(name, solver):
    """A solver that stepped at the old values steps at the new ones as a solver that never saw the old."""
    from potentia.integrators.implicit import ImplicitEuler

    s, term = _system(name, 1)
    fresh, twin = _system(name, 1)
    stepped = ImplicitEuler(solver=solver)
    stepped.advance(s, 1e-4)  # plans and caches made at the old values
    s.time = 0.0  # advance leaves the system at the time of its last evaluation
    for p in term.parameters:
        new = term.get_parameter(p) * 1.05 + 0.001
        term.set_parameter(p, new)
        twin.set_parameter(p, new)
    a = stepped.advance(s, 1e-4)
    b = ImplicitEuler(solver=solver).advance(fresh, 1e-4)
    for u, w in zip(a, b, strict=True):
        np.testing.assert_array_equal(u, w)


def test_set_parameter_is_the_constructor():
    """A spring set to new values exerts the forces of a spring made with them, to the bit."""
    x, v, pairs, _, _ = _strands(3)
    k, c, L = np.linspace(5, 9, len(pairs)), np.linspace(0.1, 0.2, len(pairs)), 0.9 * _lengths(x, pairs)
    a, b = pt.ParticleSystem(x, v), pt.ParticleSystem(x, v)
    spring = a.add(pt.Spring(pairs, 1.0, 0.0, rest_length=1.0))
    b.add(pt.Spring(pairs, k, c, rest_length=L))
    for name, value in (("stiffness", k), ("damping", c), ("rest_length", L)):
        spring.set_parameter(name, value)
    np.testing.assert_array_equal(a.forces(), b.forces())
    for J, K in zip(a.jacobians(definite=True), b.jacobians(definite=True), strict=True):
        np.testing.assert_array_equal(J.toarray(), K.toarray())


def test_a_wrong_derivative_fails_the_check():
    class Off(pt.Spring):
        def parameter_derivatives(self, name, x, v):
            elements, D = super().parameter_derivatives(name, x, v)
            return elements, D * (1.0 + 1e-4 * (name == "damping"))

    x, v, pairs, _, _ = _strands(1)
    s = pt.ParticleSystem(x, v, fixed=ROOTS)
    term = s.add(Off(pairs, 20.0, 0.02))
    check = pt.check_term(term, s)["parameters"]
    assert check.ok is False and "damping" in check.detail


def test_jacobian_and_contraction_agree():
    s, term = _system("Spring", 2)
    w = np.random.default_rng(0).normal(size=s.x.shape)
    for p in term.parameters:
        J = parameter_jacobian(term, p, s.x, s.v)
        assert J.shape == (3 * s.n, term.get_parameter(p).size)
        np.testing.assert_allclose(contract(term, p, s.x, s.v, w), J.T @ w.ravel(), rtol=1e-13, atol=1e-300)


def test_gravity_mass_derivatives_match_rebuilt_systems():
    x, v, pairs, _, _ = _strands(1)
    m = np.linspace(1e-4, 2e-4, len(x))
    g = (0.3, -0.2, -9.81)

    def forces(masses):
        s = pt.ParticleSystem(x, v, masses=masses)
        return s.add(pt.Gravity(g)), s.forces()

    gravity, _ = forces(m)
    assert gravity.uses_masses
    elements, D = gravity.mass_derivatives(x, v)
    for j in (0, 5, 20):
        h = 1e-6 * m[j]
        up, down = m.copy(), m.copy()
        up[j] += h
        down[j] -= h
        numeric = (forces(up)[1] - forces(down)[1]) / (2 * h)
        exact = np.zeros_like(numeric)
        exact[elements[j]] = D[j]
        np.testing.assert_allclose(exact, numeric, rtol=1e-8, atol=1e-8)


def test_the_masses_contraction_sums_the_terms_that_read_them():
    s, gravity = _system("Gravity", 1)
    s.add(pt.Gravity((0.0, 1.0, 0.0)))
    w = np.random.default_rng(1).normal(size=s.x.shape)
    np.testing.assert_allclose(contract_masses(s.terms, s.x, s.v, w), w @ np.array([0.3, 0.8, -9.81]), rtol=1e-14)


def test_terms_that_do_not_read_masses_have_no_mass_derivatives():
    s, term = _system("Spring", 1)
    assert not term.uses_masses
    elements, D = term.mass_derivatives(s.x, s.v)
    assert elements.shape == (s.n, 0) and D.shape == (s.n, 0, 3)


# -- errors ------------------------------------------------------------------------------------------------------
def test_unknown_parameter_is_named():
    s, term = _system("Spring", 1)
    for call in (lambda: term.get_parameter("k"), lambda: term.set_parameter("k", 1.0),
                 lambda: term.parameter_derivatives("k", s.x, s.v)):  # fmt: skip
        with pytest.raises(ValueError, match=r"^Spring: no parameter 'k' to differentiate; it has stiffness, damping, "
                                             r"rest_length$"):  # fmt: skip
            call()


@pytest.mark.parametrize(
    ("values", "message"),
    [
        (np.ones(3), r"^Spring: stiffness must have shape \(18,\) \(as get_parameter gives it\), got \(3,\)$"),
        (1.0, r"^Spring: stiffness must have shape \(18,\) \(as get_parameter gives it\), got \(\)$"),
        (np.r_[np.ones(17), np.nan], r"^Spring: stiffness\[17\] = nan is not finite$"),
        (np.r_[np.ones(17), -1.0], r"^Spring: stiffness\[17\] = -1 must be >= 0$"),
        ("stiff", r"^Spring: stiffness must be numbers of shape \(18,\): could not convert"),
    ],
)
def test_bad_values_are_refused_in_one_line(values, message):
    s, term = _system("Spring", 1)
    before = term.get_parameter("stiffness")
    with pytest.raises(ValueError, match=message) as info:
        term.set_parameter("stiffness", values)
    assert "\n" not in str(info.value)
    np.testing.assert_array_equal(term.get_parameter("stiffness"), before)  # nothing changed


def test_a_scalar_parameter_is_named_without_an_index():
    s, term = _system("LennardJones", 1)
    with pytest.raises(ValueError, match=r"^LennardJones: sigma = 0 must be > 0$"):
        term.set_parameter("sigma", 0.0)
    with pytest.raises(ValueError, match=r"^LennardJones: epsilon = inf is not finite$"):
        term.set_parameter("epsilon", np.inf)
    s, term = _system("Sphere", 1)
    with pytest.raises(ValueError, match=r"^Sphere: damping = -1 must be >= 0$"):
        term.set_parameter("damping", -1.0)


def test_a_vector_parameter_takes_no_number():
    s, term = _system("Gravity", 1)
    with pytest.raises(ValueError, match=r"^Gravity: acceleration must have shape \(3,\)"):
        term.set_parameter("acceleration", 9.81)


def test_a_user_term_listing_a_parameter_is_told_what_to_override():
    class Pull(pt.Term):
        parameters = ("strength",)
        strength = 2.0

        def energy(self, x, v):
            return 0.0

        def add_forces(self, x, v, f):
            f[:, 0] += self.strength

    s = pt.ParticleSystem(np.zeros((2, 3)))
    term = s.add(Pull())
    assert term.get_parameter("strength") == 2.0
    with pytest.raises(NotImplementedError, match="does not override parameter_derivatives"):
        term.parameter_derivatives("strength", s.x, s.v)
    with pytest.raises(NotImplementedError, match="does not override set_parameter"):
        term.set_parameter("strength", 1.0)


def test_a_parameter_unknown_before_the_system_is_said_so():
    with pytest.raises(ValueError, match=r"^Drag: coefficient is not known until the term is added to a system$"):
        pt.Drag(0.1).get_parameter("coefficient")


def test_mass_derivatives_that_are_not_provided_are_refused_in_one_line():
    s, term = _system("HairInteraction", 1)
    assert term.uses_masses
    with pytest.raises(NotImplementedError, match=r"^HairInteraction: the derivatives of its forces with respect to the "
                                                  r"masses .* are not provided; [^\n]*$"):  # fmt: skip
        term.mass_derivatives(s.x, s.v)

    class Heavy(pt.Term):
        uses_masses = True

    with pytest.raises(NotImplementedError, match="declares uses_masses but does not override mass_derivatives"):
        Heavy().mass_derivatives(s.x, s.v)
