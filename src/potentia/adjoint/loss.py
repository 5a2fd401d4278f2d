"""Losses of a simulated motion: what :func:`potentia.gradients` differentiates."""

from __future__ import annotations

import numbers

import numpy as np

from .. import _validate as check


class Loss:
    """A loss L = Σ_k L_k(x(t_k), v(t_k)) of the states at a run's instants, k = 1 … ``count``.

    Instant k is the state after ``k · every`` steps of the run that :func:`potentia.gradients` makes
    (t_k = k · every · dt after its start). A loss of your own derives from :class:`Loss`, calls
    ``super().__init__(every, count)`` and overrides :meth:`value` and :meth:`gradient`.

    Parameters
    ----------
    every : int
        Steps between instants, >= 1.
    count : int
        Number of instants, >= 1.

    Attributes
    ----------
    every, count : int

    Examples
    --------
    The height of particle 0 after 10 and 20 steps:

    >>> import numpy as np
    >>> import potentia as pt
    >>> class Height(pt.Loss):
    ...     def value(self, k, x, v):
    ...         return float(x[0, 2])
    ...     def gradient(self, k, x, v):
    ...         dx = np.zeros_like(x)
    ...         dx[0, 2] = 1.0
    ...         return dx, np.zeros_like(v)
    >>> Height(every=10, count=2).steps()
    array([10, 20])
    """

    def __init__(self, every: int, count: int) -> None:
        self.every = _count(every, "every")
        self.count = _count(count, "count")

    def steps(self) -> np.ndarray:
        """The steps after which the loss is evaluated, ``every · (1 … count)``, (count,) int64."""
        return self.every * np.arange(1, self.count + 1, dtype=np.int64)

    def value(self, k: int, x: np.ndarray, v: np.ndarray) -> float:
        """L_k, the loss's term at instant k.

        Parameters
        ----------
        k : int
            The instant, 1 … ``count``.
        x : (n, 3) float64
            Positions at instant k (m).
        v : (n, 3) float64
            Velocities at instant k (m/s).

        Returns
        -------
        float
        """
        raise NotImplementedError(f"{type(self).__name__} must override value(k, x, v) (see potentia.Loss)")

    def gradient(self, k: int, x: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(∂L_k/∂x, ∂L_k/∂v), each (n, 3), at instant k.

        Parameters
        ----------
        k, x, v
            The instant and its state, as for :meth:`value`.

        Returns
        -------
        dx : (n, 3) float64
            ∂L_k/∂x (units of L per m).
        dv : (n, 3) float64
            ∂L_k/∂v (units of L per m/s).
        """
        raise NotImplementedError(f"{type(self).__name__} must override gradient(k, x, v) (see potentia.Loss)")


class PositionLoss(Loss):
    """Weighted squared distance to target positions: L = Σ_k Σ_i w_i |x_i(t_k) − targets[k − 1, i]|².

    With t_k = k · every · dt after the start of the run, k = 1 … len(targets).

    Parameters
    ----------
    targets : (K, n, 3) array of float
        The target positions at the K instants (m).
    every : int
        Steps between instants, >= 1.
    weights : None, float or (n,) array of float
        w_i >= 0 (1/m², or whatever makes L's units); None: 1 for every particle.

    Examples
    --------
    >>> import numpy as np
    >>> import potentia as pt
    >>> loss = pt.PositionLoss(np.zeros((2, 1, 3)), every=5)
    >>> loss.value(1, np.array([[3.0, 4.0, 0.0]]), np.zeros((1, 3)))
    25.0
    >>> loss.steps()
    array([ 5, 10])
    """

    def __init__(self, targets, every: int, weights=None) -> None:
        t = np.array(targets, dtype=np.float64) if not isinstance(targets, np.ndarray) else targets.astype(np.float64)
        if t.ndim != 3 or t.shape[2] != 3 or t.shape[0] == 0:
            raise ValueError(f"PositionLoss: targets must have shape (K, n, 3) with K >= 1, got {t.shape}")
        check._finite(t, "PositionLoss: targets")
        super().__init__(every, t.shape[0])
        self.targets = t
        n = t.shape[1]
        self.weights = np.ones(n) if weights is None else check.coefficient(weights, "PositionLoss: weights", n)

    def value(self, k, x, v) -> float:
        """Σ_i w_i |x_i − targets[k − 1, i]|²."""
        d = x - self.targets[k - 1]
        return float(self.weights @ np.einsum("ij,ij->i", d, d))

    def gradient(self, k, x, v):
        """(2 w_i (x_i − targets[k − 1, i]), 0)."""
        return 2.0 * self.weights[:, None] * (x - self.targets[k - 1]), np.zeros_like(v)


def _count(value, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
        raise ValueError(f"Loss: {name} must be an integer >= 1, got {value!r}")
    return int(value)
