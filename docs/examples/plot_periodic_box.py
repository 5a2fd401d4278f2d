r"""
A periodic box and the minimum image
====================================

``pt.ParticleSystem(..., box=(Lx, Ly, Lz))`` makes space periodic: a particle that leaves the box
:math:`[0, L)` comes back in at the opposite face, and every pair and triple term measures its separations
by the minimum image,

.. math::

    d = (p_k - p_l) - L\, \mathrm{rint}\!\left(\frac{p_k - p_l}{L}\right),

the nearest of the periodic copies, so that a spring across a face is as short as it looks in the
periodic world. :attr:`~potentia.ParticleSystem.images` counts each particle's wraps, and
:meth:`~potentia.ParticleSystem.unwrapped` gives :math:`x + \text{images} \cdot L`, the positions as if never
wrapped.

A ring of 24 particles joined by springs, as wide as most of the box, drifts and tumbles through a box of
1 m. Velocity Verlet conserves its momentum, so its unwrapped centre of mass moves exactly at
:math:`P t / M`, and its energy stays bounded, while its wrapped positions are scattered across the box.
"""

# %%
# One spring across a face
# ------------------------
# Two particles 0.9 m apart in the box's coordinates are 0.1 m apart across its face: a spring of rest
# length 0.1 m between them is at rest.
import matplotlib.pyplot as plt
import numpy as np

import potentia as pt

L = 1.0
pair = pt.ParticleSystem([[0.05, 0.5, 0.5], [0.95, 0.5, 0.5]], box=(L, L, L))
spring = pair.add(pt.Spring([[0, 1]], stiffness=100.0, rest_length=0.1))
print(f"energy {pair.potential_energy():.1e} J, force on particle 0 {pair.forces()[0]} N")

# %%
# A ring that drifts through the box
# ----------------------------------
# 24 particles on a circle of radius 0.35 m in the x–y plane, with the springs at their lengths as built,
# bend springs to keep it round, a drift of (0.7, 0.3, 0) m/s and a spin of 2 rad/s.
n = 24
phi = 2 * np.pi * np.arange(n) / n
x0 = np.stack([0.5 + 0.35 * np.cos(phi), 0.5 + 0.35 * np.sin(phi), np.full(n, 0.5)], axis=1)
v0 = np.array([0.7, 0.3, 0.0]) + 2.0 * np.stack([-(x0[:, 1] - 0.5), x0[:, 0] - 0.5, np.zeros(n)], axis=1)
ring = pt.ParticleSystem(x0, v0, masses=0.01, box=(L, L, L))
i = np.arange(n)
ring.add(pt.Spring(np.stack([i, (i + 1) % n], axis=1), stiffness=500.0))
ring.add(pt.BendSpring(np.stack([i, (i + 1) % n, (i + 2) % n], axis=1), 0.05))
print(pt.check_derivatives(ring))

sim = pt.Simulator(ring, dt=1e-3, integrator="verlet")
momentum = ring.masses @ ring.v
times, wrapped, unwrapped, energy = [], [], [], []
with sim.stepping():
    for frame in range(101):
        if frame:
            sim.step(40)
        times.append(sim.time)
        wrapped.append(ring.x.copy())
        unwrapped.append(ring.unwrapped())
        energy.append(ring.kinetic_energy() + ring.potential_energy())
times, wrapped, unwrapped, energy = map(np.array, (times, wrapped, unwrapped, energy))

# %%
# What periodicity must keep
# --------------------------
# The unwrapped centre of mass against :math:`x_\mathrm{cm}(0) + P t / M`, the segments' lengths from the
# unwrapped positions against the minimum-image lengths of the wrapped ones, and the energy.
com = np.einsum("i,fij->fj", ring.masses, unwrapped) / ring.masses.sum()
expected = com[0] + np.outer(times, momentum / ring.masses.sum())
d = wrapped[:, (i + 1) % n] - wrapped[:, i]
minimum_image = np.linalg.norm(d - L * np.rint(d / L), axis=2)
from_unwrapped = np.linalg.norm(unwrapped[:, (i + 1) % n] - unwrapped[:, i], axis=2)
print(
    f"wraps: {np.abs(ring.images).sum()} in all; centre of mass against P t / M: {np.abs(com - expected).max():.1e} m"
)
print(f"segment lengths, minimum image against unwrapped: {np.abs(minimum_image - from_unwrapped).max():.1e} m")
assert np.abs(com - expected).max() < 1e-12 and np.abs(minimum_image - from_unwrapped).max() < 1e-12
print(f"energy: {energy[0]:.6f} J, largest change {np.abs(energy - energy[0]).max() / energy[0]:.1e} of it")

# %%
# The figure: the ring as the box holds it, and as it moves through the periodic world
fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 5.2))
for f in (0, 40, 80):
    ax1.plot(wrapped[f, :, 0], wrapped[f, :, 1], "o", ms=3, label=f"t = {times[f]:.1f} s")
ax1.add_patch(plt.Rectangle((0, 0), L, L, fill=False, color="k"))
ax1.set(xlim=(-0.1, 1.1), ylim=(-0.1, 1.1), aspect="equal", title="in the box: the wrapped positions")
ax1.legend(loc="upper right", fontsize=8)
for k in range(-1, 5):
    ax2.axvline(k * L, color="0.85", lw=0.8)
    ax2.axhline(k * L, color="0.85", lw=0.8)
for f in range(0, 101, 20):
    closed = np.vstack([unwrapped[f], unwrapped[f][:1]])
    ax2.plot(closed[:, 0], closed[:, 1], "-", lw=1.2)
ax2.plot(com[:, 0], com[:, 1], "k--", lw=1, label="centre of mass")
ax2.set(aspect="equal", xlim=(0, 3.8), ylim=(0, 2.2), title="unwrapped: x + images · L, every 0.8 s")
ax2.legend(loc="upper left", fontsize=8)
fig.tight_layout()
plt.show()
