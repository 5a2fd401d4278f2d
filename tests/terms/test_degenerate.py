"""Degenerate geometry never gives NaN: the documented safe limits (NOTES.md)."""

from __future__ import annotations

import numpy as np
import pytest

import potentia as pt

COINCIDENT_PAIR = {
    "Distance": lambda: pt.Distance([[0, 1]], 2.0),
    "PowerLaw": lambda: pt.PowerLaw([[0, 1]], -1.0, k=-3.0),
    "Spring": lambda: pt.Spring([[0, 1]], 10.0, 1.0, rest_length=0.5),
    "DistanceSquared": lambda: pt.DistanceSquared([[0, 1]], 2.0),
    "ZeroLengthSpring": lambda: pt.ZeroLengthSpring([[0, 1]], 10.0, 1.0),
}


@pytest.mark.parametrize("name", COINCIDENT_PAIR)
def test_coincident_pair_gives_finite_forces_and_jacobians(name):
    s = pt.ParticleSystem([[0.3, 0.2, 0.1], [0.3, 0.2, 0.1]], [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    s.add(COINCIDENT_PAIR[name]())
    f = s.forces()
    K, D = s.jacobians()
    for A in (f, K.toarray(), D.toarray(), s.jacobians(definite=True)[0].toarray()):
        assert np.all(np.isfinite(A))
    assert not np.isnan(s.potential_energy())  # inf for the singular power law, finite otherwise
    if name in ("Distance", "PowerLaw", "Spring"):  # undefined direction: no force
        assert np.abs(f).max() == 0.0
    else:  # C = p_k − p_l has no singularity: the damping force remains, exactly
        assert np.abs(f.sum(axis=0)).max() == 0.0
        assert np.all(np.isfinite(K.toarray())) and K.toarray()[0, 0] < 0


@pytest.mark.parametrize("which", ["first", "second"])
def test_bend_spring_with_zero_length_segment_exerts_no_force(which):
    p = [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]
    if which == "second":
        p = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 0.0, 0.0]]
    s = pt.ParticleSystem(p)
    s.add(pt.BendSpring([[0, 1, 2]], 1.0))
    assert np.abs(s.forces()).max() == 0.0
    assert np.all(np.isfinite(s.jacobians()[0].toarray()))
    assert np.isfinite(s.potential_energy())


def test_particle_at_sphere_centre_is_finite():
    s = pt.ParticleSystem([[1.0, 2.0, 3.0]])
    s.add(pt.Sphere([1.0, 2.0, 3.0], 0.5, 100.0, 1.0))
    assert np.abs(s.forces()).max() == 0.0
    assert np.all(np.isfinite(s.jacobians()[0].toarray()))


def test_nearly_coincident_power_law_is_finite():
    s = pt.ParticleSystem([[0.0, 0.0, 0.0], [1e-200, 0.0, 0.0]])
    s.add(pt.PowerLaw([[0, 1]], -1.0, k=-1.0))
    assert np.all(np.isfinite(s.forces()))
    assert np.all(np.isfinite(s.jacobians()[0].toarray()))
