"""pt.gradients against central differences of whole simulations, and its paths against each other."""

from __future__ import annotations

import numpy as np
import pytest
from problems import chain, cluster, hair, material

import potentia as pt

#: (problem, steps, instants' spacing, [(parameter, step of the central difference)])
CASES = {
    "chain": (chain, 15, 5, [("positions", 1e-6), ("velocities", 1e-6), ("masses", 1e-6), ("stiffness", 1e-5),
                             ("damping", 1e-6), ("rest_length", 1e-6), ("acceleration", 1e-6)]),
    # masses at 1e-5: at 1e-6 the converged steps' rounding (the strand solver's lanes sum in another order) left
    # their difference 1.08e-6 of the gradient away
    "hair": (hair, 20, 10, [("positions", 1e-9), ("velocities", 1e-7), ("masses", 1e-5),
                            ("root_translations", 1e-8), ("root_rotations", 1e-6), ("sphere_translations", 1e-8),
                            ("sphere_rotations", 1e-6), ("bend_stiffness", 1e-4), ("sphere_stiffness", 1e-4)]),
    "cluster": (cluster, 20, 5, [("positions", 1e-6), ("velocities", 1e-6), ("masses", 1e-6), ("epsilon", 1e-6),
                                 ("sigma", 1e-6)]),
    # young_modulus and damping_ratio at 1e-3: at 1e-4 the converged steps' rounding left their differences
    # within 1e-6 of the gradient by a factor of 1.1 only (9.6e-7; 1.8e-6 once on another thread count).
    "material": (material, 20, 10, [("young_modulus", 1e-3), ("radius", 1e-4), ("damping_ratio", 1e-3),
                                    ("bend_damping", 1e-3), ("density", 1e-4)]),
}  # fmt: skip


#: Parameters perturbed in proportion to their values.
RELATIVE = ("masses", "bend_stiffness", "sphere_stiffness", "young_modulus", "radius", "damping_ratio",
            "bend_damping", "density")  # fmt: skip


def _loss(build, steps, every):
    sim, _, _ = build()
    traj = sim.run(steps, record_every=every)
    rng = np.random.default_rng(7)
    targets = traj.positions[1:] + 0.01 * np.abs(traj.positions[1:]).max() * rng.normal(size=traj.positions[1:].shape)
    return pt.PositionLoss(targets, every, weights=np.linspace(1.0, 2.0, sim.system.n))


def _value(build, loss, values):
    sim, _, _ = build(values)
    total = 0.0
    for k in range(1, loss.count + 1):
        sim.step(loss.every)
        total += loss.value(k, sim.system.x, sim.system.v)
    return total


@pytest.mark.parametrize("name", list(CASES))
def test_every_gradient_matches_central_differences(name):
    build, steps, every, params = CASES[name]
    loss = _loss(build, steps, every)
    sim, specs, values = build()
    grads = pt.gradients(sim, steps, loss, [specs[key] for key, _ in params])
    rng = np.random.default_rng(11)
    for (key, eps), g in zip(params, grads, strict=True):
        base = np.asarray(values[key], dtype=float)
        assert g.shape == base.shape, key
        d = rng.normal(size=base.shape) * (np.abs(base) if key in RELATIVE else 1.0)
        if key in ("positions", "velocities") and name == "hair":
            d[:2] = 0.0  # the driven root: its initial state does not move a converged step
        if key in ("positions", "velocities") and name == "chain":
            d[0] = 0.0  # the fixed end
        fd = (_value(build, loss, {key: base + eps * d}) - _value(build, loss, {key: base - eps * d})) / (2 * eps)
        exact = float(np.sum(g * d))
        assert abs(exact - fd) <= 1e-6 * abs(fd), (key, exact, fd)


@pytest.mark.parametrize("name", ["chain", "hair"])
def test_strand_solver_and_general_path_agree(name):
    build, steps, every, params = CASES[name]
    loss = _loss(build, steps, every)
    out = {}
    for solver in ("strands", "general"):
        sim, specs, _ = build(solver=solver)
        out[solver] = pt.gradients(sim, steps, loss, [specs[key] for key, _ in params])
    # The two paths sum each particle's forces in different orders (the strand solver's lanes add a strand's
    # springs, bends and twists apart from its per-particle terms), and a stiff spring turns one ulp of a length
    # into about 1e-12 of the largest force: the gradients agree to rounding so amplified (seen: 1.02e-9 of the
    # largest for the hair's velocities), not to 1e-16.
    for (key, _), a, b in zip(params, out["strands"], out["general"], strict=True):
        assert np.abs(a - b).max() <= 1e-8 * np.abs(b).max(), key


def test_checkpointing_gives_the_same_gradients_and_leaves_the_run_at_its_end():
    build, steps, every, params = CASES["hair"]
    loss = _loss(build, steps, every)
    results = []
    for checkpoint in (None, 3, 7):
        sim, specs, _ = build()
        grads = pt.gradients(sim, steps, loss, [specs[key] for key, _ in params], checkpoint_every=checkpoint)
        results.append((grads, sim.system.x.copy(), sim.step_count, sim.time))
    reference = build()[0]
    reference.step(steps)
    for grads, x, count, time in results:
        for a, b in zip(grads, results[0][0], strict=True):
            assert np.abs(a - b).max() <= 1e-12 * np.abs(b).max()
        assert count == steps and time == pytest.approx(steps * 1e-3)
        assert np.abs(x - reference.system.x).max() <= 1e-12
