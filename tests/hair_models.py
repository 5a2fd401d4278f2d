"""Hair models for the import tests: curly strands of different lengths."""

from __future__ import annotations

import numpy as np


def curly_strands(count=12, seed=0):
    """Helical strands of different lengths and curls, in file units (cm), y up."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        n = int(rng.integers(8, 30))
        t = np.linspace(0.0, 1.0, n)
        r, turns, root = rng.uniform(0.2, 1.0), rng.uniform(1.0, 4.0), rng.normal(size=3) * 5
        angle = 2 * np.pi * turns * t + rng.uniform(0, 2 * np.pi)
        out.append(root + np.stack([r * np.cos(angle), -20.0 * t, r * np.sin(angle)], axis=1))
    return out
