r"""
A cantilever against Euler–Bernoulli
====================================

A straight hair end of length :math:`L`, clamped at one end and held horizontal, sags under its own
weight. For a slender elastic rod of bending rigidity :math:`EI` and weight per length :math:`w = \rho A g`,
Euler–Bernoulli beam theory gives the deflection at distance :math:`s` from the clamp

.. math::

    \delta(s) = \frac{w s^2}{24\, E I} \left(6 L^2 - 4 L s + s^2\right), \qquad
    \delta(L) = \frac{w L^4}{8 E I},

valid while the sag is small against :math:`L`. Here the rod is :func:`potentia.strands` of human hair
(:class:`potentia.StrandMaterial`), whose particle masses, stretch and bend stiffnesses follow from the
material and the sampling, so that the same curve sampled more finely is the same rod and the discrete
sag converges to the closed form.
"""

# %%
# The rod and its clamp
# ---------------------
# The strand is sampled at ``segments + 2`` points, the first two fixed (``fixed_root_points=2``, the
# default), at :math:`x = -\ell` and :math:`x = 0`: together they clamp both the root and its direction.
# The free length is then :math:`L` exactly. Gravity is a :class:`potentia.Gravity` term.
import time

import matplotlib.pyplot as plt
import numpy as np
import scipy.sparse.linalg as spla

import potentia as pt

g = 9.81  # m/s²
hair = pt.StrandMaterial()  # human hair: ρ = 1320 kg/m³, r = 40 µm, E = 3.9 GPa
L = 0.02  # m: a 2 cm hair end, which sags by under 1 % of its length (the linear regime)
w = hair.linear_density * g  # N/m
exact_tip = w * L**4 / (8 * hair.bending_rigidity)
print(f"E I = {hair.bending_rigidity:.3e} N m², w = {w:.3e} N/m, w L⁴/8EI = {exact_tip * 1e6:.2f} µm")


def cantilever(segments: int) -> pt.ParticleSystem:
    ell = L / segments
    x = np.zeros((segments + 2, 3))
    x[:, 0] = ell * np.arange(-1, segments + 1)
    s = pt.strands([x], hair).system()
    s.add(pt.Gravity((0.0, 0.0, -g)))
    return s


# %%
# Letting it fall: implicit Euler
# -------------------------------
# Released straight, the rod swings about its equilibrium with its first bending mode (a period of about
# 20 ms for 2 cm of hair). Implicit Euler, on the strand solver, at a time step of 1 ms, damps the swing
# numerically and the tip settles at the static sag.
s = cantilever(40)
sim = pt.Simulator(s, dt=1e-3, integrator="implicit_euler")
t0 = time.perf_counter()
traj = sim.run(500, record_every=2)
print(f"500 implicit steps of {s.n} particles in {time.perf_counter() - t0:.2f} s")
tip_history = -traj.positions[:, -1, 2]

# %%
# The equilibrium, exactly: Newton's method on the exact Jacobian
# ----------------------------------------------------------------
# The forces :math:`f(x)` and their exact Jacobian :math:`\partial f / \partial x` (``definite=False``)
# give Newton's method for the static equilibrium :math:`f(x) = 0` of the free particles: a handful of
# sparse solves, converged when every residual force is a tiny fraction of a particle's weight.


def settle(s: pt.ParticleSystem, tol: float = 1e-4) -> int:
    free = np.flatnonzero(~np.repeat(s.fixed, 3))
    for iteration in range(50):
        f = s.forces().ravel()
        if np.abs(f[free]).max() <= tol * s.masses.max() * g:
            return iteration
        K = s.jacobians(definite=False)[0].tocsc()[free][:, free]
        x = s.x.ravel().copy()
        x[free] -= spla.spsolve(K, f[free])
        s.x = x.reshape(-1, 3)
    raise RuntimeError("Newton's method did not converge")


settle(s)
print(
    f"after 0.5 s of implicit Euler the tip is at {tip_history[-1] * 1e6:.3f} µm; "
    f"the equilibrium at {-s.x[-1, 2] * 1e6:.3f} µm"
)

# %%
# Convergence with the sampling
# -----------------------------
# The discrete rod converges to Euler–Bernoulli at first order in the segment length.
counts = np.array([10, 20, 40, 80])
shapes, errors = {}, []
for n in counts:
    s = cantilever(n)
    iterations = settle(s)
    shapes[n] = s.x[1:].copy()
    errors.append(abs(-s.x[-1, 2] / exact_tip - 1))
    print(
        f"{n:3d} segments: tip {-s.x[-1, 2] * 1e6:8.3f} µm, relative error {errors[-1]:.2%} "
        f"({iterations} Newton iterations)"
    )
order = np.polyfit(np.log(counts), np.log(errors), 1)[0]
print(f"observed order of convergence: {-order:.2f}")
assert errors[-1] < 0.03 and 0.9 < -order < 1.1  # the gallery checks what it shows

# %%
# The figure: the sagged shapes against the closed form, the settling, and the error
fig, (ax1, ax2, ax3) = plt.subplots(1, 3, figsize=(13, 4))
s_line = np.linspace(0, L, 200)
ax1.plot(
    s_line * 100,
    -w * s_line**2 * (6 * L**2 - 4 * L * s_line + s_line**2) / (24 * hair.bending_rigidity) * 1e6,
    "k-",
    lw=2,
    label="Euler–Bernoulli",
)
for n in (10, 80):
    ax1.plot(shapes[n][:, 0] * 100, shapes[n][:, 2] * 1e6, "o", ms=3, label=f"{n} segments")
ax1.set(xlabel="x (cm)", ylabel="z (µm)", title="the sagged cantilever")
ax1.legend()
ax2.plot(traj.times * 1e3, tip_history * 1e6, label="implicit Euler, 40 segments")
ax2.axhline(exact_tip * 1e6, color="k", ls="--", label="w L⁴ / 8 E I")
ax2.set(xlabel="t (ms)", ylabel="tip sag (µm)", title="released straight, it settles")
ax2.legend()
ax3.loglog(counts, errors, "o-", label="|sag / closed form − 1|")
ax3.loglog(counts, errors[0] * counts[0] / counts, "k:", label="first order")
ax3.set(xlabel="segments", ylabel="relative error", title="convergence")
ax3.set_xticks(counts, [str(n) for n in counts], minor=False)
ax3.xaxis.set_minor_formatter(plt.NullFormatter())
ax3.legend()
fig.tight_layout()
plt.show()
