"""Yardsticks for the cloth benchmark: the same damped-spring step written plainly.

Each advances the same arrays (positions x, velocities v, springs (i, j) with
stiffness ks, damping kd and rest length L, inverse masses, gravity) by one
symplectic Euler step:

    f_i = Σ_springs −(ks (l − L) + kd u·Δv) u  (± for the two ends),   v += h (g + f/m),   x += h v

These are the reference points of the speed targets, not part of potentia.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def numba_serial_step(x, v, i, j, ks, kd, L, inv_m, g, h, f):
    """A plain serial Numba loop: scatter the spring forces, then update."""
    f[:] = 0.0
    for e in range(i.shape[0]):
        a, b = i[e], j[e]
        d0, d1, d2 = x[a, 0] - x[b, 0], x[a, 1] - x[b, 1], x[a, 2] - x[b, 2]
        l = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        u0, u1, u2 = d0 / l, d1 / l, d2 / l
        s = ks[e] * (l - L[e]) + kd[e] * (
            u0 * (v[a, 0] - v[b, 0]) + u1 * (v[a, 1] - v[b, 1]) + u2 * (v[a, 2] - v[b, 2])
        )
        f[a, 0] -= s * u0
        f[a, 1] -= s * u1
        f[a, 2] -= s * u2
        f[b, 0] += s * u0
        f[b, 1] += s * u1
        f[b, 2] += s * u2
    for p in range(x.shape[0]):
        if inv_m[p] == 0.0:
            continue
        for c in range(3):
            v[p, c] += h * (g[c] + f[p, c] * inv_m[p])
            x[p, c] += h * v[p, c]


def numpy_step(x, v, i, j, ks, kd, L, inv_m, g, h):
    """NumPy, vectorised, with np.bincount for the scatter."""
    d = x[i] - x[j]
    l = np.sqrt(np.einsum("ij,ij->i", d, d))
    u = d / l[:, None]
    s = ks * (l - L) + kd * np.einsum("ij,ij->i", u, v[i] - v[j])
    fe = -s[:, None] * u
    n = len(x)
    f = np.stack(
        [np.bincount(i, fe[:, c], minlength=n) - np.bincount(j, fe[:, c], minlength=n) for c in range(3)], axis=1
    )
    free = inv_m > 0
    v[free] += h * (g + f[free] * inv_m[free, None])
    x[free] += h * v[free]


def warp_stepper(x, v, i, j, ks, kd, L, inv_m, g, h):
    """The same step in NVIDIA Warp on its CPU backend (float32), or None if warp-lang is missing."""
    try:
        import warp as wp
    except ImportError:
        return None
    wp.config.quiet = True
    wp.init()

    @wp.kernel
    def springs(x: wp.array(dtype=wp.vec3), v: wp.array(dtype=wp.vec3), i: wp.array(dtype=int),
                j: wp.array(dtype=int), ks: wp.array(dtype=float), kd: wp.array(dtype=float),
                L: wp.array(dtype=float), f: wp.array(dtype=wp.vec3)):  # fmt: skip
        e = wp.tid()
        a, b = i[e], j[e]
        d = x[a] - x[b]
        l = wp.length(d)
        u = d / l
        s = ks[e] * (l - L[e]) + kd[e] * wp.dot(u, v[a] - v[b])
        wp.atomic_sub(f, a, s * u)
        wp.atomic_add(f, b, s * u)

    @wp.kernel
    def update(x: wp.array(dtype=wp.vec3), v: wp.array(dtype=wp.vec3), f: wp.array(dtype=wp.vec3),
               inv_m: wp.array(dtype=float), g: wp.vec3, h: float):  # fmt: skip
        p = wp.tid()
        if inv_m[p] > 0.0:
            v[p] = v[p] + h * (g + f[p] * inv_m[p])
            x[p] = x[p] + h * v[p]
        f[p] = wp.vec3(0.0, 0.0, 0.0)

    dev = "cpu"
    arrays = dict(
        x=wp.array(x, dtype=wp.vec3, device=dev), v=wp.array(v, dtype=wp.vec3, device=dev),
        i=wp.array(i.astype(np.int32), dtype=int, device=dev), j=wp.array(j.astype(np.int32), dtype=int, device=dev),
        ks=wp.array(ks, dtype=float, device=dev), kd=wp.array(kd, dtype=float, device=dev),
        L=wp.array(L, dtype=float, device=dev), f=wp.zeros(len(x), dtype=wp.vec3, device=dev),
        inv_m=wp.array(inv_m, dtype=float, device=dev),
    )  # fmt: skip
    a = arrays
    gv = wp.vec3(*map(float, g))

    def step():
        wp.launch(springs, dim=len(i), inputs=[a["x"], a["v"], a["i"], a["j"], a["ks"], a["kd"], a["L"], a["f"]],
                  device=dev)  # fmt: skip
        wp.launch(update, dim=len(x), inputs=[a["x"], a["v"], a["f"], a["inv_m"], gv, float(h)], device=dev)

    def positions():
        wp.synchronize()
        return a["x"].numpy()

    step.positions = positions
    return step
