"""Forces that act on every particle alone: uniform gravity and linear drag."""

from __future__ import annotations

import numpy as np

from .. import _validate as check
from . import _kernels as kern
from .base import Term
from .elements import ParticleDrag, ParticleForces
from .parameters import componentwise, derivatives_doc, per_particle, setter_doc, validated


class Gravity(Term):
    """Uniform gravitational field, U = −Σ_i m_i g·p_i, f_i = m_i g.

    The force reads the system's masses (``uses_masses``): f_i = m_i g gives ∂f_i/∂m_i = g
    (:meth:`mass_derivatives`) and ∂f_i/∂g = m_i I (:meth:`parameter_derivatives`, parameter
    ``acceleration``).

    Parameters
    ----------
    acceleration : (3,) array, g in m/s² (default (0, 0, −9.81): z is up).
    """

    parameters = ("acceleration",)
    uses_masses = True

    def __init__(self, acceleration=(0.0, 0.0, -9.81)) -> None:
        self.acceleration = check.vector3(acceleration, "Gravity: acceleration")
        self._masses = None

    def bind(self, system) -> None:
        self._masses = system.masses
        self._weigh()

    def _weigh(self) -> None:
        self._weights = self._masses[:, None] * self.acceleration  # m_i g, (n, 3)

    def energy(self, x, v) -> float:
        return -float(self._masses @ (x @ self.acceleration))

    def add_forces(self, x, v, f) -> None:
        f += self._weights

    def elements(self, x) -> tuple[ParticleForces]:
        """The weights m_i g as :class:`~potentia.terms.elements.ParticleForces`."""
        return (ParticleForces(self._weights),)

    @derivatives_doc(
        "∂f/∂g: component a of g moves every particle's force by m_i e_a (the system's masses: it must be in one).",
        ('name : {"acceleration"}', "g (m/s²), three entries."),
        ("(3, n) int64", "Every particle, for each component of g."),
        ("(3, n, 3) float64", "D[a, i] = ∂f_i/∂g_a = m_i e_a (kg)."),
    )
    def parameter_derivatives(self, name: str, x: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self._check_parameter(name)
        return componentwise(self._bound_masses())

    @setter_doc(
        "Set ``acceleration`` g (m/s²).", '{"acceleration"}', ("(3,) array_like", "The new g (m/s²)."), "not finite"
    )
    def set_parameter(self, name: str, values) -> None:
        self._check_parameter(name)
        self.acceleration = validated(self, name, values, signed=True)
        if self._masses is not None:
            self._weigh()

    def mass_derivatives(self, x: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """∂f_i/∂m_i = g, particle by particle (see :meth:`Term.mass_derivatives`).

        Parameters
        ----------
        x : (n, 3) float64
            Positions (m); unused.
        v : (n, 3) float64
            Velocities (m/s); unused.

        Returns
        -------
        elements : (n, 1) int64
            Particle j for the mass m_j.
        D : (n, 1, 3) float64
            The acceleration g (N/kg), in every row.
        """
        return per_particle(np.broadcast_to(self.acceleration, (x.shape[0], 3)))

    def _bound_masses(self) -> np.ndarray:
        if self._masses is None:
            raise ValueError("Gravity: the term is not in a system yet (ParticleSystem.add it first)")
        return self._masses


class Drag(Term):
    """Linear drag f_i = −c_i v_i (dissipative: no potential).

    ∂f_i/∂v_i = −c_i I, and ∂f_i/∂c_i = −v_i (parameter ``coefficient``).

    Parameters
    ----------
    coefficient : float or (n,) array, c >= 0 (kg/s)
    """

    has_potential = False
    parameters = ("coefficient",)

    def __init__(self, coefficient) -> None:
        self._value = coefficient
        self.coefficient = None

    def bind(self, system) -> None:
        self._coefficients(check.coefficient(self._value, "Drag: coefficient", system.n))
        self._all = np.arange(system.n)

    def _coefficients(self, c: np.ndarray) -> None:
        self.coefficient = c
        self._D = -c[:, None, None] * np.eye(3)

    def energy(self, x, v) -> float:
        return 0.0

    def add_forces(self, x, v, f) -> None:
        kern.drag_forces(self.coefficient, v, f)

    def add_jacobians(self, x, v, jac, definite) -> None:
        jac.add_particle_blocks(self._all, dfdv=self._D)

    def elements(self, x) -> tuple[ParticleDrag]:
        """The coefficients c_i as :class:`~potentia.terms.elements.ParticleDrag`."""
        return (ParticleDrag(self.coefficient),)

    @derivatives_doc(
        "∂f_i/∂c_i = −v_i, the drag's own force (``_kernels.drag_forces``) at c = 1.",
        ('name : {"coefficient"}', "c (kg/s), one entry per particle."),
        ("(n, 1) int64", "Particle i for entry i."),
        ("(n, 1, 3) float64", "−v_i (m/s)."),
    )
    def parameter_derivatives(self, name: str, x: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self._check_parameter(name)
        f = np.zeros_like(v)
        kern.drag_forces(np.ones(len(v)), v, f)
        return per_particle(f)

    @setter_doc(
        "Set ``coefficient`` c (kg/s), >= 0 (the term must be in a system).",
        '{"coefficient"}',
        ("(n,) array_like", "The new coefficients (kg/s), >= 0."),
    )
    def set_parameter(self, name: str, values) -> None:
        self._check_parameter(name)
        self._coefficients(validated(self, name, values))
