"""RigidMotion.key_derivatives against central differences of RigidMotion.apply."""

from __future__ import annotations

import numpy as np
import pytest

import potentia as pt

TIMES = [0.0, 0.01, 0.02, 0.05]
KEYS = {"translations": np.array([[0, 0, 0], [2e-3, 0, 1e-3], [0.0, 2e-3, 0], [1e-3, 1e-3, 1e-3]]),
        "rotations": np.array([[0, 0, 0], [0, 0, 0.4], [0.5, 0, 0.5], [0.1, -2.0, 0.3]])}  # fmt: skip
POINTS = np.array([[0.01, 0.02, 0.03], [0.0, -0.01, 0.02], [0.2, 0.1, -0.1]])


@pytest.mark.parametrize("name", list(KEYS))
@pytest.mark.parametrize("t", [-0.01, 0.0, 0.003, 0.013, 0.021, 0.05, 0.07])
def test_key_derivatives_match_central_differences(name, t):
    def motion(keys):
        values = dict(KEYS, **{name: keys})
        return pt.RigidMotion(TIMES, values["translations"], values["rotations"], center=[0.01, 0.0, 0.0])

    dx, dv = motion(KEYS[name]).key_derivatives(name, POINTS, t)
    eps = 1e-6
    for j in range(len(TIMES)):
        for c in range(3):
            keys = KEYS[name].astype(float)
            keys[j, c] += eps
            xp, vp = motion(keys).apply(POINTS, t)
            keys[j, c] -= 2 * eps
            xm, vm = motion(keys).apply(POINTS, t)
            np.testing.assert_allclose(dx[j, c], (xp - xm) / (2 * eps), atol=1e-8)
            np.testing.assert_allclose(dv[j, c], (vp - vm) / (2 * eps), atol=1e-6 * max(1.0, np.abs(dv).max()))


def test_unknown_keys_are_refused():
    with pytest.raises(ValueError, match="no keys 'scales'"):
        pt.RigidMotion(TIMES).key_derivatives("scales", POINTS, 0.0)
