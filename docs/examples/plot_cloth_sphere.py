r"""
Cloth draped over a sphere
==========================

A square cloth of 30 × 30 particles, held flat above a ball, falls onto it and drapes, its corners
coming to rest on the floor. The cloth is a mass–spring sheet (structural, shear and bend springs of the note's
§5, :class:`potentia.Spring`) from :func:`potentia.scenes.generators.cloth`; the ball and the floor are
penalty colliders (:class:`potentia.Sphere`, :class:`potentia.Plane`, §5 one-sided:
:math:`U = \tfrac{k}{2} \min(\phi, 0)^2` of the signed distance :math:`\phi`), and implicit Euler steps it.
A cloth is not strand-shaped, so the general path solves each step (banded Cholesky on a sheet this small).

What can be checked: at rest, the colliders carry the cloth's whole weight, and the springs, whose forces
come in equal and opposite pairs, add nothing to the total.
"""

# %%
# The cloth, laid flat
# --------------------
# The generator hangs a sheet in the x–z plane; turning its particles into the x–y plane and raising it
# changes no spring's rest length (each is the length as built).
import matplotlib.pyplot as plt
import numpy as np

import potentia as pt
from potentia.scenes import generators

n, size, g = 30, 1.0, 9.81
cloth = generators.cloth(width=size, height=size, nx=n, ny=n, mass=5e-4, stiffness=200.0, shear_stiffness=20.0,
                         bend_stiffness=0.05, damping=0.05, fixed="none").system()  # fmt: skip
flat = cloth.x.copy()
cloth.x = np.stack([flat[:, 0] - size / 2, flat[:, 2] + size / 2, np.full(len(flat), 0.45)], axis=1)
ball = cloth.add(pt.Sphere(center=(0.0, 0.0, 0.25), radius=0.25, stiffness=200.0, damping=0.02))
floor = cloth.add(pt.Plane(point=(0.0, 0.0, 0.0), normal=(0.0, 0.0, 1.0), stiffness=200.0, damping=0.02))
cloth.add(pt.Gravity((0.0, 0.0, -g)))
cloth.add(pt.Drag(5e-4))
print(
    f"{cloth.n} particles, {sum(t.size for t in cloth.terms if isinstance(t, pt.Spring))} springs, "
    f"{cloth.masses.sum() * 1e3:.0f} g"
)

# %%
# The fall
# --------
sim = pt.Simulator(cloth, dt=1 / 120, integrator="implicit_euler")
traj = sim.run(360, record_every=15)  # 3 s, a frame every 0.125 s
print(f"solved by the {sim.integrator.last_solver} solver; kinetic energy at the end {traj.kinetic_energy[-1]:.1e} J")

# %%
# The balance of forces at rest
# -----------------------------
# ``ParticleSystem.forces(terms=[...])`` gives the forces of chosen terms alone.
weight = cloth.masses.sum() * g
carried = {name: cloth.forces(terms=[t]).sum(axis=0)[2] for name, t in (("ball", ball), ("floor", floor))}
springs = [t for t in cloth.terms if isinstance(t, pt.Spring)]
print(
    f"weight {weight:.5f} N; the ball carries {carried['ball']:.5f} N, the floor {carried['floor']:.5f} N: "
    f"together {sum(carried.values()) / weight - 1:+.1e} of the weight"
)
assert abs(sum(carried.values()) / weight - 1) < 1e-3
print(f"the springs' total force: {np.abs(cloth.forces(terms=springs).sum(axis=0)).max():.1e} N")
print(f"deepest into the ball: {(ball.radius - np.linalg.norm(cloth.x - ball.center, axis=1).min()) * 1e3:.2f} mm")

# %%
# The figure: the cloth at four moments
fig = plt.figure(figsize=(13, 3.6))
u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 30), np.linspace(0, np.pi, 15))
for k, frame in enumerate((0, 2, 4, len(traj) - 1)):
    ax = fig.add_subplot(1, 4, k + 1, projection="3d")
    surface = ball.center[:, None, None] + ball.radius * np.array(
        [np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v)]
    )
    ax.plot_surface(*surface, color="lightsteelblue", alpha=0.5, linewidth=0)
    grid = traj.positions[frame].reshape(n, n, 3)
    ax.plot_wireframe(grid[..., 0], grid[..., 1], grid[..., 2], color="firebrick", linewidth=0.5)
    ax.set(
        xlim=(-0.5, 0.5),
        ylim=(-0.5, 0.5),
        zlim=(0, 0.6),
        box_aspect=(1, 1, 0.6),
        title=f"t = {traj.times[frame]:.2f} s",
    )
    ax.view_init(elev=20, azim=-60)
    ax.set_axis_off()
fig.tight_layout()
plt.show()
