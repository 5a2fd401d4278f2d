r"""
The Lennard-Jones liquid's radial distribution function
=======================================================

The radial distribution function :math:`g(r)` is the density of atoms at distance :math:`r` from an atom,
relative to the mean density :math:`\rho`: the number of neighbours in a shell :math:`[r, r + dr)` is
:math:`\rho\, g(r)\, 4 \pi r^2 dr` on average. In a dilute gas only pairs interact, and
:math:`g(r) \to e^{-U(r)/k_B T}` as :math:`\rho \to 0`, a closed form; a dense liquid shows shells of
neighbours instead, peaks that fade into :math:`g = 1`.

Both are simulated here with :class:`potentia.LennardJones`,
:math:`U = 4\varepsilon[(\sigma/r)^{12} - (\sigma/r)^6]` cut off at :math:`r_c = 2.5\sigma`, in a periodic box
(``ParticleSystem(..., box=...)``, every separation by minimum image) and in reduced units
(:math:`\varepsilon = \sigma = m = k_B = 1`), with velocity Verlet.
"""

# %%
# Atoms on a lattice, melted
# --------------------------
# :func:`potentia.scenes.generators.lattice` fills a periodic box with an fcc lattice at a number density,
# with Maxwell–Boltzmann velocities at a temperature and no net momentum: 256 atoms at the liquid state of
# the classic benchmark (:math:`\rho^* = 0.8442`, started at :math:`T^* = 1.44`; as the lattice melts, half
# of the kinetic energy goes into potential energy), and 500 atoms of a dilute gas (:math:`\rho^* = 0.02`,
# :math:`T^* = 2`).
import matplotlib.pyplot as plt
import numpy as np

import potentia as pt
from potentia.scenes import generators


def simulate(density, temperature, cells, equilibrate, frames, every=10):
    atoms = generators.lattice("fcc", (cells,) * 3, density=density, temperature=temperature, seed=1).system()
    atoms.add(pt.LennardJones(epsilon=1.0, sigma=1.0, cutoff=2.5))
    sim = pt.Simulator(atoms, dt=0.005, integrator="verlet")
    sim.step(equilibrate)  # forget the lattice
    traj = sim.run(frames * every, record_every=every)
    kinetic_temperature = 2 * traj.kinetic_energy.mean() / (3 * atoms.n - 3)
    return atoms, traj, kinetic_temperature


# %%
# g(r) from the frames
# --------------------
# Every pair's separation by minimum image, :math:`d - L\,\mathrm{rint}(d / L)`, histogrammed and divided by
# what an ideal gas of the same density would put in each shell.


def rdf(positions, box, r_max, bins=120):
    n = positions.shape[1]
    i, j = np.triu_indices(n, k=1)
    counts = np.zeros(bins)
    for x in positions:
        d = x[j] - x[i]
        d -= box * np.rint(d / box)
        counts += np.histogram(np.linalg.norm(d, axis=1), bins=bins, range=(0.0, r_max))[0]
    edges = np.linspace(0.0, r_max, bins + 1)
    shell = 4.0 / 3.0 * np.pi * (edges[1:] ** 3 - edges[:-1] ** 3)
    ideal = len(positions) * 0.5 * n * (n - 1) / np.prod(box) * shell
    return 0.5 * (edges[1:] + edges[:-1]), counts / ideal


liquid, liquid_traj, T_liquid = simulate(0.8442, 1.44, 4, equilibrate=1000, frames=150)
r, g_liquid = rdf(liquid_traj.positions, liquid.box, r_max=liquid.box[0] / 2)
E = liquid_traj.total_energy
print(
    f"liquid: {liquid.n} atoms, T* = {T_liquid:.3f}, first peak g = {g_liquid.max():.2f} at r = "
    f"{r[np.argmax(g_liquid)]:.3f} σ; energy drift {(E[-1] - E[0]) / abs(E[0]):+.1e} (the unshifted cutoff)"
)
assert 2.5 < g_liquid.max() < 3.5 and abs(r[np.argmax(g_liquid)] - 1.1) < 0.1

gas, gas_traj, T_gas = simulate(0.02, 2.0, 5, equilibrate=1000, frames=400)
r_gas, g_gas = rdf(gas_traj.positions, gas.box, r_max=3.0, bins=60)

# %%
# The dilute limit, a closed form
# -------------------------------
# At :math:`\rho^* = 0.02` the gas's :math:`g(r)` is :math:`e^{-U(r)/k_B T}` to within corrections of order
# :math:`\rho`, at the gas's own kinetic temperature. The comparison's error is mostly the counting noise of
# the histogram.
U = 4 * (r_gas**-12 - r_gas**-6)
boltzmann = np.exp(-U / T_gas)
near = (r_gas > 0.95) & (r_gas < 2.5)
print(
    f"gas: {gas.n} atoms, T* = {T_gas:.3f}; g(r) against exp(−U/kT) over 0.95σ < r < 2.5σ: largest difference "
    f"{np.abs(g_gas[near] - boltzmann[near]).max():.3f}, mean {np.abs(g_gas[near] - boltzmann[near]).mean():.3f}"
)
assert np.abs(g_gas[near] - boltzmann[near]).mean() < 0.05
print(f"peak: simulated {g_gas.max():.3f}, exp(−U_min/kT) = {np.exp(1 / T_gas):.3f} at r = 2^(1/6) σ")

# %%
# The figure
fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 4.3))
ax1.plot(r, g_liquid, "C0-")
ax1.axhline(1.0, color="k", lw=0.8, ls=":")
ax1.set(xlabel="r / σ", ylabel="g(r)", title=f"liquid, ρ* = 0.8442, T* = {T_liquid:.2f}")
r_fine = np.linspace(0.85, 3.0, 300)
ax2.plot(r_fine, np.exp(-4 * (r_fine**-12 - r_fine**-6) / T_gas), "k-", label="exp(−U / k_B T)")
ax2.plot(r_gas, g_gas, "o", ms=4, label="simulated")
ax2.set(xlabel="r / σ", ylabel="g(r)", title=f"dilute gas, ρ* = 0.02, T* = {T_gas:.2f}")
ax2.legend()
fig.tight_layout()
plt.show()
