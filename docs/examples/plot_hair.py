r"""
Hair falling on a head
======================

The built-in ``hair`` scene, the one ``make demo`` runs: 300 strands of human hair, 16 points each, rooted
on a spherical head of radius 10 cm and grown straight out along its normals, fall under gravity and drape
over the head. The strands are :func:`potentia.strands` of human hair (:class:`potentia.StrandMaterial`:
80 µm across, :math:`E` = 3.9 GPa), an :class:`potentia.ElasticRod` for bending and twist, the head a
:class:`potentia.Sphere` collider, and implicit Euler steps them at 1/240 s on the strand solver.

Here the scene runs as ``potentia run hair`` does, from the command line; its trajectory file is then read
with :func:`potentia.load` and :class:`potentia.io.TrajectoryFile`, as any H5MD file can be.
"""

# %%
# Running the scene
# -----------------
# ``potentia run hair --out DIR --no-preview`` writes ``DIR/hair.h5``, 121 frames over 2 s (the command line
# draws its own preview too; here the gallery draws one instead). ``python -m potentia.cli`` is the same
# command as ``potentia``. The gallery is built on a 2-core machine shared with other work, where a second
# thread that waits for a busy core at every step slows the strand solver many times over, so the command runs
# with ``NUMBA_NUM_THREADS=1`` here; on a machine of your own, run plain ``potentia run hair``.
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib import animation
from mpl_toolkits.mplot3d.art3d import Line3DCollection

import potentia as pt
from potentia.io import TrajectoryFile

out = Path(tempfile.mkdtemp())
one_thread = {**os.environ, "NUMBA_NUM_THREADS": "1"}  # see below
done = subprocess.run([sys.executable, "-m", "potentia.cli", "run", "hair", "--out", str(out), "--no-preview",
                       "--quiet"], capture_output=True, text=True, check=True, env=one_thread)  # fmt: skip
print(done.stdout)

# %%
# Reading the file
# ----------------
# :func:`potentia.load` reads every frame into a :class:`potentia.Trajectory`; a
# :class:`~potentia.io.TrajectoryFile` also holds what the scene stored beside the frames: the strands (the
# particles of each, root first), the springs, and the colliders' shapes.
traj = pt.load(out / "hair.h5")
with TrajectoryFile(out / "hair.h5") as f:
    strands = f.connectivity["strands"]
    springs = f.connectivity["springs"]
    center, radius = f.geometry["spheres"][0, :3], f.geometry["spheres"][0, 3]
shutil.rmtree(out)  # the frames are in memory now
print(f"{len(traj)} frames of {traj.positions.shape[1]} particles, {len(strands)} strands; head radius {radius} m")

# %%
# What the physics promises
# -------------------------
# Human hair barely stretches (its segments are 1,200 N/m springs), so each strand keeps its length; the
# penalty collider lets a particle into the head by about its weight over the collider's stiffness and no
# further; and once draped the hair comes to rest, its energy spent in the collisions, the drag of the air
# and implicit Euler's numerical damping.
x = traj.positions
rest = np.linalg.norm(np.diff(x[0][strands], axis=1), axis=2).sum(axis=1)
final = np.linalg.norm(np.diff(x[-1][strands], axis=1), axis=2).sum(axis=1)
depth = radius - np.linalg.norm(x - center, axis=2).min()
print(f"strand lengths: {rest.mean() * 100:.2f} cm, changed by {np.abs(final / rest - 1).max():.1e} at most")
print(f"deepest a particle went into the head: {depth * 1e3:.2f} mm")
print(f"kinetic energy: {traj.kinetic_energy.max():.2e} J at most, {traj.kinetic_energy[-1]:.2e} J at the end")
assert (
    np.abs(final / rest - 1).max() < 1e-4
    and depth < 2e-3
    and traj.kinetic_energy[-1] < 1e-3 * traj.kinetic_energy.max()
)

# %%
# The animation
# -------------
# Every fourth frame (15 frames a second of simulated time), drawn as the strands' polylines over the head.
fig = plt.figure(figsize=(5, 5), dpi=72)
ax = fig.add_subplot(projection="3d")
u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 30), np.linspace(0, np.pi, 15))
ax.plot_surface(*(center[:, None, None] + radius * np.array([np.cos(u) * np.sin(v), np.sin(u) * np.sin(v),
                np.cos(v)])), color="peachpuff", alpha=0.6, linewidth=0)  # fmt: skip
lines = Line3DCollection(x[0][strands], colors="saddlebrown", linewidths=0.6)
ax.add_collection(lines)
ax.set(xlim=(-0.22, 0.22), ylim=(-0.22, 0.22), zlim=(-0.3, 0.14))
ax.set_box_aspect((1, 1, 1), zoom=1.4)
fig.subplots_adjust(0, 0, 1, 0.95)
ax.set_axis_off()
title = ax.set_title("")


def draw(i):
    lines.set_segments(x[i][strands])
    title.set_text(f"t = {traj.times[i]:.2f} s")
    return (lines,)


anim = animation.FuncAnimation(fig, draw, frames=range(0, len(traj), 4), interval=67)
plt.show()

# %%
# The energies, from the same file
fig, ax = plt.subplots(figsize=(7, 3.5))
ax.plot(traj.times, traj.kinetic_energy * 1e3, label="kinetic")
ax.plot(traj.times, traj.potential_energy * 1e3, label="potential")
ax.plot(traj.times, traj.total_energy * 1e3, "k", label="total")
ax.set(xlabel="t (s)", ylabel="energy (mJ)", title="hair: energy over the fall")
ax.legend()
fig.tight_layout()
plt.show()
