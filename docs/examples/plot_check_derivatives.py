r"""
Checking a term of your own
===========================

A force term of your own derives from :class:`potentia.Term` and gives its energy :math:`U`, its forces
:math:`f = -\partial U / \partial p` and, for implicit integration, the 3×3 blocks of :math:`\partial f /
\partial x` and :math:`\partial f / \partial v`. A wrong Jacobian does not stop a simulation: implicit Euler
still runs, only worse, which is why derivatives are checked, not trusted.
:func:`potentia.check_derivatives` compares every term's forces with central differences of its energy, and
its Jacobians with central differences of its forces; :func:`potentia.check_term` checks the whole protocol
a solver relies on (derivatives, definite blocks, elements, the same step on the strand solver's path and on
the general one, rigid-motion invariance where the term declares it).

The term here is a quartic trap: every particle is pulled towards a centre :math:`c` with

.. math::

    U = \frac{k}{4} \sum_i |p_i - c|^4, \qquad f_i = -k\, |d_i|^2 d_i, \qquad
    \frac{\partial f_i}{\partial p_i} = -k \left(|d_i|^2 I + 2\, d_i d_i^\mathsf{T}\right),
    \quad d_i = p_i - c.
"""

# %%
# The term
# --------
# ``energy``, ``add_forces`` (which *adds* into ``f``) and ``add_jacobians`` (which hands its per-particle
# blocks to the accumulator). ``Buggy`` forgets the :math:`2\, d d^\mathsf{T}` part of the Jacobian, the kind of
# mistake that is easy to make and hard to see in a simulation.
import matplotlib.pyplot as plt
import numpy as np
from scipy.special import gamma

import potentia as pt


class QuarticTrap(pt.Term):
    """U = k/4 Σ |p_i − c|⁴ over the given particles (k in J/m⁴, c in m)."""

    def __init__(self, particles, center, k: float) -> None:
        self.particles = np.asarray(particles, dtype=np.int64)
        self.center = np.asarray(center, dtype=float)
        self.k = float(k)

    def energy(self, x, v) -> float:
        d = x[self.particles] - self.center
        return 0.25 * self.k * float(np.sum(np.sum(d * d, axis=1) ** 2))

    def add_forces(self, x, v, f) -> None:
        d = x[self.particles] - self.center
        f[self.particles] -= self.k * np.sum(d * d, axis=1)[:, None] * d

    def add_jacobians(self, x, v, jac, definite) -> None:
        d = x[self.particles] - self.center
        r2 = np.sum(d * d, axis=1)
        blocks = -self.k * (r2[:, None, None] * np.eye(3) + 2.0 * d[:, :, None] * d[:, None, :])
        jac.add_particle_blocks(self.particles, dfdx=blocks)  # negative definite: fine for definite=True too


class Buggy(QuarticTrap):
    def add_jacobians(self, x, v, jac, definite) -> None:
        d = x[self.particles] - self.center
        r2 = np.sum(d * d, axis=1)
        jac.add_particle_blocks(self.particles, dfdx=-self.k * r2[:, None, None] * np.eye(3))


# %%
# The reports
# -----------
# At a random state, each row is the largest relative error of a comparison; the buggy term fails in
# :math:`\partial f / \partial x` only, and its forces still pass.
rng = np.random.default_rng(0)
s = pt.ParticleSystem(rng.normal(size=(5, 3)), masses=1.0)
trap = s.add(QuarticTrap(np.arange(5), center=(0.0, 0.0, 0.0), k=2.0))
print(pt.check_derivatives(s))
print(pt.check_term(trap, s))

wrong = pt.ParticleSystem(s.x, masses=1.0)
wrong.add(Buggy(np.arange(5), center=(0.0, 0.0, 0.0), k=2.0))
report = pt.check_derivatives(wrong)
print(report)
print("buggy term passes:", report.ok)
assert pt.check_derivatives(s).ok and pt.check_term(trap, s).ok and not report.ok

