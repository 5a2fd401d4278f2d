"""The scenes the fit tests refit: a hair strand, and a bob on a spring (its [[terms]] entry).

The strand: a hair strand hanging from its root, let go unstretched under gravity.

Its weight stretches it, and it bounces along its length: the frequency and the amplitude of the bounce
follow from E (through the segments' stiffness E A / ℓ), its decay from the damping ratio ζ of the
segments. The time step, 10 µs, resolves the bounce (about 9,000 rad/s), so that the damping is not
drowned in implicit Euler's own; 60 steps (0.6 ms) are most of one period of it, so that a trial E that
is 4 times too small (a bounce half as fast) is still on the same slope of the loss.
"""

from __future__ import annotations

import numpy as np

import potentia as pt
from potentia.io import TrajectoryWriter

POINTS, LENGTH = 16, 0.3  # m
DT, STEPS, EVERY = 1e-5, 60, 5  # s, steps, steps between frames
NEWTON_TOL = 1e-6  # pt.fit's default
TRUE = {"young_modulus": 3.9e9, "damping_ratio": 0.1}
START = {"young_modulus": 1e9, "damping_ratio": 0.5}

#: The same strand as a scene: [rope] with a material makes it through pt.strands, as build does.
SCENE = f"""
[scene]
name = "strand"

[simulation]
dt = {DT!r}
steps = {STEPS}
record_every = {EVERY}

[rope]
start = [0.0, 0.0, 0.0]
end = [0.0, 0.0, {-LENGTH!r}]
points = {POINTS}
fixed = "start"
material = {{ young_modulus = {TRUE["young_modulus"]!r}, damping_ratio = {TRUE["damping_ratio"]!r} }}
"""


def curve() -> np.ndarray:
    """The strand's points, as the scene's [rope] places them."""
    t = np.linspace(0.0, 1.0, POINTS)[:, None]
    return np.zeros(3) + t * (np.array([0.0, 0.0, -LENGTH]) - np.zeros(3))


def build(values: dict):
    """The strand of a material of E = values["young_modulus"] and ζ = values["damping_ratio"], under gravity."""
    material = pt.StrandMaterial(young_modulus=values["young_modulus"], damping_ratio=values["damping_ratio"])
    system = pt.strands([curve()], material, fixed_root_points=1).system()
    system.add(pt.Gravity())
    return system, {"young_modulus": (material, "young_modulus"), "damping_ratio": (material, "damping_ratio")}


def record(path) -> pt.Trajectory:
    """Run the strand of the true material with converged steps, writing every EVERY-th state to ``path``."""
    system, _ = build(TRUE)
    sim = pt.Simulator(system, DT, integrator=pt.ImplicitEuler(newton_tol=NEWTON_TOL))
    traj = sim.run(STEPS, EVERY)
    with TrajectoryWriter(path, system.masses, system.fixed, {"dt": DT, "record_every": EVERY}) as writer:
        for k in range(len(traj)):
            writer.append(int(traj.steps[k]), float(traj.times[k]), traj.positions[k], traj.velocities[k],
                          float(traj.kinetic_energy[k]), float(traj.potential_energy[k]))  # fmt: skip
    return traj


#: A bob on a vertical spring, a scene with a [[terms]] entry to fit (its stiffness and damping).
BOB = """
[simulation]
dt = 0.01
steps = 60
record_every = 5

[particles]
positions = [[0.0, 0.0, 0.0], [0.0, 0.0, -1.0]]
masses = 0.2
fixed = [0]

[[terms]]
type = "Spring"
pairs = [[0, 1]]
stiffness = 40.0
damping = 0.3
"""
