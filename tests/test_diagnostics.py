"""pt.check_derivatives passes correct terms and catches wrong ones."""

from __future__ import annotations

import numpy as np
from finite_differences import spread_points

import potentia as pt


class WrongAnchor(pt.Term):
    """U = k/2 |p_0 − c|², with a deliberately wrong force (a factor 2) and Jacobian (sign)."""

    def __init__(self, k):
        self.k, self.i, self.c = k, np.array([0]), np.zeros(3)

    def energy(self, x, v):
        return 0.5 * self.k * np.sum((x[0] - self.c) ** 2)

    def add_forces(self, x, v, f):
        f[0] -= 2.0 * self.k * (x[0] - self.c)

    def add_jacobians(self, x, v, jac, definite):
        jac.add_particle_blocks(self.i, dfdx=self.k * np.eye(3)[None])


class RightAnchor(WrongAnchor):
    def add_forces(self, x, v, f):
        f[0] -= self.k * (x[0] - self.c)

    def add_jacobians(self, x, v, jac, definite):
        jac.add_particle_blocks(self.i, dfdx=-self.k * np.eye(3)[None])


def system(rng, n=5):
    s = pt.ParticleSystem(spread_points(rng, n) + 0.5, rng.normal(size=(n, 3)))
    s.add(pt.Spring([[0, 1], [1, 2]], 3.0, 0.2))
    s.add(pt.BendSpring([[0, 1, 2]], 1.0))
    s.add(pt.Drag(0.1))
    return s


def test_passes_built_in_and_correct_user_terms_and_prints_a_table():
    s = system(np.random.default_rng(0))
    s.add(RightAnchor(2.0))
    report = pt.check_derivatives(s)
    assert report.ok
    assert [r.term for r in report.rows] == ["Spring", "BendSpring", "Drag", "RightAnchor"]
    table = str(report)
    assert "f vs −∇U" in table and table.count(" ok") == 4
    assert np.isnan(report.rows[2].force)  # Drag has no potential


def test_fails_on_a_wrong_user_term_and_names_it():
    s = system(np.random.default_rng(1))
    s.add(WrongAnchor(2.0))
    report = pt.check_derivatives(s)
    assert not report.ok
    bad = report.rows[-1]
    assert bad.term == "WrongAnchor" and not bad.ok
    assert bad.force > 0.1 and bad.dfdx > 0.1
    assert all(r.ok for r in report.rows[:-1])
    assert "FAIL" in str(report)


def test_large_systems_are_checked_along_random_directions():
    rng = np.random.default_rng(2)
    n = 300  # 900 degrees of freedom > FULL_CHECK_LIMIT
    x = np.cumsum(rng.normal(scale=0.1, size=(n, 3)), axis=0)
    s = pt.ParticleSystem(x, rng.normal(size=(n, 3)))
    pairs = np.stack([np.arange(n - 1), np.arange(1, n)], 1)
    s.add(pt.Spring(pairs, 10.0, 0.3, rest_length=0.12))
    s.add(WrongAnchor(1.0))
    report = pt.check_derivatives(s, x=x * 1.01)
    assert report.rows[0].ok and not report.rows[1].ok


def test_a_contact_exactly_at_its_threshold_is_named_not_failed():
    """Issue 20: a particle exactly on a plane sits on the penalty's kink; the differences straddle it."""
    x = np.array([[0.0, 0.0, 0.0], [0.3, 0.1, 0.5], [0.2, -0.4, 0.9]])
    s = pt.ParticleSystem(x)
    s.add(pt.Plane([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], 100.0))
    report = pt.check_derivatives(s)
    (row,) = report.rows
    assert row.ok and np.isnan(row.dfdx) and "kink" in row.note and "note:" in str(report)
    s.x = x + [0.0, 0.0, 1e-3]  # off the kink the comparison is made, and passes
    (row,) = pt.check_derivatives(s).rows
    assert row.ok and row.dfdx <= 1e-6 and not row.note


def test_a_wrong_jacobian_at_a_smooth_state_still_fails_and_is_not_excused():
    class Wrong(pt.Term):
        def energy(self, x, v):
            return 0.5 * float(np.sum(x**2))

        def add_forces(self, x, v, f):
            f -= x

        def add_jacobians(self, x, v, jac, definite):
            jac.add_particle_blocks(np.arange(len(x)), dfdx=np.repeat(-1.02 * np.eye(3)[None], len(x), 0))

    s = pt.ParticleSystem(np.random.default_rng(1).normal(size=(4, 3)))
    s.add(Wrong())
    (row,) = pt.check_derivatives(s).rows
    assert not row.ok and row.dfdx > 1e-3 and not row.note


def test_a_perfect_lattice_whose_forces_vanish_by_symmetry_is_not_failed_for_rounding():
    """Issue 20: on an fcc lattice every force is zero; −∇U by differences of the energy is rounding alone."""
    from potentia.scenes import generators

    lattice = generators.lattice("fcc", cells=(5, 5, 5), density=0.8442, temperature=1.0, seed=0)
    s = pt.ParticleSystem(lattice.positions, box=lattice.box)
    s.add(pt.LennardJones(1.0, 1.0, cutoff=2.5))
    report = pt.check_derivatives(s)
    assert report.ok, str(report)
