r"""
A shaking head
==============

The classic test of a hair simulator: a head shakes "no" (it turns ±60° about the vertical) and then nods
"yes" (±20° about the ear-to-ear axis), and its hair swings, lags, overshoots and settles. The built-in
``headshake`` scene is 2,500 strands of human hair on a head that does this twice in 3 s, with
:class:`potentia.HairInteraction` (hair–hair friction and repulsion through a grid) and a gusty breeze
(:class:`potentia.Wind`). The head's motion is a :class:`potentia.RigidMotion` of keyframes that turns the
head collider and drives the strands' fixed roots.

To run in seconds, this example takes the scene's text and changes two keys: 300 strands instead of 2,500, and
one cycle of the motion (1.5 s) instead of two. A scene is TOML text; :func:`potentia.scenes.scene_from_text`
builds it, as ``potentia run`` does from a file.
"""

# %%
# A smaller headshake
# -------------------
# :func:`potentia.scenes.builtin_text` gives the built-in scene's TOML; the edits are plain text
# replacements of two of its keys.
import time
from pathlib import Path

import matplotlib.pyplot as plt
import numba
import numpy as np
from matplotlib import animation
from matplotlib.collections import LineCollection

import potentia as pt
from potentia.scenes import builtin_text, scene_from_text

text = builtin_text("headshake")
assert "strands = 2500" in text and "duration = 3.0" in text
text = text.replace("strands = 2500", "strands = 300").replace("duration = 3.0", "duration = 1.5")
scene = scene_from_text(text, label="headshake, 300 strands", base_dir=Path.cwd())
hair = scene.system
print(f"{hair.n} particles ({hair.fixed.sum()} driven roots), terms: {', '.join(t.label for t in hair.terms)}")
print(f"{scene.steps} steps of {scene.dt:.5f} s with {scene.integrator}")

# %%
# Running it
# ----------
# The scene's own time step and integrator; a frame every 4 steps (60 a second). A run steps on the
# caller's Numba threads. This gallery is built on a 2-core machine shared with other work, where the strand
# solver's second thread waits for a busy core at every step: there one thread stepped this scene 10× faster
# than two (5.2 s against 55 s, one run after the other, at a load average of 9), so the example asks for one.
# On a machine of your own, leave ``numba.set_num_threads(1)`` out.
numba.set_num_threads(1)
sim = pt.Simulator(hair, scene.dt, scene.integrator)
t0 = time.perf_counter()
traj = sim.run(scene.steps, record_every=4)
wall = time.perf_counter() - t0
print(f"{scene.steps} steps in {wall:.1f} s ({scene.steps / wall:.0f} steps/s)")

# %%
# The roots follow the head exactly
# ---------------------------------
# Driven particles are where their motion puts them at every step, under every integrator: the roots'
# positions in each frame are the initial ones carried by the head's :class:`~potentia.RigidMotion` at the
# frame's time, :meth:`~potentia.RigidMotion.apply`.
head = next(t for t in hair.terms if isinstance(t, pt.Sphere))
motion = head.motion
roots = np.flatnonzero(hair.fixed)
error = max(np.abs(traj.positions[f, roots] - motion.apply(traj.positions[0, roots], traj.times[f])[0]).max()
            for f in range(len(traj)))  # fmt: skip
print(f"roots against the head's motion: {error:.1e} m at most")
assert error < 1e-12

# %%
# The hair lags behind the head
# -----------------------------
# The head's yaw (its turn about z) is read from its rotation matrix; the hair's is the turn of the tips'
# mean azimuth about the vertical, each tip's azimuth measured against where it started (the tips that
# start within 10 cm of the axis are left out). The hair is still falling from its groom as the head
# starts to turn; the tips follow the head late and far less, and swing on after it stops.
strands = scene.drawing["strands"]
tips = strands[:, -1]
tips = tips[np.hypot(*traj.positions[0, tips, :2].T) > 0.1]  # away from the axis, where an azimuth is clear


def azimuth(p):
    return np.arctan2(p[..., 1], p[..., 0])


yaw_head = np.array([np.degrees(np.arctan2(motion.at(t)[0][1, 0], motion.at(t)[0][0, 0])) for t in traj.times])
turn = np.angle(np.exp(1j * (azimuth(traj.positions[:, tips]) - azimuth(traj.positions[0, tips]))))
yaw_hair = np.degrees(np.angle(np.exp(1j * turn).mean(axis=1)))
lag = traj.times[np.argmax(yaw_hair[traj.times < 0.5])] - traj.times[np.argmax(yaw_head[traj.times < 0.5])]
print(f"peak turn: head {yaw_head.max():.1f}°, tips {yaw_hair.max():.1f}°, {lag * 1e3:.0f} ms later")

fig, ax = plt.subplots(figsize=(8, 3.5))
ax.plot(traj.times, yaw_head, "k-", label="head: yaw")
ax.plot(traj.times, yaw_hair, "C1-", label="hair tips: mean turn about z")
ax.axvspan(1.0, 1.5, color="0.9", label="the nod")
ax.set(xlabel="t (s)", ylabel="angle (°)", title="the hair follows the head, late and far less")
ax.legend(loc="lower left")
fig.tight_layout()
plt.show()

# %%
# The animation
# -------------
# Seen from above and from the front, every third frame (20 a second of simulated time); the head is drawn
# turned, with its nose (it looks along −y).
fig, (top, front) = plt.subplots(1, 2, figsize=(8, 4), dpi=72)
views = ((top, [0, 1], "from above (x, y)"), (front, [0, 2], "from the front (x, z)"))
drawn = []
for ax, axes, name in views:
    ax.add_patch(plt.Circle(head.center[axes], head.radius, color="peachpuff"))
    segments = LineCollection(traj.positions[0][strands][..., axes], colors="saddlebrown", linewidths=0.5)
    ax.add_collection(segments)
    (nose,) = ax.plot([], [], "ro", ms=6)
    drawn.append((segments, nose, axes))
    ax.set(xlim=(-0.35, 0.35), ylim=(-0.35, 0.35), aspect="equal", title=name)
    ax.set_axis_off()
title = fig.suptitle("")


def draw(i):
    nose_at = motion.apply(head.center[None] + [[0.0, -head.radius, 0.0]], traj.times[i])[0][0]
    for segments, nose, axes in drawn:
        segments.set_segments(traj.positions[i][strands][..., axes])
        nose.set_data([nose_at[axes[0]]], [nose_at[axes[1]]])
    title.set_text(f"t = {traj.times[i]:.2f} s")
    return [d[0] for d in drawn]


anim = animation.FuncAnimation(fig, draw, frames=range(0, len(traj), 3), interval=50)
plt.show()
