"""The integrator interface."""

from __future__ import annotations

import numpy as np

from ..system import ParticleSystem


class Integrator:
    """Base class of the time integrators.

    An integrator sees only the system's state (``x``, ``v``), its masses and
    fixed mask, and its derivative evaluations (``accelerations``, and for
    implicit methods ``forces`` and ``jacobians``). Subclasses override
    :meth:`advance`, which returns the new state without changing the system;
    the :class:`~potentia.Simulator` checks it and commits it. Fixed particles
    have zero acceleration (``ParticleSystem.accelerations``), so their
    positions never change.
    """

    #: The name by which ``Simulator(..., integrator=name)`` finds the class.
    name: str = ""

    def advance(self, system: ParticleSystem, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Return (x1, v1), the state one step of ``dt`` after the system's state."""
        raise NotImplementedError(f"{type(self).__name__} must override advance(system, dt)")

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"
