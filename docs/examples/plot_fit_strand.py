r"""
A strand's material fitted to its recorded motion
=================================================

Which Young's modulus :math:`E` and damping ratio :math:`\zeta` make a simulated hair strand move like a
recorded one? :func:`potentia.fit` answers with L-BFGS-B on the exact gradient of

.. math::

    L(E, \zeta) = \sum_k \sum_i \| \mathbf x_i(t_k; E, \zeta) - \hat{\mathbf x}_i(t_k) \|^2,

which :func:`potentia.gradients` computes by the discrete adjoint of converged backward-Euler steps: one
transposed solve per step with the step's own matrix :math:`A = M - hD - h^2K`, and each term's exact
:math:`\partial \mathbf f / \partial \theta`. A :class:`potentia.StrandMaterial`'s fields reach the springs and bends
:func:`potentia.strands` built from it by the chain rule.
"""

# %%
# The recording
# -------------
# A strand of 8 points hangs from its root, built at its rest length, and is let go under gravity: its
# weight stretches it, and it bounces along its length, which shows its stretch stiffness and its damping.
# Here the "experiment" is itself a simulation with E = 3.9 GPa and ζ = 0.1, recorded every 5 steps of 10 µs.
import matplotlib.pyplot as plt
import numpy as np

import potentia as pt

curve = np.linspace([0.0, 0.0, 0.0], [0.0, 0.0, -0.3], 8)
dt = 1e-5


def build(values):
    material = pt.StrandMaterial(young_modulus=values["E"], damping_ratio=values["zeta"])
    system = pt.strands([curve], material, fixed_root_points=1).system()
    system.add(pt.Gravity())
    return system, {"E": (material, "young_modulus"), "zeta": (material, "damping_ratio")}


truth = {"E": 3.9e9, "zeta": 0.1}
system, _ = build(truth)
recorded = pt.Simulator(system, dt, integrator=pt.ImplicitEuler(newton_tol=1e-6)).run(60, record_every=5)

# %%
# The fit
# -------
# From E = 1 GPa and ζ = 0.5. Each simulation is one forward run over the recording and its adjoint.
result = pt.fit(build, recorded, {"E": 1e9, "zeta": 0.5}, bounds={"zeta": (0.0, 10.0)})
print(result)
errors = {name: abs(result.values[name] / truth[name] - 1.0) for name in truth}
print(f"relative errors: E {errors['E']:.1e}, zeta {errors['zeta']:.1e} after {result.simulations} simulations")
assert errors["E"] < 0.01 and errors["zeta"] < 0.01 and result.simulations <= 30

# %%
# What the fit saw
# ----------------
# Left, the loss of each simulation (relative to the first): L-BFGS-B on exact gradients reaches rounding
# in a few tens of simulations. Right, the tip's stretch over time, recorded and simulated at the initial
# and the fitted values.


def tip(values):
    s, _ = build(values)
    traj = pt.Simulator(s, dt, integrator=pt.ImplicitEuler(newton_tol=1e-6)).run(60, record_every=5)
    return traj.times * 1e3, (traj.positions[:, -1, 2] - curve[-1, 2]) * 1e6


fig, (left, right) = plt.subplots(1, 2, figsize=(10, 3.8))
left.semilogy(np.arange(1, len(result.history) + 1), np.asarray(result.history) / result.history[0], "o-")
left.set(xlabel="simulation", ylabel="L / L₀", title="loss per simulation")
t, z = tip(truth)
right.plot(t, z, "k-", lw=3, alpha=0.4, label="recorded (E = 3.9 GPa, ζ = 0.1)")
right.plot(*tip({"E": 1e9, "zeta": 0.5}), "--", label="start (E = 1 GPa, ζ = 0.5)")
right.plot(*tip(result.values), "o", ms=4, label="fitted")
right.set(xlabel="t (ms)", ylabel="tip displacement (µm)", title="the strand's tip")
right.legend(fontsize=8)
fig.tight_layout()
plt.show()
