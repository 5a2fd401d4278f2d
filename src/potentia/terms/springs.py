"""Damped springs of the note's §5 (Witkin's constraint forces with closed-form J)."""

from __future__ import annotations

import numpy as np

from . import _kernels as kern
from .pair import LinearPair, RadialPair


class ZeroLengthSpring(LinearPair):
    """Zero-rest-length damped spring, C = p_k − p_l (note §5).

    U = ks/2 |p_k − p_l|², and the Witkin force f = −Jᵀ(ks C + kd dC/dt)::

        f_i = −(δ_ki − δ_li)(ks (p_k − p_l) + kd (v_k − v_l))

    Parameters
    ----------
    pairs : (m, 2) int array
    stiffness : float or (m,) array, ks >= 0 (N/m)
    damping : float or (m,) array, kd >= 0 (N s/m)
    """

    def __init__(self, pairs, stiffness, damping=0.0) -> None:
        super().__init__(pairs)
        self.stiffness = self._coefficient(stiffness, "stiffness")
        self.damping = self._coefficient(damping, "damping")
        self._setup(self.stiffness, self.damping)


class Spring(RadialPair):
    """Damped spring with rest length, C = |p_k − p_l| − L (note §5).

    U = ks/2 (l − L)² (profile ``SPRING`` of ``_kernels.radial_profile``), and::

        f_i = −(δ_ki − δ_li) u (ks (l − L) + kd uᵀ(v_k − v_l))

    The elastic Jacobian is −ks [u uᵀ + (1 − L/l) P] (see the Theory page, :doc:`/theory/constraints`), indefinite
    when compressed (l < L). ``ParticleSystem.jacobians(definite=True)``,
    the default inside ``implicit_euler``, clamps (1 − L/l) at 0 and drops the
    non-symmetric damping block; ``definite=False`` gives the exact blocks.

    Parameters
    ----------
    pairs : (m, 2) int array
    stiffness : float or (m,) array, ks >= 0 (N/m)
    damping : float or (m,) array, kd >= 0 (N s/m)
    rest_length : None, float or (m,) array, L >= 0 (m)
        None: the lengths of the pairs when the spring is added to a system.
    """

    kind = kern.SPRING
    rest_parameters = ("rest_length",)

    def __init__(self, pairs, stiffness, damping=0.0, rest_length=None) -> None:
        super().__init__(pairs)
        self.stiffness = self._coefficient(stiffness, "stiffness")
        self.damping = self._coefficient(damping, "damping")
        self.rest_length = None if rest_length is None else self._coefficient(rest_length, "rest_length")

    def bind(self, system) -> None:
        super().bind(system)
        if self.rest_length is None:
            self.rest_length = self.lengths(system.x)
        self._p0, self._p1 = self.stiffness, self.rest_length

    def rest_derivatives(self, name: str, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """∂f/∂L of every spring (see :meth:`Term.rest_derivatives`): +ks u on p_k, −ks u on p_l."""
        _rest_name(self, name)
        d = np.empty((self.size, 3))
        kern.separations(x, self._k, self._l, self._box, d)
        u = d / np.linalg.norm(d, axis=1)[:, None]
        D = np.stack([self.stiffness[:, None] * u, -self.stiffness[:, None] * u], axis=1)
        return np.stack([self._k, self._l], axis=1), D

    def set_rest(self, name: str, values) -> None:
        """Set the rest lengths L (m,) (m); every solver reads them afresh."""
        _rest_name(self, name)
        self.rest_length = self._p1 = self._coefficient(values, "rest_length")

    def tension(self, x: np.ndarray) -> np.ndarray:
        """Elastic tension ks (l − L) of every spring, shape (m,); positive when stretched."""
        return self.stiffness * (self.lengths(x) - self.rest_length)


def _rest_name(term, name: str) -> None:
    if name not in term.rest_parameters:
        raise ValueError(f"{term.label}: no rest parameter {name!r}; it has {', '.join(term.rest_parameters)}")
