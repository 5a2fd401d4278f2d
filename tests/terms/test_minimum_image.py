"""Every pair and triple term measures minimum images in a periodic box (issue 14, item 1).

A small structure straddling a corner of the box, its particles wrapped into [0, L), must
give the energy, forces and Jacobians of the same structure unwrapped in open space: to
rounding, since wrapping moves a coordinate by L and back.
"""

from __future__ import annotations

import numpy as np
import pytest
from user_terms import Morse

import potentia as pt

BOX = np.array([1.0, 1.2, 0.9])
N = 6


def _unwrapped_points(seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Points within 0.2 of the box's corner (0, 0, 0), on both sides of every face: all separations < L/2."""
    rng = np.random.default_rng(seed)
    return rng.uniform(-0.2, 0.2, (N, 3)), rng.normal(size=(N, 3))


def _distance(p):
    return np.linalg.norm(p[:, 1] - p[:, 0], axis=-1) - 0.25


CHAIN = np.stack([np.arange(N - 1), np.arange(1, N)], 1)
TRIPLES = np.stack([np.arange(N - 2), np.arange(1, N - 1), np.arange(2, N)], 1)
TERMS = {
    "Spring": lambda: pt.Spring(CHAIN, 40.0, damping=0.7, rest_length=0.2),
    "ZeroLengthSpring": lambda: pt.ZeroLengthSpring(CHAIN, 5.0, damping=0.3),
    "DistanceSquared": lambda: pt.DistanceSquared([[0, 3], [1, 4]], 2.0),
    "Distance": lambda: pt.Distance([[0, 2], [5, 1]], 1.5),
    "PowerLaw": lambda: pt.PowerLaw([[0, 5], [2, 4]], -2.0, 0.01),
    "RadialPair": lambda: Morse(CHAIN),
    "BendSpring": lambda: pt.BendSpring(TRIPLES, 0.5, rest_angles=np.full(len(TRIPLES), 0.4)),
    "BendDamper": lambda: pt.BendDamper(TRIPLES, 0.2),
    "Constraint": lambda: pt.Constraint([[0, 2], [3, 5]], _distance, stiffness=30.0, damping=0.4),
    "AllPairsPowerLaw": lambda: pt.AllPairsPowerLaw(-1.0, -0.01),
}


def _pair(name: str, seed: int):
    xu, v = _unwrapped_points(seed)
    free = pt.ParticleSystem(xu, v)
    boxed = pt.ParticleSystem(xu, v, box=BOX)
    free.add(TERMS[name]())
    boxed.add(TERMS[name]())
    return free, boxed


@pytest.mark.parametrize("name", list(TERMS))
def test_a_term_across_the_corner_of_the_box_is_the_term_unwrapped_in_open_space(name):
    for seed in range(3):
        free, boxed = _pair(name, seed)
        assert np.abs(boxed.images).max() == 1  # the structure really was cut by the box
        assert np.abs(boxed.x - free.x).max() > 0.5
        U = free.potential_energy()
        assert abs(boxed.potential_energy() - U) <= 1e-12 * max(1.0, abs(U))
        f = free.forces()
        scale = np.abs(f).max()
        assert scale > 0
        assert np.abs(boxed.forces() - f).max() <= 1e-11 * scale
        for definite in (False, True):
            Kf, Df = free.jacobians(definite=definite)
            Kb, Db = boxed.jacobians(definite=definite)
            assert abs(Kb - Kf).max() <= 1e-10 * max(abs(Kf).max(), 1.0)
            assert abs(Db - Df).max() <= 1e-10 * max(abs(Df).max(), 1.0)


@pytest.mark.parametrize("name", list(TERMS))
def test_derivatives_are_exact_across_the_boundary(name):
    _, boxed = _pair(name, 7)
    report = pt.check_derivatives(boxed)
    assert report.ok, report


def test_a_bond_longer_than_half_the_box_is_measured_to_the_nearer_image():
    """Minimum image, not the stored difference: particles 0.9 apart in a box of 1 are 0.1 apart."""
    s = pt.ParticleSystem([[0.05, 0.5, 0.5], [0.95, 0.5, 0.5]], box=(1.0, 1.0, 1.0))
    spring = s.add(pt.Spring([[0, 1]], 10.0, rest_length=0.0))
    assert np.isclose(spring.lengths(s.x)[0], 0.1, rtol=1e-12)
    assert np.isclose(s.potential_energy(), 0.5 * 10.0 * 0.1**2, rtol=1e-12)
    f = s.forces()
    assert np.isclose(f[0, 0], -10.0 * 0.1, rtol=1e-12)  # pulled toward the image of 1 at x = −0.05, through the face
    assert np.isclose(f[1, 0], 10.0 * 0.1, rtol=1e-12)


def _curly_strands() -> list[np.ndarray]:
    """Four helical strands hanging from roots around the box's corner, through its faces."""
    t = np.linspace(0.0, 1.0, 12)[:, None]
    curves = []
    for k, (cx, cy) in enumerate([(-0.01, -0.01), (0.01, -0.012), (-0.012, 0.01), (0.013, 0.011)]):
        phase = k * np.pi / 2
        curves.append(np.hstack([cx + 0.01 * np.cos(12 * t + phase), cy + 0.01 * np.sin(12 * t + phase),
                                 0.02 - 0.15 * t]))  # fmt: skip
    return curves


@pytest.mark.parametrize("solver", ["strands", "general"])
def test_an_implicit_step_of_strands_across_the_boundary_is_the_open_space_step(solver):
    """Hair strands hanging through the faces of the box: the strand solver and the general path measure images."""
    runs = []
    for box in (None, BOX):
        structure = pt.strands(_curly_strands(), pt.StrandMaterial(bend_damping=1e-3))
        structure.box = box
        s = structure.system()
        s.add(pt.Gravity((0.0, 0.0, -9.81)))
        s.add(pt.Drag(1e-6))
        sim = pt.Simulator(s, 1e-3, "implicit_euler", solver=solver)
        sim.step(20)
        assert (sim.integrator.last_solver == "strands") == (solver == "strands")
        runs.append(s)
    free, boxed = runs
    assert np.abs(boxed.images).max() == 1
    moved = np.abs(free.x - _curly_strands_stacked()).max()
    assert moved > 1e-4  # the strands did fall and swing
    assert np.abs(boxed.unwrapped() - free.x).max() <= 1e-9 * moved


def _curly_strands_stacked() -> np.ndarray:
    return np.concatenate(_curly_strands())
