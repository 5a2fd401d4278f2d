"""Pair potentials of the note's §4: U = Σ_e k_e φ(|p_k − p_l|).

A pair term is written once, as the scalar profile φ(l) and its first two
derivatives, and lifted to forces and Jacobian blocks by the shared kernels
of :mod:`potentia.terms._kernels` (the jax-md way: write one function, lift
it). :class:`RadialPair` is that lifting; subclass it for a radial potential
of your own.
"""

from __future__ import annotations

import numpy as np

from .. import _validate as check
from . import _kernels as kern
from .base import Term


class PairTerm(Term):
    """Common base of two-particle terms: holds and validates ``pairs`` (m, 2)."""

    def __init__(self, pairs) -> None:
        self.pairs = check.index_tuples(pairs, f"{type(self).__name__}: pairs", 2)
        self._k = np.ascontiguousarray(self.pairs[:, 0])
        self._l = np.ascontiguousarray(self.pairs[:, 1])

    @property
    def size(self) -> int:
        """Number of pairs m."""
        return self.pairs.shape[0]

    def bind(self, system) -> None:
        check.indices_in_range(self.pairs, f"{self.label}: pairs", system.n)

    def _coefficient(self, value, name: str, **kw) -> np.ndarray:
        return check.coefficient(value, f"{self.label}: {name}", self.size, **kw)

    def lengths(self, x: np.ndarray) -> np.ndarray:
        """l_e = |p_k − p_l| for every pair, shape (m,)."""
        out = np.empty(self.size)
        kern.element_lengths(x, self._k, x, self._l, out)
        return out


class RadialPair(PairTerm):
    """A potential of the pair separation only: U = Σ_e φ_e(l_e), l = |p_k − p_l|.

    Subclasses override :meth:`phi`, :meth:`dphi` and :meth:`d2phi`, vectorised
    over the (m,) array of lengths. Forces and Jacobians follow from the note's
    §4 (chain rule through ∂l/∂p_k = uᵀ, and ∂u/∂p_k = P / l)::

        f_k = −φ'(l) u − kd (u·Δv) u,    f_l = −f_k
        ∂f_k/∂p_k = −[φ'' u uᵀ + (φ'/l) P]  (+ damping, see _kernels.axial_blocks)

    ``damping`` (m,) is the axial damping coefficient kd of the Witkin force
    (note §5); it is zero for the conservative pair potentials.

    Coincident particles (l ≤ ``COINCIDENT`` = 1e-30) exert no force on each other.
    """

    damping: np.ndarray

    def phi(self, l: np.ndarray) -> np.ndarray:
        """φ(l), shape (m,)."""
        raise NotImplementedError

    def dphi(self, l: np.ndarray) -> np.ndarray:
        """φ'(l), shape (m,)."""
        raise NotImplementedError

    def d2phi(self, l: np.ndarray) -> np.ndarray:
        """φ''(l), shape (m,)."""
        raise NotImplementedError

    def _safe(self, fn, l):
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            return np.where(l > kern.COINCIDENT, fn(l), 0.0)

    def energy(self, x, v) -> float:
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            return float(np.sum(self.phi(self.lengths(x))))

    def add_forces(self, x, v, f) -> None:
        dphi = self._safe(self.dphi, self.lengths(x))
        kern.axial_forces(x, v, self._k, x, v, self._l, dphi, self.damping, f, f)

    def add_jacobians(self, x, v, jac, definite) -> None:
        l = self.lengths(x)
        K = np.empty((self.size, 3, 3))
        D = np.empty((self.size, 3, 3))
        kern.axial_blocks(
            x, v, self._k, x, v, self._l,
            self._safe(self.dphi, l), self._safe(self.d2phi, l), self.damping, definite, K, D,
        )  # fmt: skip
        jac.add_pair_blocks(self.pairs, dfdx=K, dfdv=D if self.damping.any() else None)


class PowerLaw(RadialPair):
    """Power-law pair potential U = Σ k |p_k − p_l|^α (note §4, "Power law").

    ∂U/∂p_i = α k |d|^(α−1) (δ_ki − δ_li) ûᵀ (the note's last line; NOTES.md
    lists the typo in its first). With α = −1 and k = −G m_k m_l this is
    Newtonian gravity.

    Parameters
    ----------
    pairs : (m, 2) int array
    exponent : float or (m,) array
        α, any real number. For α < 1 the force is singular at contact; a
        coincident pair exerts no force (documented safe limit).
    k : float or (m,) array
        Coefficient; negative for attraction when α < 0.
    """

    def __init__(self, pairs, exponent, k=1.0) -> None:
        super().__init__(pairs)
        self.exponent = self._coefficient(exponent, "exponent", signed=True)
        self.k = self._coefficient(k, "k", signed=True)
        self.damping = np.zeros(self.size)

    def phi(self, l):
        return self.k * l**self.exponent

    def dphi(self, l):
        a = self.exponent
        return self.k * a * l ** (a - 1.0)

    def d2phi(self, l):
        a = self.exponent
        return self.k * a * (a - 1.0) * l ** (a - 2.0)


class Distance(PowerLaw):
    """Distance potential U = Σ k |p_k − p_l| (note §4, "Distance").

    ∂U/∂p_i = k (δ_ki − δ_li) ûᵀ. The power law with α = 1.
    """

    def __init__(self, pairs, k=1.0) -> None:
        super().__init__(pairs, 1.0, k)


class LinearPair(PairTerm):
    """A pair force linear in d = p_k − p_l and Δv = v_k − v_l (note §5, C = p_k − p_l).

    U = Σ ks/2 |d|²,  f_k = −(ks d + kd Δv),  ∂f_k/∂p_k = −ks I,  ∂f_k/∂v_k = −kd I.

    No direction is involved, so it is exact at d = 0 (no degenerate case).
    With ``definite`` a negative ks (a repulsive DistanceSquared) is clamped at 0.
    """

    def _setup(self, ks: np.ndarray, kd: np.ndarray) -> None:
        self._ks, self._kd = ks, kd
        eye = np.eye(3)
        self._K = -ks[:, None, None] * eye
        self._K_definite = -np.maximum(ks, 0.0)[:, None, None] * eye
        self._D = -kd[:, None, None] * eye if kd.any() else None

    def energy(self, x, v) -> float:
        d = x[self._k] - x[self._l]
        return float(0.5 * np.einsum("e,ei,ei->", self._ks, d, d))

    def add_forces(self, x, v, f) -> None:
        kern.linear_pair_forces(x, v, self._k, self._l, self._ks, self._kd, f)

    def add_jacobians(self, x, v, jac, definite) -> None:
        jac.add_pair_blocks(self.pairs, dfdx=self._K_definite if definite else self._K, dfdv=self._D)


class DistanceSquared(LinearPair):
    """Distance-squared potential U = Σ k |p_k − p_l|² (note §4, "Distance squared").

    ∂U/∂p_i = 2k (δ_ki − δ_li)(p_k − p_l)ᵀ: a zero-length spring of stiffness 2k.

    Parameters
    ----------
    pairs : (m, 2) int array
    k : float or (m,) array
        Coefficient (may be negative: a repulsive quadratic potential).
    """

    def __init__(self, pairs, k=1.0) -> None:
        super().__init__(pairs)
        self.k = self._coefficient(k, "k", signed=True)
        self._setup(2.0 * self.k, np.zeros(self.size))
