r"""
A hanging chain against the catenary
====================================

A chain of length :math:`S` hung between two points a span :math:`D` apart at the same height takes the
shape of a catenary,

.. math::

    z(x) = a \left[\cosh\frac{x - D/2}{a} - \cosh\frac{D}{2a}\right], \qquad 2 a \sinh\frac{D}{2a} = S,

the curve of an inextensible, perfectly flexible chain of uniform weight (Bernoulli, Leibniz and Huygens,
1691). Here the chain is 40 particles joined by :class:`potentia.Spring` segments whose rest lengths add
up to :math:`S = 1.2` m, hung between fixed ends 1 m apart. It starts straight (compressed), falls, swings,
and settles under :class:`potentia.Drag`. A stiffer spring stretches less, and the settled chain tends to
the catenary of its rest length.
"""

# %%
# The chain
# ---------
# :func:`potentia.scenes.generators.rope` builds the particles, the segments and the fixed ends. Implicit
# Euler steps even the stiffest chain here (its segments' period is under a millisecond) at 5 ms.
import matplotlib.pyplot as plt
import numpy as np
from scipy.optimize import brentq

import potentia as pt
from potentia.scenes import generators

D, S, points, mass = 1.0, 1.2, 40, 0.005  # m, m, particles, kg per particle
g = 9.81


def hang(stiffness: float, steps: int = 600, record_every: int = 20) -> tuple[pt.ParticleSystem, pt.Trajectory]:
    rope = generators.rope(
        end=(D, 0.0, 0.0), points=points, length=S, mass=mass, stiffness=stiffness, damping=0.05
    ).system()
    rope.add(pt.Gravity((0.0, 0.0, -g)))
    rope.add(pt.Drag(0.02))  # kg/s per particle: settles in about m / c = 0.25 s
    traj = pt.Simulator(rope, dt=5e-3, integrator="implicit_euler").run(steps, record_every)
    return rope, traj


# %%
# The catenary of the same length
# -------------------------------
# The parameter :math:`a` solves :math:`2 a \sinh(D / 2a) = S`, found by bracketing.
a = brentq(lambda a: 2 * a * np.sinh(D / (2 * a)) - S, 0.05, 10.0)
xs = np.linspace(0.0, D, 400)
catenary = a * (np.cosh((xs - D / 2) / a) - np.cosh(D / (2 * a)))
sag_exact = -catenary.min()
print(f"a = {a:.5f} m, catenary sag = {sag_exact:.5f} m")

# %%
# Three stiffnesses
# -----------------
# The segment stiffness k (N/m) sets the chain's stretch: the tension, about 1 N, stretches each segment by
# T / k. The sag approaches the catenary's as k grows; what remains at the stiffest is the lumping of the
# mass into 40 particles.
results = {}
for k in (2e3, 2e4, 2e5):
    rope, traj = hang(k)
    sag = -rope.x[:, 2].min()
    length = np.linalg.norm(np.diff(rope.x, axis=0), axis=1).sum()
    results[k] = (rope.x.copy(), traj)
    print(
        f"k = {k:8.0f} N/m: sag {sag:.5f} m ({sag / sag_exact - 1:+.2%} from the catenary), "
        f"length {length:.4f} m, kinetic energy left {traj.kinetic_energy[-1]:.1e} J"
    )

# %%
# The shape of the stiffest chain against the catenary, point by point
x_final = results[2e5][0]
z_exact = a * (np.cosh((x_final[:, 0] - D / 2) / a) - np.cosh(D / (2 * a)))
print(f"largest distance from the catenary (k = 2e5 N/m): {np.abs(x_final[:, 2] - z_exact).max() * 1e3:.2f} mm")
assert np.abs(x_final[:, 2] - z_exact).max() < 1e-3  # m

# %%
# The figure: the fall, and the settled chains
fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 4.5))
traj = results[2e5][1]
for i in range(0, len(traj), 3):
    ax1.plot(traj.positions[i, :, 0], traj.positions[i, :, 2], color=plt.cm.viridis(i / len(traj)), lw=1)
ax1.plot(xs, catenary, "k--", lw=1.5, label="catenary")
ax1.set(xlabel="x (m)", ylabel="z (m)", title="falling and settling (k = 2e5 N/m, every 0.3 s)", aspect="equal")
ax1.legend()
ax2.plot(xs, catenary, "k-", lw=2, label="catenary")
for k, (x, _) in results.items():
    ax2.plot(x[:, 0], x[:, 2], "o", ms=3, label=f"k = {k:g} N/m")
ax2.set(xlabel="x (m)", ylabel="z (m)", title="settled chains", aspect="equal")
ax2.legend()
fig.tight_layout()
plt.show()
