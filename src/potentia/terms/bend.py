"""The hair bend spring of the note's §6."""

from __future__ import annotations

import numpy as np

from .. import _validate as check
from . import _kernels as kern
from .base import ElementPartition, Term


class BendSpring(Term):
    """Hair bend spring U = k/2 (1 − â·b̂), a = p1 − p0, b = p2 − p1 (note §6).

    U = k/2 (1 − cos θ) ≈ k θ²/4 near straight, so the angular stiffness is
    k/2 per radian² there (NOTES.md). Forces are the note's closed forms::

        f0 = −k/(2|a|) (b̂ − (â·b̂) â),   f2 = k/(2|b|) (â − (â·b̂) b̂),   f1 = −f0 − f2

    The Jacobian is the exact Hessian (see ``_kernels.bend_blocks``). It is
    indefinite for any bent triple; with ``definite=True`` it is replaced by
    the Gauss–Newton part of U = k/4 |â − b̂|² (``_kernels.bend_blocks_gauss_newton``),
    negative semi-definite and exact at a straight triple. A triple with a
    zero-length segment exerts no force.

    Parameters
    ----------
    triples : (m, 3) int array
        (p0, p1, p2) of each bend element; p1 is the middle point.
    stiffness : float or (m,) array, k >= 0 (J)
    """

    def __init__(self, triples, stiffness) -> None:
        self.triples = check.index_tuples(triples, "BendSpring: triples", 3)
        self._i = [np.ascontiguousarray(self.triples[:, a]) for a in range(3)]
        self.stiffness = check.coefficient(stiffness, "BendSpring: stiffness", self.size)

    @property
    def size(self) -> int:
        """Number of triples m."""
        return self.triples.shape[0]

    def bind(self, system) -> None:
        check.indices_in_range(self.triples, "BendSpring: triples", system.n)
        self._partition = ElementPartition(self.triples, system.n)

    def cosines(self, x: np.ndarray) -> np.ndarray:
        """cos θ = â·b̂ of every triple, shape (m,)."""
        out = np.empty(self.size)
        kern.bend_cosines(x, *self._i, out)
        return out

    def energy(self, x, v) -> float:
        return float(0.5 * np.dot(self.stiffness, 1.0 - self.cosines(x)))

    def add_forces(self, x, v, f) -> None:
        kern.bend_forces(x, *self._i, self.stiffness, self._partition.order, self._partition.starts, f)

    def add_jacobians(self, x, v, jac, definite) -> None:
        K = np.empty((self.size, 3, 3, 3, 3))
        blocks = kern.bend_blocks_gauss_newton if definite else kern.bend_blocks
        blocks(x, *self._i, self.stiffness, K)
        jac.add_blocks(self.triples, dfdx=K)
