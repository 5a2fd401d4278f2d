"""Pair potentials of the note's §4: U = Σ_e k_e φ(|p_k − p_l|).

A pair term is written once, as the scalar profile φ(l) and its first two
derivatives, and lifted to forces and Jacobian blocks by the shared kernels
of :mod:`potentia.terms._kernels` (the jax-md way: write one function, lift
it). :class:`RadialPair` is that lifting; subclass it for a radial potential
of your own.
"""

from __future__ import annotations

import numba
import numpy as np

from .. import _validate as check
from . import _kernels as kern
from .base import ElementPartition, Term
from .elements import RadialPairs
from .parameters import SCALAR, derivatives_doc, element_forces, setter_doc, validated, whole


class PairTerm(Term):
    """Common base of two-particle terms: holds and validates ``pairs`` (m, 2).

    Each pair's separation d = p_k − p_l is the minimum image in a periodic box
    (``ParticleSystem(..., box=...)``; ``_kernels.separation``).
    """

    rigid_invariant = True

    _box = kern.OPEN_SPACE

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
        self._partition = ElementPartition(self.pairs, system.n)
        self._box = kern.image_box(system.box)

    def _coefficient(self, value, name: str, **kw) -> np.ndarray:
        return check.coefficient(value, f"{self.label}: {name}", self.size, **kw)

    def lengths(self, x: np.ndarray) -> np.ndarray:
        """l_e = |p_k − p_l| for every pair, shape (m,)."""
        out = np.empty(self.size)
        kern.element_lengths(x, self._k, x, self._l, self._box, out)
        return out


class RadialPair(PairTerm):
    """A potential of the pair separation only: U = Σ_e φ_e(l_e), l = |p_k − p_l|.

    Forces and Jacobians follow from the note's §4 (chain rule through
    ∂l/∂p_k = uᵀ, and ∂u/∂p_k = P / l)::

        f_k = −φ'(l) u − kd (u·Δv) u,    f_l = −f_k
        ∂f_k/∂p_k = −[φ'' u uᵀ + (φ'/l) P]  (+ damping, see _kernels.axial_blocks)

    **A radial potential of your own**: subclass and override :meth:`phi`,
    :meth:`dphi` and :meth:`d2phi`, vectorised over the (m,) array of lengths,
    and set ``self.damping`` (m,) (zeros for a conservative potential). The
    built-in ones (:class:`PowerLaw`, :class:`~potentia.Spring`) instead name a
    compiled profile of ``_kernels.radial_profile`` in ``kind`` and give its
    parameters in ``_p0``, ``_p1``, so that the whole evaluation is one
    parallel kernel.

    Coincident particles (l ≤ ``COINCIDENT`` = 1e-30) exert no force on each other.
    """

    kind: int = kern.TABLE
    damping: np.ndarray

    def phi(self, l: np.ndarray) -> np.ndarray:
        """φ(l), shape (m,)."""
        raise NotImplementedError(f"{type(self).__name__} must override phi(l) (see potentia.RadialPair)")

    def dphi(self, l: np.ndarray) -> np.ndarray:
        """φ'(l), shape (m,)."""
        raise NotImplementedError(f"{type(self).__name__} must override dphi(l) (see potentia.RadialPair)")

    def d2phi(self, l: np.ndarray) -> np.ndarray:
        """φ''(l), shape (m,)."""
        raise NotImplementedError(f"{type(self).__name__} must override d2phi(l) (see potentia.RadialPair)")

    def _profile(self, x) -> tuple[np.ndarray, np.ndarray]:
        """The per-element parameters of the kernels' profile: (φ', φ'') for a NumPy one."""
        if self.kind != kern.TABLE:
            return self._p0, self._p1
        l = self.lengths(x)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            safe = l > kern.COINCIDENT
            return np.where(safe, self.dphi(l), 0.0), np.where(safe, self.d2phi(l), 0.0)

    def energy(self, x, v) -> float:
        if self.kind != kern.TABLE:
            return kern.radial_energy(x, self._k, x, self._l, self._box, self.kind, self._p0, self._p1)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            return float(np.sum(self.phi(self.lengths(x))))

    def add_forces(self, x, v, f) -> None:
        p0, p1 = self._profile(x)
        part = self._partition
        kern.axial_forces(x, v, self._k, x, v, self._l, self._box, self.kind, p0, p1, self.damping, part.order,
                          part.starts, f, f, True)  # fmt: skip

    def add_jacobians(self, x, v, jac, definite) -> None:
        p0, p1 = self._profile(x)
        K = np.empty((self.size, 3, 3))
        D = np.empty((self.size, 3, 3))
        kern.axial_blocks(x, v, self._k, x, v, self._l, self._box, self.kind, p0, p1, self.damping, definite, K, D)
        jac.add_pair_blocks(self.pairs, dfdx=K, dfdv=D if self.damping.any() else None)

    def elements(self, x) -> tuple[RadialPairs]:
        """The pairs as :class:`~potentia.terms.elements.RadialPairs` (a NumPy profile: φ', φ'' at x)."""
        p0, p1 = self._profile(x)
        return (RadialPairs(self._k, self._l, self.kind, p0, p1, self.damping),)

    def _pair_forces(self, x, v, kind, p0, p1, kd) -> tuple[np.ndarray, np.ndarray]:
        """(pairs, F): the force F[e, 0] on p_k and F[e, 1] on p_l of every pair alone, of the profile ``kind``.

        The forces of ``_kernels.axial_forces`` (the term's own) with the parameters (p0, p1, kd) given
        here, so that ∂f/∂c of a coefficient c in which the force is linear is this with c = 1 and the rest 0.
        """

        def add(xg, vg, cols, order, starts, f):
            kern.axial_forces(xg, vg, cols[0], xg, vg, cols[1], self._box, kind, p0, p1, kd, order, starts, f, f, True)

        return self.pairs, element_forces(self.pairs, x, v, add)


