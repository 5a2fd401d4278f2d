"""What a fit found: :class:`FitResult`, its values, loss, cost and convergence, and its table."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np


def _shown(value) -> str:
    """A value in a table cell: a scalar with 6 significant digits, an array by its shape and range."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        return f"{float(arr):.6g}"
    if arr.size == 0:
        return f"{arr.shape} array"
    return f"{arr.shape} in [{arr.min():.4g}, {arr.max():.4g}]"


@dataclass
class FitResult:
    """The result of :func:`potentia.fit`: the fitted values, how well they reproduce the recording, and the cost.

    ``str(result)`` (and ``print(result)``) is a table of the values; :meth:`table` adds units.

    Attributes
    ----------
    values : dict of str -> float or ndarray
        The fitted value of each parameter, in the units the caller gave it.
    initial : dict of str -> float or ndarray
        The values the fit started from.
    loss : float
        L = Σ_k Σ_i w_i ‖x_i(t_k) − x̂_i(t_k)‖² at the fitted values (m², times the weights' unit): the
        :class:`~potentia.PositionLoss` of the simulated against the recorded positions over the frames used.
    initial_loss : float
        L at the initial values (m²).
    rms : float
        √(L / (K Σ_i w_i)) over the K frames and the particles that move (m): the typical distance between a
        simulated and a recorded position.
    gradient : dict of str -> float or ndarray
        ∂L/∂θ at the fitted values, per parameter (m² per unit of the parameter), from :func:`potentia.gradients`.
    gradient_norm : float
        The norm of the gradient that L-BFGS-B stops on: of L / L₀ (L₀ the initial loss) with respect to the
        optimiser's scaled variables (dimensionless; see :func:`potentia.fit` for the scaling).
    simulations : int
        Simulations run, each a forward run over the recording and its adjoint (one value and gradient).
    iterations : int
        L-BFGS-B iterations.
    seconds : float
        Wall-clock time of the whole fit (s).
    converged : bool
        Whether L-BFGS-B stopped on a convergence test (not on ``max_simulations`` or a failed line search).
    message : str
        L-BFGS-B's reason for stopping.
    frames : int
        Recorded frames compared (after the initial state), K.
    every : int
        Steps between them.
    dt : float
        The time step of the simulations (s).
    scales : dict of str -> str
        How each parameter was scaled for the optimiser: ``"log"`` or ``"linear"``.
    history : list of float
        The loss L of each simulation in order (m²; NaN for one that failed).
    failed : list of str
        Why each trial simulation that failed did (a step whose Newton iteration did not converge at the
        values tried, say); the fit stepped back from those values.
    """

    values: dict
    initial: dict
    loss: float
    initial_loss: float
    rms: float
    gradient: dict
    gradient_norm: float
    simulations: int
    iterations: int
    seconds: float
    converged: bool
    message: str
    frames: int
    every: int
    dt: float
    scales: dict = field(default_factory=dict)
    history: list = field(default_factory=list)
    failed: list = field(default_factory=list)

    def table(self, units: Mapping[str, str] | None = None) -> str:
        """The fit as text: a line on how it ended, a row per parameter, and the loss.

        Parameters
        ----------
        units : mapping of str -> str, optional
            The unit of each parameter, shown beside its name ("Pa"); none by default.

        Returns
        -------
        str
            Lines without a trailing newline.
        """
        units = dict(units or {})
        state = "converged" if self.converged else "did not converge"
        head = (f"fit {state} after {self.simulations} simulations ({self.iterations} iterations) in "
                f"{self.seconds:.3g} s: {self.message}")  # fmt: skip
        names = [f"{name} [{units[name]}]" if units.get(name) else name for name in self.values]
        width = max([len("parameter"), *map(len, names)])
        rows = [f"  {'parameter':<{width}}  {'initial':>12}  {'fitted':>12}  {'dL/dθ (m² per unit)':>20}"]
        for label, name in zip(names, self.values, strict=True):
            rows.append(f"  {label:<{width}}  {_shown(self.initial[name]):>12}  {_shown(self.values[name]):>12}  "
                        f"{_shown(self.gradient[name]):>20}")  # fmt: skip
        tail = (f"  loss {self.loss:.6g} m² (from {self.initial_loss:.6g} m²), rms distance {self.rms:.3g} m over "
                f"{self.frames} frames {self.every} steps of {self.dt:.6g} s apart; gradient norm "
                f"{self.gradient_norm:.3g}")  # fmt: skip
        lines = [head, *rows, tail]
        if self.failed:
            lines.append(f"  {len(self.failed)} trial simulation(s) failed and were stepped back from; the first: "
                         f"{self.failed[0]}")  # fmt: skip
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.table()

    def __repr__(self) -> str:
        values = ", ".join(f"{k}={_shown(v)}" for k, v in self.values.items())
        return (f"FitResult({values}; loss={self.loss:.4g}, simulations={self.simulations}, "
                f"converged={self.converged})")  # fmt: skip
