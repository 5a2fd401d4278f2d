r"""
Curls: a coil spring of hair, and a groom that does not sag
===========================================================

A curl of hair is a helix, and a helix hanging under a load is a coil spring. Kirchhoff's rod theory gives
its stretch under a load W spread evenly along it (its own weight): for a coil of radius :math:`R`, pitch
angle :math:`\alpha` and wire length :math:`L`,

.. math::

    \delta = \frac{W L}{2}\, R^2 \left(\frac{\cos^2\alpha}{G J} + \frac{\sin^2\alpha}{E I}\right),

half of what the same load at the tip would do: the coil's wire twists (:math:`G J`) and bends (:math:`E I`).
The note's §6 bend spring sees only the angle of each bend, not the twist between bends, so a curl of bend
springs can uncoil for free; :class:`potentia.ElasticRod`, the default model of :func:`potentia.strands`,
adds the twist and holds it.

Then the other half of a groom's problem: its rest shape is the groom, which is not an equilibrium under
gravity, so hair sags in the first frames. :func:`potentia.sag_free` (``pt.strands(..., sag_free=True)``)
changes the rest lengths, angles and twists so that the given shape balances gravity.
"""

# %%
# A coil spring of hair
# ---------------------
# Ten turns of radius 5 mm, 24 points a turn, clamped by three root points (which fix the root's direction
# and its turn about that direction). The load (a gravity scaled so that the closed form stretches the coil
# by 5 % of its height, a linear regime) is applied and the coil settles under implicit Euler with air drag.
import matplotlib.pyplot as plt
import numpy as np

import potentia as pt

hair = pt.StrandMaterial()


def helix(radius, pitch_angle, turns, per_turn=24):
    phi = np.linspace(0.0, 2 * np.pi * turns, int(round(turns * per_turn)) + 1)
    return np.stack([radius * np.cos(phi), radius * np.sin(phi), -radius * np.tan(pitch_angle) * phi], axis=1)


def settle(system, steps, dt=0.01):
    z0 = system.x[-1, 2]
    pt.Simulator(system, dt, "implicit_euler").step(steps)
    return z0 - system.x[-1, 2]


R, turns = 0.005, 10
angles = np.radians([10.0, 20.0, 30.0, 45.0])
rows = []
for alpha in angles:
    x = helix(R, alpha, turns)
    L = turns * 2 * np.pi * R / np.cos(alpha)
    compliance = R**2 * (np.cos(alpha) ** 2 / hair.torsional_rigidity + np.sin(alpha) ** 2 / hair.bending_rigidity)
    weight = hair.linear_density * L  # kg
    g = 0.05 * L * np.sin(alpha) / (weight * L / 2 * compliance)  # m/s²: the closed form gives 5 % of the height
    delta = weight * g * L / 2 * compliance
    stretch = {}
    for model in ("elastic-rod", "bend-spring"):
        s = pt.strands([x], hair, fixed_root_points=3, model=model).system()
        s.add(pt.Gravity((0.0, 0.0, -g)))
        s.add(pt.Drag(2e-6))
        stretch[model] = settle(s, 1500)
    rows.append((delta, stretch["elastic-rod"], stretch["bend-spring"]))
    print(
        f"α = {np.degrees(alpha):4.1f}°: Kirchhoff {delta * 1e3:.3f} mm, "
        f"ElasticRod {stretch['elastic-rod'] * 1e3:.3f} mm ({stretch['elastic-rod'] / delta - 1:+.1%}), "
        f"bend springs alone {stretch['bend-spring'] * 1e3:.3f} mm"
    )
    assert abs(stretch["elastic-rod"] / delta - 1) < 0.05 and stretch["bend-spring"] > 2 * delta
rows = np.array(rows)

# %%
# A sag-free curl
# ---------------
# A curl of 20 cm, coil radius 5 mm, pitch 1 cm, under real gravity, built twice: with its shape as its
# rest shape, and with :func:`~potentia.strands`' ``sag_free=True``, which solves for the rest parameters
# that make the shape an equilibrium (a bounded Levenberg–Marquardt solve on the exact sparse
# ∂f/∂(rest) each term gives) and reports the residual force it left.
pitch = 0.01
alpha = np.arctan(pitch / (2 * np.pi * R))
curl = helix(R, alpha, 0.2 * np.cos(alpha) / (2 * np.pi * R))
paths = {}
for balanced in (False, True):
    st = pt.strands([curl], hair, fixed_root_points=3, sag_free=balanced)
    if balanced:
        print(st.sag_free_report)
    s = st.system()
    s.add(pt.Gravity())
    s.add(pt.Drag(1e-6))
    traj = pt.Simulator(s, 1 / 240, "implicit_euler").run(480, record_every=4)
    moved = np.linalg.norm(traj.positions - traj.positions[0], axis=2).max(axis=1)
    paths[balanced] = (traj, moved)
    print(f"sag_free={balanced}: largest displacement over 2 s {moved.max() * 1e3:.4g} mm")
    assert moved.max() < (1e-8 if balanced else 1.0)  # m

# %%
# The figure
fig = plt.figure(figsize=(13, 4.5))
ax1 = fig.add_subplot(1, 3, 1)
ax1.plot(np.degrees(angles), rows[:, 0] * 1e3, "k-", label="Kirchhoff")
ax1.plot(np.degrees(angles), rows[:, 1] * 1e3, "o", ms=8, label="ElasticRod")
ax1.plot(np.degrees(angles), rows[:, 2] * 1e3, "s", ms=6, label="bend springs alone")
ax1.set(xlabel="pitch angle α (°)", ylabel="stretch (mm)", yscale="log", title="a coil spring of hair")
ax1.legend()
ax2 = fig.add_subplot(1, 3, 2)
for balanced, (traj, moved) in paths.items():
    ax2.semilogy(traj.times, np.maximum(moved, 1e-12) * 1e3, label=f"sag_free={balanced}")
ax2.set(xlabel="t (s)", ylabel="largest displacement (mm)", title="a curl under gravity")
ax2.legend()
ax3 = fig.add_subplot(1, 3, 3, projection="3d")
ax3.plot(*curl.T, "k-", lw=2, alpha=0.3, label="groom")
for balanced, (traj, _) in paths.items():
    ax3.plot(*traj.positions[-1].T, lw=1, label=f"at 2 s, sag_free={balanced}")
ax3.set(title="the curls at 2 s", box_aspect=(1, 1, 3))
ax3.set_axis_off()
ax3.legend(loc="lower left", fontsize=8)
fig.tight_layout()
plt.show()
