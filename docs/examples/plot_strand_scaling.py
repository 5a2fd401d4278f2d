r"""
The strand solver's scaling
===========================

Implicit Euler solves a linear system :math:`(M - h\,\partial f/\partial v - h^2\,\partial f/\partial x)\,
\Delta v = h\,(f + h\,\partial f/\partial x\, v)` every step. When every element couples particles of one
strand (hair, ropes: springs, bends and twists between neighbours, per-particle colliders and fields), that
matrix is block-banded, one band per strand, and potentia's strand solver
(``ImplicitEuler(solver="strands")``, taken by the default ``"auto"`` whenever it applies) evaluates each
strand's forces and 3×3 blocks straight into its band and factors it by block Cholesky, in time linear in
the particle count, with no sparse matrix formed. The general path (``solver="general"``) assembles the
sparse Jacobians and solves them (banded LAPACK Cholesky for a system like this one).

This example times one implicit step of hanging hair on both paths over a range of sizes, and fits the
exponent of time against particles.
"""

# %%
# The systems
# -----------
# :func:`potentia.scenes.generators.hair` roots strands of human hair (16 points, 25 cm) on a spherical
# head; with gravity, each system is the ``hair`` scene at another strand count.
import time

import matplotlib.pyplot as plt
import numba
import numpy as np

import potentia as pt
from potentia.scenes import generators


def hair(strands: int) -> pt.ParticleSystem:
    s = generators.hair(strands=strands, points=16, material=pt.StrandMaterial()).system()
    s.add(pt.Gravity())
    return s


def step_time(strands: int, solver: str, repeats: int) -> float:
    """The shortest CPU time (s) of one implicit step, after a first step (which plans the solve)."""
    s = hair(strands)
    sim = pt.Simulator(s, dt=1 / 240, integrator="implicit_euler", solver=solver)
    times = []
    with sim.stepping():  # hold the stepping threads once around the loop
        sim.step()
        for _ in range(repeats):
            t0 = time.process_time()
            sim.step()
            times.append(time.process_time() - t0)
    return min(times)


# %%
# Both paths take the same step
# -----------------------------
# The strand solver is a faster way to the same linear solve, so both paths give the same state, to
# rounding.
a, b = hair(50), hair(50)
pt.Simulator(a, 1 / 240, "implicit_euler", solver="strands").step(10)
pt.Simulator(b, 1 / 240, "implicit_euler", solver="general").step(10)
print(f"after 10 steps the paths differ by {np.abs(a.x - b.x).max():.1e} m")
assert np.abs(a.x - b.x).max() < 1e-9

# %%
# Timing
# ------
# The shortest of a few steps each, in CPU time. The machine that builds the gallery is shared with other
# work, where a second thread that waits for a busy core slows a step many times over and the wall time
# counts the waits of other processes too: so the steps run on one thread here (a run steps on the
# caller's Numba threads, ``numba.set_num_threads``), and what is timed is the CPU time they take
# (``time.process_time``). Even so the figures are noisy; the ratio at each size, measured side by side, is
# the figure to read.
numba.set_num_threads(1)
sizes = np.array([20, 60, 200, 600, 2000])
timings = {solver: [] for solver in ("strands", "general")}
for n in sizes:
    for solver in timings:
        timings[solver].append(step_time(n, solver, repeats=5 if n < 1000 else 3))
    print(
        f"{n:5d} strands ({16 * n:6d} particles): strand solver {timings['strands'][-1] * 1e3:7.2f} ms, "
        f"general path {timings['general'][-1] * 1e3:7.2f} ms ({timings['general'][-1] / timings['strands'][-1]:.1f}×)"
    )

particles = 16 * sizes
for solver, t in timings.items():
    exponent = np.polyfit(np.log(particles[2:]), np.log(t[2:]), 1)[0]
    print(f"{solver}: time ∝ particles^{exponent:.2f} (fitted from {particles[2]} particles up)")

# %%
# The figure
fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 4.3))
for solver, t in timings.items():
    ax1.loglog(particles, np.array(t) * 1e3, "o-", label=f'solver="{solver}"')
ax1.loglog(particles, timings["strands"][-1] * 1e3 * particles / particles[-1], "k:", label="linear")
ax1.set(xlabel="particles", ylabel="one implicit step (ms)", title="time per step")
ax1.legend()
ax2.semilogx(particles, np.array(timings["general"]) / np.array(timings["strands"]), "o-")
ax2.set(xlabel="particles", ylabel="general / strand solver", title="the strand solver's speed-up", ylim=(0, None))
fig.tight_layout()
plt.show()
