r"""
A constraint of your own: beads on a hoop
=========================================

:class:`potentia.Constraint` turns any constraint function :math:`C(p) = 0` that you write with NumPy into
Witkin's penalty force (note §5),

.. math::

    U = \tfrac{k_s}{2} |C|^2, \qquad f = -J^\mathsf{T} (k_s C + k_d \dot C), \qquad J = \frac{\partial C}{\partial p},

with :math:`J` and every :math:`\nabla^2 C_r` obtained exactly by hyper-dual automatic differentiation, so the
force has exact Jacobians for implicit integration and you write no derivative at all.

Here the constraint keeps beads on a vertical hoop of radius :math:`R` in the x–z plane: two rows,
:math:`C = (\sqrt{x^2 + z^2} - R,\; y)`. A bead on a hoop under gravity is a pendulum of length :math:`R`,
whose period at amplitude :math:`\theta_0` is exactly

.. math::

    T(\theta_0) = 4 \sqrt{R / g}\; K\!\left(\sin^2 \tfrac{\theta_0}{2}\right),

with :math:`K(m)` the complete elliptic integral of the first kind (``scipy.special.ellipk``): :math:`2\pi
\sqrt{R/g}` for small swings, longer for large ones.
"""

# %%
# The constraint function
# -----------------------
# ``function(p)`` receives the positions of every instance, shape (m, k, 3) (here k = 1 bead per
# instance), and returns C of shape (m, r). Each bead is an instance of the same term, so all the beads are
# evaluated at once.
import matplotlib.pyplot as plt
import numpy as np
from scipy.special import ellipk

import potentia as pt

R, g = 1.0, 9.81  # m, m/s²


def on_hoop(p):
    q = p[:, 0]
    return np.stack([np.sqrt(q[:, 0] ** 2 + q[:, 2] ** 2) - R, q[:, 1]], axis=-1)


# %%
# Four beads, released at rest at four amplitudes
# -----------------------------------------------
# The beads do not interact; each starts on the hoop at angle :math:`\theta_0` from the bottom. The penalty
# stiffness :math:`k_s = 4 \cdot 10^4` N/m holds a 100 g bead within a fraction of a millimetre of the hoop
# (its radial oscillation, :math:`\sqrt{k_s/m} \approx 630` rad/s, is resolved by the 0.5 ms step of
# velocity Verlet). Witkin's damping :math:`k_d` acts on :math:`\dot C` alone, so it damps the bead's
# oscillation across the hoop and leaves its swing along the hoop alone: :math:`k_d = 20` N s/m is about a
# sixth of critical for the radial mode.
amplitudes = np.radians([10.0, 45.0, 90.0, 150.0])
x0 = np.stack([R * np.sin(amplitudes), np.zeros(4), -R * np.cos(amplitudes)], axis=1)
beads = pt.ParticleSystem(x0, masses=0.1)
hoop = beads.add(pt.Constraint(np.arange(4)[:, None], on_hoop, stiffness=4e4, damping=20.0))
beads.add(pt.Gravity((0.0, 0.0, -g)))
print(pt.check_derivatives(beads))

traj = pt.Simulator(beads, dt=5e-4, integrator="verlet").run(16_000, record_every=4)  # 8 s

# %%
# The periods against the elliptic integral
# -----------------------------------------
# A bead released at rest passes the bottom (x = 0) twice a period; the times of those passes, interpolated
# between frames, give the measured period. The penalty lets the beads ride a little outside the hoop, by up
# to about 0.1 mm at the bottom of the widest swing, which lengthens the pendulum and its period by a few
# parts in 10⁵.
exact = 4 * np.sqrt(R / g) * ellipk(np.sin(amplitudes / 2) ** 2)
measured = []
for b in range(4):
    x = traj.positions[:, b, 0]
    k = np.flatnonzero(np.sign(x[:-1]) != np.sign(x[1:]))
    crossings = traj.times[k] - x[k] * (traj.times[k + 1] - traj.times[k]) / (x[k + 1] - x[k])
    measured.append(2 * np.diff(crossings).mean())
    print(
        f"θ0 = {np.degrees(amplitudes[b]):5.1f}°: T = {measured[-1]:.5f} s, exact {exact[b]:.5f} s "
        f"({measured[-1] / exact[b] - 1:+.1e})"
    )
C = np.array([on_hoop(traj.positions[f][:, None]) for f in range(len(traj))])
print(f"largest |C| over the run: {np.abs(C).max() * 1e6:.1f} µm")
assert np.allclose(measured, exact, rtol=1e-4) and np.abs(C).max() < 2e-4

# %%
# The figure: the swings, the periods, and how far the beads leave the hoop
fig, (ax1, ax2, ax3) = plt.subplots(1, 3, figsize=(14, 4.2))
angle = np.linspace(0, 2 * np.pi, 200)
ax1.plot(R * np.cos(angle), R * np.sin(angle), "k-", lw=4, alpha=0.15)
for b in range(4):
    ax1.plot(
        traj.positions[::10, b, 0],
        traj.positions[::10, b, 2],
        ".",
        ms=2,
        label=f"θ0 = {np.degrees(amplitudes[b]):.0f}°",
    )
ax1.set(aspect="equal", xlabel="x (m)", ylabel="z (m)", title="beads on a hoop")
ax1.legend(loc="upper right", fontsize=8)
theta = np.radians(np.linspace(1, 170, 200))
ax2.plot(np.degrees(theta), 4 * np.sqrt(R / g) * ellipk(np.sin(theta / 2) ** 2), "k-", label="4 √(R/g) K(sin²(θ0/2))")
ax2.axhline(2 * np.pi * np.sqrt(R / g), color="k", ls=":", label="2π √(R/g)")
ax2.plot(np.degrees(amplitudes), measured, "o", ms=8, label="simulated")
ax2.set(xlabel="amplitude θ0 (°)", ylabel="period (s)", title="the pendulum's period")
ax2.legend()
for b in range(4):
    ax3.plot(traj.times, C[:, b, 0] * 1e6, lw=0.6)
ax3.set(xlabel="t (s)", ylabel="C₀ = r − R (µm)", title="the penalty's give")
fig.tight_layout()
plt.show()
