r"""
Kepler's orbit and its period
=============================

Two bodies under Newton's gravity, :math:`U = -G m_1 m_2 / r`, move on ellipses about their centre of mass,
and the relative orbit of semi-major axis :math:`a` closes after the period

.. math::

    T = 2 \pi \sqrt{\frac{a^3}{G M}}, \qquad M = m_1 + m_2,

Kepler's third law. In potentia gravity between two particles is the note's §4 power law
:class:`potentia.PowerLaw`, :math:`U = k \, r^\alpha` with :math:`\alpha = -1` and :math:`k = -G m_1 m_2`. Velocity
Verlet, symplectic, keeps the energy bounded over many orbits.
"""

# %%
# Two bodies at periapsis
# -----------------------
# In units with :math:`G = 1`, a sun of mass 1 and a planet of mass 10⁻³ start at periapsis,
# :math:`r = a (1 - e)`, with the relative speed :math:`\sqrt{G M (1 + e) / r}` of an ellipse of eccentricity
# :math:`e`, placed so that the centre of mass is at rest at the origin.
import matplotlib.pyplot as plt
import numpy as np

import potentia as pt

G, m1, m2 = 1.0, 1.0, 1e-3
M = m1 + m2


def two_bodies(a: float, e: float) -> pt.ParticleSystem:
    r = a * (1 - e)
    speed = np.sqrt(G * M * (1 + e) / r)
    x = np.array([[-m2 / M * r, 0.0, 0.0], [m1 / M * r, 0.0, 0.0]])
    v = np.array([[0.0, -m2 / M * speed, 0.0], [0.0, m1 / M * speed, 0.0]])
    s = pt.ParticleSystem(x, v, masses=[m1, m2])
    s.add(pt.PowerLaw([[0, 1]], exponent=-1, k=-G * m1 * m2))
    return s


# %%
# The period, measured
# --------------------
# The relative position's angle, unwrapped, grows by :math:`2\pi` each orbit; the times at which it passes
# :math:`2\pi, 4\pi, \dots` (interpolated between frames) give the measured period. Each orbit takes
# 2,000 steps of velocity Verlet.
orbits = 4
measured, runs = {}, {}
for a in (0.5, 1.0, 2.0):
    e = 0.5
    s = two_bodies(a, e)
    T = 2 * np.pi * np.sqrt(a**3 / (G * M))
    traj = pt.Simulator(s, dt=T / 2000, integrator="verlet").run(orbits * 2000 + 200, record_every=4)
    rel = traj.positions[:, 1] - traj.positions[:, 0]
    angle = np.unwrap(np.arctan2(rel[:, 1], rel[:, 0]))
    passes = np.interp(2 * np.pi * np.arange(1, orbits + 1), angle, traj.times)
    measured[a] = np.diff(passes, prepend=0.0).mean()
    runs[a] = (traj, rel, T)
    E = traj.total_energy
    print(
        f"a = {a}: T = {measured[a]:.6f} (Kepler: {T:.6f}, relative error {measured[a] / T - 1:+.1e}); "
        f"energy drift {np.abs(E - E[0]).max() / abs(E[0]):.1e}"
    )
    assert abs(measured[a] / T - 1) < 1e-4 and np.abs(E - E[0]).max() < 1e-4 * abs(E[0])

# %%
# The orbit against the ellipse
# -----------------------------
# The relative orbit is the ellipse :math:`r(\theta) = a (1 - e^2) / (1 + e \cos\theta)` with the focus at the
# origin; the largest distance of a recorded point from it measures the accumulated error.
traj, rel, T = runs[1.0]
theta = np.linspace(0, 2 * np.pi, 400)
r_ellipse = 1.0 * (1 - 0.5**2) / (1 + 0.5 * np.cos(theta))
r_sim = np.linalg.norm(rel[:, :2], axis=1)
r_expected = 1.0 * (1 - 0.5**2) / (1 + 0.5 * np.cos(np.arctan2(rel[:, 1], rel[:, 0])))
print(f"largest distance from the ellipse after {orbits} orbits: {np.abs(r_sim - r_expected).max():.1e} (a = 1)")

fig, (ax1, ax2, ax3) = plt.subplots(1, 3, figsize=(14, 4.2))
ax1.plot(r_ellipse * np.cos(theta), r_ellipse * np.sin(theta), "k-", lw=3, alpha=0.3, label="ellipse")
ax1.plot(rel[:, 0], rel[:, 1], "C0-", lw=0.8, label=f"simulated, {orbits} orbits")
ax1.plot(0, 0, "o", color="orange", ms=10)
ax1.set(aspect="equal", xlabel="x", ylabel="y", title="relative orbit, a = 1, e = 0.5")
ax1.legend(loc="lower left")
ax2.plot(traj.times / T, (traj.total_energy - traj.total_energy[0]) / abs(traj.total_energy[0]))
ax2.set(xlabel="t / T", ylabel="(E − E₀) / |E₀|", title="energy: bounded, no drift over the orbits")
a_values = np.array(sorted(measured))
ax3.loglog(a_values, [measured[a] for a in a_values], "o", ms=8, label="measured")
a_line = np.geomspace(0.4, 2.5, 50)
ax3.loglog(a_line, 2 * np.pi * np.sqrt(a_line**3 / (G * M)), "k-", label="2π √(a³ / GM)")
ax3.set(xlabel="semi-major axis a", ylabel="period T", title="Kepler's third law")
ax3.legend()
fig.tight_layout()
plt.show()