# %%
# What the check sees: the error against the step
# ------------------------------------------------
# Central differences of the forces, :math:`(f(x + h e_j) - f(x - h e_j)) / 2h`, differ from a correct
# Jacobian by :math:`O(h^2)` (truncation) until rounding, :math:`O(\epsilon / h)`, takes over; from a wrong one
# they differ by a constant however small :math:`h` is. This is what :func:`~potentia.check_derivatives`
# judges, at a step and at ten and a hundred times smaller.


def difference_error(system, h):
    K = system.jacobians(definite=False)[0].toarray()
    x0 = system.x.copy()
    numeric = np.empty_like(K)
    for j in range(K.shape[1]):
        step = np.zeros(x0.size)
        step[j] = h
        numeric[:, j] = (system.forces(x=x0 + step.reshape(-1, 3)) - system.forces(x=x0 - step.reshape(-1, 3))).ravel()
    numeric /= 2 * h
    return np.abs(K - numeric).max() / np.abs(K).max()


steps = np.geomspace(1e-8, 1e-1, 15)
errors = {"QuarticTrap": [difference_error(s, h) for h in steps], "Buggy": [difference_error(wrong, h) for h in steps]}

# %%
# The term in use: a quartic oscillator's period
# ----------------------------------------------
# A particle released at rest at distance :math:`A` from the centre oscillates with the period
#
# .. math::
#
#     T = \frac{4}{A} \sqrt{\frac{2m}{k}} \int_0^1 \frac{du}{\sqrt{1 - u^4}}
#       = \frac{4}{A} \sqrt{\frac{2m}{k}} \, \frac{\Gamma(1/4)^2}{4 \sqrt{2 \pi}},
#
# inversely proportional to the amplitude (unlike a spring's). Three particles at three amplitudes, in one
# trap, stepped by velocity Verlet:
amplitudes = np.array([0.5, 1.0, 2.0])
osc = pt.ParticleSystem(np.stack([amplitudes, np.zeros(3), np.zeros(3)], axis=1), masses=1.0)
osc.add(QuarticTrap(np.arange(3), center=(0.0, 0.0, 0.0), k=2.0))
traj = pt.Simulator(osc, dt=1e-3, integrator="verlet").run(20_000)
exact = 4 / amplitudes * np.sqrt(2 * 1.0 / 2.0) * gamma(0.25) ** 2 / (4 * np.sqrt(2 * np.pi))
# The period is the time between two upward passes through the centre, each interpolated between steps.
x = traj.positions[:, :, 0]
measured = []
for b, A in enumerate(amplitudes):
    ups = [
        np.interp(0.0, x[i : i + 2, b], traj.times[i : i + 2])
        for i in np.flatnonzero((x[:-1, b] < 0) & (x[1:, b] >= 0))
    ]
    measured.append(ups[1] - ups[0])
    print(f"A = {A}: T = {measured[-1]:.5f} s, closed form {exact[b]:.5f} s ({measured[-1] / exact[b] - 1:+.1e})")
    assert abs(measured[-1] / exact[b] - 1) < 1e-6

# %%
# The figure
fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 4.3))
for name, err in errors.items():
    ax1.loglog(steps, err, "o-", label=name)
ax1.loglog(steps, steps**2, "k:", label="h²")
ax1.set(xlabel="difference step h (m)", ylabel="max |K − K_fd| / max |K|", title="∂f/∂x against central differences")
ax1.legend()
A = np.linspace(0.3, 2.5, 100)
ax2.plot(A, 4 / A * gamma(0.25) ** 2 / (4 * np.sqrt(2 * np.pi)), "k-", label="closed form")
ax2.plot(amplitudes, measured, "o", ms=8, label="simulated")
ax2.set(xlabel="amplitude A (m)", ylabel="period T (s)", title="the quartic oscillator (m = 1 kg, k = 2 J/m⁴)")
ax2.legend()
fig.tight_layout()
plt.show()
