"""Forces that act on every particle alone: uniform gravity and linear drag."""

from __future__ import annotations

import numpy as np

from .. import _validate as check
from . import _kernels as kern
from .base import Term
from .elements import ParticleDrag, ParticleForces


class Gravity(Term):
    """Uniform gravitational field, U = −Σ_i m_i g·p_i, f_i = m_i g.

    Parameters
    ----------
    acceleration : (3,) array of float, optional
        g (m/s²), default (0, 0, −9.81): z is up.

    Raises
    ------
    ValueError
        If ``acceleration`` is not three finite numbers.
    """

    def __init__(self, acceleration=(0.0, 0.0, -9.81)) -> None:
        self.acceleration = check.vector3(acceleration, "Gravity: acceleration")

    def bind(self, system) -> None:
        self._masses = system.masses
        self._weights = system.masses[:, None] * self.acceleration  # m_i g, (n, 3)

    def energy(self, x, v) -> float:
        return -float(self._masses @ (x @ self.acceleration))

    def add_forces(self, x, v, f) -> None:
        f += self._weights

    def elements(self, x) -> tuple[ParticleForces]:
        """The weights m_i g as :class:`~potentia.terms.elements.ParticleForces`.

        Parameters
        ----------
        x : (n, 3) float64
            Positions (m).

        Returns
        -------
        tuple of ParticleForces
            One record of the (n, 3) weights (N).
        """
        return (ParticleForces(self._weights),)


class Drag(Term):
    """Linear drag f_i = −c_i v_i (dissipative: no potential).

    ∂f_i/∂v_i = −c_i I.

    Parameters
    ----------
    coefficient : float or (n,) array
        c >= 0 (kg/s), one for every particle or one per particle (checked when the term is added).
    """

    has_potential = False

    def __init__(self, coefficient) -> None:
        self._value = coefficient
        self.coefficient = None

    def bind(self, system) -> None:
        self.coefficient = check.coefficient(self._value, "Drag: coefficient", system.n)
        self._all = np.arange(system.n)
        self._D = -self.coefficient[:, None, None] * np.eye(3)

    def energy(self, x, v) -> float:
        return 0.0

    def add_forces(self, x, v, f) -> None:
        kern.drag_forces(self.coefficient, v, f)

    def add_jacobians(self, x, v, jac, definite) -> None:
        jac.add_particle_blocks(self._all, dfdv=self._D)

    def elements(self, x) -> tuple[ParticleDrag]:
        """The coefficients c_i as :class:`~potentia.terms.elements.ParticleDrag`.

        Parameters
        ----------
        x : (n, 3) float64
            Positions (m).

        Returns
        -------
        tuple of ParticleDrag
            One record of the (n,) coefficients (kg/s).
        """
        return (ParticleDrag(self.coefficient),)
