"""Central differences and random configurations for the derivative tests.

Written independently of ``potentia.check_derivatives`` so that the two
check each other.
"""

from __future__ import annotations

import numpy as np


def gradient(fn, x: np.ndarray, h: float) -> np.ndarray:
    """∇fn at x (any shape) by central differences, same shape as x."""
    g = np.empty(x.size)
    flat = x.ravel()
    for i in range(x.size):
        e = np.zeros(x.size)
        e[i] = h
        g[i] = (fn((flat + e).reshape(x.shape)) - fn((flat - e).reshape(x.shape))) / (2 * h)
    return g.reshape(x.shape)


def jacobian(fn, x: np.ndarray, h: float) -> np.ndarray:
    """∂fn/∂x by central differences, shape (fn(x).size, x.size)."""
    flat = x.ravel()
    cols = []
    for i in range(x.size):
        e = np.zeros(x.size)
        e[i] = h
        plus = np.asarray(fn((flat + e).reshape(x.shape))).ravel()
        minus = np.asarray(fn((flat - e).reshape(x.shape))).ravel()
        cols.append((plus - minus) / (2 * h))
    return np.stack(cols, axis=1)


def relative_error(a, b) -> float:
    """max|a − b| / max(max|a|, max|b|), 0 when both vanish."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    scale = max(np.abs(a).max(), np.abs(b).max())
    return float(np.abs(a - b).max() / scale) if scale > 0 else 0.0


def spread_points(rng: np.random.Generator, n: int, min_distance: float = 0.15) -> np.ndarray:
    """n random points in the unit cube, pairwise at least ``min_distance`` apart."""
    while True:
        x = rng.random((n, 3))
        d = np.linalg.norm(x[:, None] - x[None], axis=-1) + np.eye(n)
        if d.min() >= min_distance:
            return x
