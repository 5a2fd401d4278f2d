"""Differentiable simulation: exact gradients of a run through its converged implicit steps.

:func:`gradients` (and :func:`value_and_gradients`, which also returns the loss) differentiate a
:class:`Loss` of a :class:`~potentia.Simulator`'s run, such as :class:`PositionLoss`, with respect to
the initial state, the masses, the terms' parameters, a :class:`~potentia.StrandMaterial`'s fields and
the keys of a :class:`~potentia.RigidMotion`, by the discrete adjoint of
``ImplicitEuler(newton_tol=...)``'s steps (:mod:`potentia.adjoint.gradients`).
"""

from .gradients import gradients, value_and_gradients
from .loss import Loss, PositionLoss

__all__ = ["Loss", "PositionLoss", "gradients", "value_and_gradients"]
