"""Damped springs of the note's §5 (Witkin's constraint forces with closed-form J)."""

from __future__ import annotations

import numpy as np

from . import _kernels as kern
from .pair import LinearPair, RadialPair
from .parameters import derivatives_doc, setter_doc, validated

#: The layout of every pair term's parameter derivatives.
PAIRS = ("(m, 2) int64", "The pairs (k, l).")


class ZeroLengthSpring(LinearPair):
    """Zero-rest-length damped spring, C = p_k − p_l (note §5).

    U = ks/2 ‖p_k − p_l‖², and the Witkin force f = −Jᵀ(ks C + kd dC/dt)::

        f_i = −(δ_ki − δ_li)(ks (p_k − p_l) + kd (v_k − v_l))

    Parameters
    ----------
    pairs : (m, 2) int array
        The particles (k, l) of each spring.
    stiffness : float or (m,) array
        ks >= 0 (N/m).
    damping : float or (m,) array, optional
        kd >= 0 (N s/m), default 0.

    Raises
    ------
    ValueError
        If ``pairs`` is not an (m, 2) array of indices, or a coefficient is negative, not finite or of
        the wrong length.
    """

    parameters = ("stiffness", "damping")

    def __init__(self, pairs, stiffness, damping=0.0) -> None:
        super().__init__(pairs)
        self.stiffness = self._coefficient(stiffness, "stiffness")
        self.damping = self._coefficient(damping, "damping")
        self._setup(self.stiffness, self.damping)

    @derivatives_doc(
        """∂f/∂ks or ∂f/∂kd of every spring (note §5, C = p_k − p_l).

        The force f_k = −(ks d + kd Δv) is linear in both: ∂f_k/∂ks = −d and ∂f_k/∂kd = −Δv,
        the spring's own force at (ks, kd) = (1, 0) and (0, 1) (``_kernels.linear_pair_forces``).""",
        ('name : {"stiffness", "damping"}', "ks (N/m) or kd (N s/m)."),
        PAIRS,
        ("(m, 2, 3) float64", "∂f_k/∂θ_e and ∂f_l/∂θ_e = −∂f_k/∂θ_e (m or m/s)."),
    )
    def parameter_derivatives(self, name: str, x: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self._check_parameter(name)
        one, zero = np.ones(self.size), np.zeros(self.size)
        return self._linear_forces(x, v, *((one, zero) if name == "stiffness" else (zero, one)))

    @setter_doc(
        "Set ``stiffness`` ks (N/m) or ``damping`` kd (N s/m).",
        '{"stiffness", "damping"}',
        ("(m,) array_like", "The new values, >= 0."),
    )
    def set_parameter(self, name: str, values) -> None:
        self._check_parameter(name)
        setattr(self, name, validated(self, name, values))
        self._setup(self.stiffness, self.damping)


class Spring(RadialPair):
    """Damped spring with rest length, C = ‖p_k − p_l‖ − L (note §5).

    U = ks/2 (l − L)² (profile ``SPRING`` of ``_kernels.radial_profile``), and::

        f_i = −(δ_ki − δ_li) u (ks (l − L) + kd uᵀ(v_k − v_l))

    The elastic Jacobian is −ks [u uᵀ + (1 − L/l) P] (see the Theory page, :doc:`/theory/constraints`), indefinite
    when compressed (l < L). ``ParticleSystem.jacobians(definite=True)``,
    the default inside ``implicit_euler``, clamps (1 − L/l) at 0 and drops the
    non-symmetric damping block; ``definite=False`` gives the exact blocks.

    Parameters
    ----------
    pairs : (m, 2) int array
        The particles (k, l) of each spring.
    stiffness : float or (m,) array
        ks >= 0 (N/m).
    damping : float or (m,) array, optional
        kd >= 0 (N s/m), default 0.
    rest_length : None, float or (m,) array, optional
        L >= 0 (m). None (default): the lengths of the pairs when the spring is added to a system.

    Raises
    ------
    ValueError
        If ``pairs`` is not an (m, 2) array of indices, or a coefficient is negative, not finite or of
        the wrong length.
    """

    kind = kern.SPRING
    rest_parameters = ("rest_length",)
    parameters = ("stiffness", "damping", "rest_length")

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

    @derivatives_doc(
        """∂f/∂ks, ∂f/∂kd or ∂f/∂L of every spring (note §5, C = l − L).

        With d = p_k − p_l, l = ‖d‖, u = d / l and Δv = v_k − v_l, the force
        f_k = −u (ks (l − L) + kd uᵀΔv) is linear in ks and kd: ∂f_k/∂ks = −(l − L) u and
        ∂f_k/∂kd = −(uᵀΔv) u are the spring's own force (``_kernels.axial_forces``) at (ks, kd) = (1, 0)
        and (0, 1); ∂f_k/∂L = ks u. A coincident pair (u undefined) exerts no force and has none.""",
        ('name : {"stiffness", "damping", "rest_length"}', "ks (N/m), kd (N s/m) or L (m)."),
        PAIRS,
        ("(m, 2, 3) float64", "∂f_k/∂θ_e and ∂f_l/∂θ_e = −∂f_k/∂θ_e (m, m/s or N/m)."),
    )
    def parameter_derivatives(self, name: str, x: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self._check_parameter(name)
        one, zero = np.ones(self.size), np.zeros(self.size)
        if name == "stiffness":
            return self._pair_forces(x, v, kern.SPRING, one, self.rest_length, zero)
        if name == "damping":
            return self._pair_forces(x, v, kern.SPRING, zero, self.rest_length, one)
        d = np.empty((self.size, 3))
        kern.separations(x, self._k, self._l, self._box, d)
        l = np.linalg.norm(d, axis=1)
        u = np.where((l > kern.COINCIDENT)[:, None], d / np.where(l > kern.COINCIDENT, l, 1.0)[:, None], 0.0)
        D = np.stack([self.stiffness[:, None] * u, -self.stiffness[:, None] * u], axis=1)
        return self.pairs, D

    @setter_doc(
        "Set ``stiffness`` ks (N/m), ``damping`` kd (N s/m) or ``rest_length`` L (m).",
        '{"stiffness", "damping", "rest_length"}',
        ("(m,) array_like", "The new values, >= 0."),
    )
    def set_parameter(self, name: str, values) -> None:
        self._check_parameter(name)
        setattr(self, name, validated(self, name, values))
        self._p0, self._p1 = self.stiffness, self.rest_length

    def tension(self, x: np.ndarray) -> np.ndarray:
        """Elastic tension ks (l − L) of every spring; positive when stretched.

        Parameters
        ----------
        x : (n, 3) float64
            Positions (m).

        Returns
        -------
        (m,) float64
            The tensions (N).
        """
        return self.stiffness * (self.lengths(x) - self.rest_length)
