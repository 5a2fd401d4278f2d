"""Parallel force kernels give the same bits on every run."""

from __future__ import annotations

import subprocess
import sys

PROBE = """
import hashlib, numpy as np, potentia as pt
from potentia.scenes import generators
st = generators.cloth(nx=20, ny=20, fixed="top-edge")
s = st.system()
rng = np.random.default_rng(0)
s.x = s.x + 0.01 * rng.standard_normal(s.x.shape)
s.v = rng.standard_normal(s.x.shape)
for t in (pt.BendSpring(np.stack([np.arange(0, 18), np.arange(1, 19), np.arange(2, 20)], 1), 1e-3),
          pt.AllPairsPowerLaw(-1.0, -1e-6), pt.Sphere([0.3, 0.0, -0.3], 0.2, 100.0, 0.1), pt.Gravity()):
    s.add(t)
h = hashlib.sha256()
for _ in range(3):
    h.update(s.forces().tobytes())
    K, D = s.jacobians()
    h.update(K.data.tobytes() + D.data.tobytes())
pt.Simulator(s, 1e-4, integrator="symplectic_euler").step(20)
h.update(s.x.tobytes())
print(h.hexdigest())
"""


def test_forces_jacobians_and_steps_are_bit_identical_across_runs():
    runs = {subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, check=True).stdout
            for _ in range(3)}  # fmt: skip
    assert len(runs) == 1