class PowerLaw(RadialPair):
    """Power-law pair potential U = Σ k |p_k − p_l|^α (note §4, "Power law").

    ∂U/∂p_i = α k |d|^(α−1) (δ_ki − δ_li) ûᵀ (the note's last line; NOTES.md
    lists the typo in its first). With α = −1 and k = −G m_k m_l this is
    Newtonian gravity. Profile ``POWER``: φ' = k α l^(α−1), φ'' = k α (α−1) l^(α−2).

    Parameters
    ----------
    pairs : (m, 2) int array
    exponent : float or (m,) array
        α, any real number. For α < 1 the force is singular at contact; a
        coincident pair exerts no force (documented safe limit).
    k : float or (m,) array
        Coefficient; negative for attraction when α < 0.
    """

    kind = kern.POWER
    parameters = ("k", "exponent")

    def __init__(self, pairs, exponent, k=1.0) -> None:
        super().__init__(pairs)
        self.exponent = self._coefficient(exponent, "exponent", signed=True)
        self.k = self._coefficient(k, "k", signed=True)
        self.damping = np.zeros(self.size)
        self._p0, self._p1 = self.k, self.exponent

    @derivatives_doc(
        """∂f/∂k or ∂f/∂α of every pair (note §4, "Power law").

        The force f_k = −k α l^(α−1) u is linear in k: ∂f/∂k is the pair's force at k = 1. In the
        exponent, ∂φ'/∂α = k l^(α−1) (1 + α ln l), lifted to f_k = −(∂φ'/∂α) u by the same kernel
        (profile ``TABLE``). A coincident pair exerts no force and has no derivatives.""",
        ('name : {"k", "exponent"}', "The coefficient k (J m^−α) or the exponent α (1)."),
        ("(m, 2) int64", "The pairs (k, l)."),
        ("(m, 2, 3) float64", "∂f_k/∂θ_e and ∂f_l/∂θ_e = −∂f_k/∂θ_e."),
    )
    def parameter_derivatives(self, name: str, x: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self._check_parameter(name)
        zero = np.zeros(self.size)
        if name == "k":
            return self._pair_forces(x, v, kern.POWER, np.ones(self.size), self.exponent, zero)
        l = self.lengths(x)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            dalpha = np.where(
                l > kern.COINCIDENT, self.k * l ** (self.exponent - 1.0) * (1.0 + self.exponent * np.log(l)), 0.0
            )
        return self._pair_forces(x, v, kern.TABLE, dalpha, zero, zero)

    @setter_doc(
        "Set ``k`` (J m^−α) or ``exponent`` α, any real numbers.",
        '{"k", "exponent"}',
        ("(m,) array_like", "The new values."),
        "not finite",
    )
    def set_parameter(self, name: str, values) -> None:
        self._check_parameter(name)
        setattr(self, name, validated(self, name, values, signed=True))
        self._p0, self._p1 = self.k, self.exponent


class Distance(PowerLaw):
    """Distance potential U = Σ k |p_k − p_l| (note §4, "Distance").

    ∂U/∂p_i = k (δ_ki − δ_li) ûᵀ. The power law with α = 1; its parameter is k alone.
    """

    parameters = ("k",)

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
        d = np.empty((self.size, 3))
        kern.element_separations(x, self._k, x, self._l, self._box, d)
        return float(0.5 * np.einsum("e,ei,ei->", self._ks, d, d))

    def add_forces(self, x, v, f) -> None:
        part = self._partition
        kern.linear_pair_forces(x, v, self._k, self._l, self._box, self._ks, self._kd, part.order, part.starts, f)

    def add_jacobians(self, x, v, jac, definite) -> None:
        jac.add_pair_blocks(self.pairs, dfdx=self._K_definite if definite else self._K, dfdv=self._D)

    def _linear_forces(self, x, v, ks, kd) -> tuple[np.ndarray, np.ndarray]:
        """(pairs, F): the forces F[e, 0] on p_k and F[e, 1] on p_l of every pair alone, with coefficients ks, kd.

        ``_kernels.linear_pair_forces`` (the term's own kernel): ∂f/∂ks is this at (ks, kd) = (1, 0),
        ∂f/∂kd at (0, 1).
        """

        def add(xg, vg, cols, order, starts, f):
            kern.linear_pair_forces(xg, vg, cols[0], cols[1], self._box, ks, kd, order, starts, f)

        return self.pairs, element_forces(self.pairs, x, v, add)


class DistanceSquared(LinearPair):
    """Distance-squared potential U = Σ k |p_k − p_l|² (note §4, "Distance squared").

    ∂U/∂p_i = 2k (δ_ki − δ_li)(p_k − p_l)ᵀ: a zero-length spring of stiffness 2k.

    Parameters
    ----------
    pairs : (m, 2) int array
    k : float or (m,) array
        Coefficient (may be negative: a repulsive quadratic potential).
    """

    parameters = ("k",)

    def __init__(self, pairs, k=1.0) -> None:
        super().__init__(pairs)
        self.k = self._coefficient(k, "k", signed=True)
        self._setup(2.0 * self.k, np.zeros(self.size))

    @derivatives_doc(
        """∂f/∂k of every pair: the force f_k = −2k d at k = 1 (note §4, "Distance squared").""",
        ('name : {"k"}', "The coefficient k (N/m)."),
        ("(m, 2) int64", "The pairs (k, l)."),
        ("(m, 2, 3) float64", "∂f_k/∂k_e = −2 d and ∂f_l/∂k_e = 2 d (m)."),
    )
    def parameter_derivatives(self, name: str, x: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self._check_parameter(name)
        return self._linear_forces(x, v, np.full(self.size, 2.0), np.zeros(self.size))

    @setter_doc("Set ``k`` (N/m), any real numbers.", '{"k"}', ("(m,) array_like", "The new values."), "not finite")
    def set_parameter(self, name: str, values) -> None:
        self._check_parameter(name)
        self.k = validated(self, name, values, signed=True)
        self._setup(2.0 * self.k, np.zeros(self.size))


def tournament(blocks: int) -> np.ndarray:
    """Round-robin schedule of block pairs: (rounds, matches, 2), −1 for a bye.

    Round 0 pairs every block with itself; then the circle method pairs every two
    distinct blocks exactly once, no block twice in a round.
    """
    teams = blocks + (blocks % 2)  # an even number; the extra one is a bye
    rounds = [[(b, b) for b in range(blocks)]]
    ring = list(range(teams))
    for _ in range(teams - 1):
        matches = []
        for a in range(teams // 2):
            I, J = ring[a], ring[teams - 1 - a]
            matches.append((I, J) if I < blocks and J < blocks else (-1, -1))
        rounds.append(matches)
        ring = [ring[0], ring[-1], *ring[1:-1]]
    width = max(len(r) for r in rounds)
    return np.array([r + [(-1, -1)] * (width - len(r)) for r in rounds], dtype=np.int64)


class AllPairsPowerLaw(Term):
    """The power law of note §4 between every two particles: U = Σ_{i<j} k w_i w_j |p_i − p_j|^α.

    For n bodies under Newtonian gravity, k = −G and w = the masses; for
    charges, k = 1/(4π ε0) and w = the charges. Each pair is evaluated once, in
    parallel and without races (a round-robin tournament of particle blocks,
    ``_kernels.all_pairs_power_forces``), and no (n², 2) pair list is stored:
    O(n) memory. Its Jacobian is dense (all n² blocks) and is assembled only
    when asked for, from :class:`PowerLaw` on the explicit pair list.

    In a periodic box each pair acts through its nearest image only (the minimum
    image of every pair term), which truncates the sum at the box rather than
    summing all images as an Ewald sum would: U jumps as a pair's separation
    crosses L/2, so use it there only for interactions that are negligible at L/2.

    Parameters
    ----------
    exponent : float, α
    k : float, the coefficient
    weights : None (ones) or (n,) array, w_i
    """

    rigid_invariant = True
    parameters = ("k",)

    def __init__(self, exponent: float, k: float = 1.0, weights=None) -> None:
        self.exponent = check.scalar(exponent, "AllPairsPowerLaw: exponent")
        self.k = check.scalar(k, "AllPairsPowerLaw: k")
        self._w = weights
        self._pairwise = None

    def bind(self, system) -> None:
        n = system.n
        self.weights = check.coefficient(1.0 if self._w is None else self._w, "AllPairsPowerLaw: weights", n,
                                         signed=True)  # fmt: skip
        blocks = 2 * max(1, numba.get_num_threads())
        self._bounds = np.linspace(0, n, blocks + 1).round().astype(np.int64)
        self._schedule = tournament(blocks)
        self._n = n
        self._box = kern.image_box(system.box)

    @property
    def size(self) -> int:
        """Number of pairs n(n − 1)/2."""
        return self._n * (self._n - 1) // 2

    def energy(self, x, v) -> float:
        return kern.all_pairs_power_energy(x, self.weights, self._box, self.k, self.exponent)

    def add_forces(self, x, v, f) -> None:
        kern.all_pairs_power_forces(x, self.weights, self._box, self.k, self.exponent, self._bounds, self._schedule, f)

    @derivatives_doc(
        """∂f/∂k: the forces are linear in k, so this is the term's own force (``_kernels.all_pairs_power_forces``)
        at k = 1 (note §4, "Power law").""",
        ('name : {"k"}', "The coefficient k, a scalar."),
        SCALAR,
        ("(1, n, 3) float64", "∂f_i/∂k."),
    )
    def parameter_derivatives(self, name: str, x: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self._check_parameter(name)
        f = np.zeros_like(x)
        kern.all_pairs_power_forces(x, self.weights, self._box, 1.0, self.exponent, self._bounds, self._schedule, f)
        return whole(f)

    @setter_doc("Set ``k``, any real number.", '{"k"}', ("float", "The new coefficient."), "not finite")
    def set_parameter(self, name: str, values) -> None:
        self._check_parameter(name)
        self.k = float(validated(self, name, values, signed=True))
        self._pairwise = None  # its pairs' coefficients were k w_i w_j

    def add_jacobians(self, x, v, jac, definite) -> None:
        if self._pairwise is None:  # the dense Jacobian needs the pair list: built on first use
            i, j = np.triu_indices(self._n, k=1)
            pw = PowerLaw(np.stack([i, j], 1), self.exponent, self.k * self.weights[i] * self.weights[j])
            pw._partition = None
            pw._box = self._box
            self._pairwise = pw
        self._pairwise.add_jacobians(x, v, jac, definite)
