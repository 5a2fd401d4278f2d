"""Bad input to pt.gradients: one line naming the argument."""

from __future__ import annotations

import numpy as np
import pytest
from problems import chain

import potentia as pt


def _loss(n, every=5, count=2):
    return pt.PositionLoss(np.zeros((count, n, 3)), every)


def _refused(match, *args, **kwargs):
    with pytest.raises(ValueError, match=match) as info:
        pt.gradients(*args, **kwargs)
    assert "\n" not in str(info.value)


def test_a_parameter_the_term_does_not_have():
    sim, specs, _ = chain()
    spring = specs["stiffness"][0]
    _refused(r"parameters\[1\] = \(Spring, 'epsilon'\): Spring: no parameter 'epsilon'", sim, 10, _loss(6),
             ["positions", (spring, "epsilon")])  # fmt: skip


def test_a_term_of_another_system_and_unknown_names():
    sim, _, _ = chain()
    other, specs, _ = chain()
    _refused(r"parameters\[0\].*not a term of the simulator's system", sim, 10, _loss(6), [specs["stiffness"]])
    _refused(r"parameters\[0\] = 'mass'", sim, 10, _loss(6), ["mass"])
    _refused(r"parameters\[0\].*not a Term, a StrandMaterial or a RigidMotion", sim, 10, _loss(6), [(3, "k")])
    motion = pt.RigidMotion([0.0, 1.0])
    _refused(r"parameters\[0\].*drives no particle", sim, 10, _loss(6), [(motion, "translations")])


def test_a_loss_whose_gradient_has_the_wrong_shape():
    class Short(pt.Loss):
        def value(self, k, x, v):
            return 0.0

        def gradient(self, k, x, v):
            return np.zeros((len(x) - 1, 3)), np.zeros_like(v)

    sim, _, _ = chain()
    _refused(r"loss: Short.gradient\(\d, x, v\) returned dL/dx of shape \(5, 3\); expected \(6, 3\)", sim, 10,
             Short(5, 2), ["positions"])  # fmt: skip
    _refused("loss must be a potentia.Loss", sim, 10, "L2", ["positions"])
    _refused("steps = 8 ends before the loss's last instant, step 10", sim, 8, _loss(6), ["positions"])


def test_without_newton_tol_or_an_implicit_integrator():
    sim, _, _ = chain()
    linearised = pt.Simulator(sim.system, sim.dt, integrator=pt.ImplicitEuler())
    _refused(r"simulator: its ImplicitEuler has no newton_tol: the linearised step freezes K and D", linearised, 10,
             _loss(6), ["positions"])  # fmt: skip
    explicit = pt.Simulator(sim.system, sim.dt, integrator="rk4")
    _refused(r"simulator: its integrator is 'rk4'", explicit, 10, _loss(6), ["positions"])
    _refused("checkpoint_every must be an integer >= 1", sim, 10, _loss(6), ["positions"], checkpoint_every=0)
