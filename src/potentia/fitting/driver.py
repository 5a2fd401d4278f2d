"""Fitting a simulation to a recorded motion: :func:`fit`, L-BFGS-B on the exact gradients of the adjoint."""

from __future__ import annotations

import math
import numbers
import time
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from ..errors import SimulationError
from ..simulator import Simulator
from ..system import ParticleSystem
from .recording import read_recording
from .result import FitResult
from .simulation import NEWTON_TOL, Evaluation, Simulation

#: The scalings of :func:`fit`'s ``scale``.
SCALES = ("log", "linear")


class _Parameter:
    """One entry of ``parameters``: its initial value, shape, scaling and bounds, in the optimiser's variable u.

    ``log``: θ = θ₀ · exp(u); ``linear``: θ = θ₀ + s · u, s = max ‖θ₀‖ (1 where θ₀ = 0). u starts at 0.
    """

    def __init__(self, name: str, value, scale: str | None, bound) -> None:
        self.name = name
        try:
            theta = np.array(value, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"parameters[{name!r}] must be a number or an array of numbers, got {value!r}") from None
        if theta.size == 0 or not np.all(np.isfinite(theta)):
            raise ValueError(f"parameters[{name!r}] = {value!r} must be finite numbers")
        self.initial, self.shape = theta, theta.shape
        if scale is None:
            scale = "log" if np.all(theta > 0) else "linear"
        if scale not in SCALES:
            raise ValueError(f"scale[{name!r}] must be one of {', '.join(map(repr, SCALES))}, got {scale!r}")
        if scale == "log" and not np.all(theta > 0):
            raise ValueError(f"scale[{name!r}] = 'log' needs a positive initial value, got {value!r}")
        self.scale = scale
        self.step = float(np.abs(theta).max()) or 1.0
        low, high = _bound(name, bound)
        if np.any(theta < low) or np.any(theta > high):
            raise ValueError(f"parameters[{name!r}] = {value!r} is outside its bounds [{low:g}, {high:g}]")
        self.bounds = [(self._u(low, t), self._u(high, t)) for t in theta.ravel()]

    def _u(self, bound: float, theta: float) -> float | None:
        if math.isinf(bound):
            return None
        if self.scale == "log":
            return math.log(bound / theta) if bound > 0 else None
        return (bound - theta) / self.step

    @property
    def size(self) -> int:
        return self.initial.size

    def value(self, u: np.ndarray):
        """θ(u), shaped as the initial value (a float for a scalar)."""
        u = u.reshape(self.shape)
        theta = self.initial * np.exp(u) if self.scale == "log" else self.initial + self.step * u
        return float(theta) if theta.ndim == 0 else theta

    def chain(self, theta, gradient: np.ndarray) -> np.ndarray:
        """∂L/∂u from ∂L/∂θ at θ, flattened."""
        factor = np.asarray(theta, dtype=float) if self.scale == "log" else self.step
        return (np.asarray(gradient, dtype=float) * factor).ravel()


def _bound(name: str, bound) -> tuple[float, float]:
    if bound is None:
        return -math.inf, math.inf
    try:
        low, high = bound
    except (TypeError, ValueError):
        raise ValueError(f"bounds[{name!r}] must be a pair (low, high), either of them None, got {bound!r}") from None
    out = []
    for side, b in (("low", low), ("high", high)):
        if b is None:
            out.append(-math.inf if side == "low" else math.inf)
        elif isinstance(b, bool) or not isinstance(b, numbers.Real) or math.isnan(b):
            raise ValueError(f"bounds[{name!r}]: {side} must be a number or None, got {b!r}")
        else:
            out.append(float(b))
    if not out[0] < out[1]:
        raise ValueError(f"bounds[{name!r}] = ({out[0]:g}, {out[1]:g}): low must be below high")
    return out[0], out[1]


class _Budget(Exception):
    """Raised inside the objective when ``max_simulations`` simulations have run."""


def _count(value, name: str, minimum: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def fit(
    build: Callable[[dict[str, Any]], tuple[ParticleSystem | Simulator, Mapping[str, Any]]],
    trajectory,
    parameters: Mapping[str, Any],
    bounds: Mapping[str, tuple[float | None, float | None]] | None = None,
    *,
    dt: float | None = None,
    every: int | None = None,
    frames: int | None = None,
    weights=None,
    scale: str | Mapping[str, str] | None = None,
    newton_tol: float = NEWTON_TOL,
    checkpoint_every: int | None = None,
    max_simulations: int = 100,
    ftol: float = 1e-12,
    gtol: float = 1e-8,
    callback: Callable[[int, dict, float], None] | None = None,
) -> FitResult:
    """The parameters of a simulation that best reproduce a recorded motion, by L-BFGS-B on exact gradients.

    Each simulation builds the system at the trial values (``build``), runs it over the recording with
    converged backward Euler (:class:`~potentia.ImplicitEuler` with ``newton_tol``) and gets the loss

        L(θ) = Σ_k Σ_i w_i ‖x_i(t_k; θ) − x̂_i(t_k)‖²,   t_k = k · every · dt, k = 1 … K,

    (a :class:`~potentia.PositionLoss` over the recorded frames x̂) and its exact gradient by the adjoint
    (:func:`potentia.gradients`), which :func:`scipy.optimize.minimize` (``method="L-BFGS-B"``,
    ``jac=True``) uses.

    **Scaling.** Parameters of very different sizes (E ~ 1e9 Pa, ζ ~ 0.1) are optimised in variables of
    order one: u = ln(θ / θ₀) for a ``"log"`` parameter (the default for a positive initial value θ₀;
    it stays positive, and a factor of 2 is the same step at any size), u = (θ − θ₀) / max ‖θ₀‖ for a
    ``"linear"`` one (the default otherwise). The loss is divided by its initial value L₀, so that L-BFGS-B's
    tolerances are relative: ``ftol`` on the relative decrease of L, ``gtol`` on the largest projected
    component of ∂(L/L₀)/∂u.

    Parameters
    ----------
    build : callable
        ``build(values) -> (system, targets)``: ``values`` maps each name of ``parameters`` to its trial value
        (a float, or an array shaped as the initial value). ``system`` is a :class:`~potentia.ParticleSystem`
        in the recording's initial state (the fit steps it with ``dt`` and converged backward Euler), or a
        :class:`~potentia.Simulator` at step 0 of one (with an integrator of its own, which must converge its
        steps: ``ImplicitEuler(newton_tol=...)``). ``targets`` maps each name to what the value sets, as
        :func:`potentia.gradients` names it: ``(material, "young_modulus")`` for a
        :class:`~potentia.StrandMaterial` that built the strands, ``(term, "stiffness")``, ``"masses"``, ...;
        or a list of those, when one value sets several (their gradients add up). A value is shaped as its
        target, or is a scalar that sets every entry of it (the entries' gradients add up; a target that
        can be read, masses or a term's parameter, is checked to hold the value everywhere).
    trajectory : str, os.PathLike, Trajectory or (F, n, 3) array_like
        The recorded motion: an H5MD file (``potentia run``, :class:`~potentia.io.TrajectoryWriter`), a
        :class:`~potentia.Trajectory`, or the positions (m) of F frames; frame 0 is the initial state at
        t = 0, frame k the state after k · ``every`` steps. A file's last frame off that grid (a run that
        ends between frames) is left out.
    parameters : mapping of str -> float or array_like
        The names of the values to fit and their initial values, in the units ``build`` takes them in.
    bounds : mapping of str -> (low, high), optional
        Bounds of some of the values, in their units; either side may be None (unbounded). A ``"log"``
        parameter is positive whatever its bounds.
    dt : float, optional
        Time step (s); default: the recording's (an H5MD file's run settings, a Trajectory's times and
        steps), or the simulator's when ``build`` returns one.
    every : int, optional
        Steps between recorded frames; default: from the frame times and ``dt``. Required for an array.
    frames : int, optional
        Fit only the first ``frames`` recorded frames after the initial state (default: all of them).
    weights : (n,) array_like, optional
        w_i ≥ 0 of each particle in the loss (default 1 each).
    scale : {"log", "linear"} or mapping of str -> {"log", "linear"}, optional
        The scaling of every parameter, or of some by name (default: see above).
    newton_tol : float
        The relative residual each backward-Euler step converges to, when ``build`` returns a system
        (default 1e-6, :data:`~potentia.fitting.simulation.NEWTON_TOL`, which says why).
    checkpoint_every : int, optional
        Store every this many states of the forward run and recompute the rest in the adjoint
        (:func:`potentia.gradients`), to bound its memory on long recordings.
    max_simulations : int
        The most simulations (a forward run and its adjoint each) the fit may take (default 100).
    ftol : float
        L-BFGS-B stops when a step decreases L by less than this fraction (default 1e-12).
    gtol : float
        L-BFGS-B stops when every projected component of ∂(L/L₀)/∂u is below this (default 1e-8).
    callback : callable, optional
        ``callback(simulation, values, loss)`` after each simulation (1-based count, the values it ran
        with, its loss L in m², NaN for one that failed).

    Returns
    -------
    FitResult
        The fitted values and initial values, the loss at both, ∂L/∂θ and the gradient norm at the fitted
        values, the simulations and iterations taken, the wall-clock seconds, whether and why L-BFGS-B stopped.

    Raises
    ------
    ValueError
        For parameters, bounds, scales or options that cannot be used; for a ``build`` that does not return
        a system and a target for every parameter, a target that the system cannot differentiate, or a
        value whose shape is not its target's; for a recording whose particles, initial state or frame
        interval do not match the system (each naming the argument).
    SimulationError
        When the simulation at the initial values fails, naming them. A trial simulation that fails later
        (a step that does not converge at values the line search tried) is stepped back from: L-BFGS-B sees
        a loss above every one seen, rising away from the best point, and the failure is kept in
        :attr:`FitResult.failed`.
    TrajectoryFileError
        When ``trajectory`` is a file that cannot be read.

    Examples
    --------
    Refit the Young's modulus of a strand released from a stretched pose, from a recording of it:

    >>> import numpy as np
    >>> import potentia as pt
    >>> curve = np.stack([np.linspace(0.0, 0.3, 8), np.zeros(8), np.zeros(8)], axis=1)
    >>> def build(values):
    ...     material = pt.StrandMaterial(young_modulus=values["E"])
    ...     system = pt.strands([curve], material).system()
    ...     system.x[:] = 1.01 * curve  # stretched by 1 %, then let go
    ...     return system, {"E": (material, "young_modulus")}
    >>> system, _ = build({"E": 3.9e9})
    >>> recorded = pt.Simulator(system, 1e-5, integrator=pt.ImplicitEuler(newton_tol=1e-6)).run(60, 10)
    >>> result = pt.fit(build, recorded, {"E": 2e9})
    >>> abs(result.values["E"] / 3.9e9 - 1) < 1e-3
    True
    """
    from scipy.optimize import minimize

    started = time.perf_counter()
    if not callable(build):
        raise ValueError(f"build must be a callable build(values) -> (system, targets), got {build!r}")
    if not isinstance(parameters, Mapping) or not parameters:
        raise ValueError("parameters must be a non-empty mapping of names to initial values, e.g. {'E': 1e9}")
    for name in parameters:
        if not isinstance(name, str):
            raise ValueError(f"parameters: the names must be strings, got {name!r}")
    for label, given in (("bounds", bounds), ("scale", scale if isinstance(scale, Mapping) else None)):
        unknown = [k for k in (given or {}) if k not in parameters]
        if unknown:
            raise ValueError(f"{label}[{unknown[0]!r}]: no such parameter; parameters: {', '.join(parameters)}")
    scales = scale if isinstance(scale, Mapping) else dict.fromkeys(parameters, scale)
    specs = [_Parameter(name, value, scales.get(name), (bounds or {}).get(name)) for name, value in parameters.items()]
    max_simulations = _count(max_simulations, "max_simulations")
    for label, tol in (("ftol", ftol), ("gtol", gtol)):
        if isinstance(tol, bool) or not isinstance(tol, numbers.Real) or not tol > 0:
            raise ValueError(f"{label} must be a number > 0, got {tol!r}")
    recording = read_recording(trajectory)
    simulation = Simulation(build, recording, dt=dt, every=every, frames=frames, weights=weights,
                            newton_tol=newton_tol, checkpoint_every=checkpoint_every)  # fmt: skip
    offsets = np.cumsum([0, *(p.size for p in specs)])
    evaluations: dict[bytes, Evaluation] = {}
    history: list[float] = []
    reference: list[float] = []

    def values_at(u: np.ndarray) -> dict:
        return {p.name: p.value(u[a:b]) for p, a, b in zip(specs, offsets[:-1], offsets[1:], strict=True)}

    def objective(u: np.ndarray) -> tuple[float, np.ndarray]:
        done = evaluations.get(u.tobytes())
        values = values_at(u)
        if done is None:  # L-BFGS-B asks again for the point it starts from: that simulation is done already
            if len(history) >= max_simulations:
                raise _Budget
            try:
                done = simulation.run(values, len(history) + 1)
            except SimulationError as exc:
                if not evaluations:  # the initial values themselves: nothing to step back to
                    raise
                failed.append(str(exc))
                history.append(math.nan)
                if callback is not None:
                    callback(len(history), values, math.nan)
                return _wall(u)
            evaluations[u.tobytes()] = done
            history.append(done.loss)
            if callback is not None:
                callback(len(history), values, done.loss)
        if not reference:
            reference.append(done.loss)
        scale_by = 1.0 / reference[0] if reference[0] > 0 else 1.0
        du = np.concatenate([p.chain(values[p.name], done.gradient[p.name]) for p in specs])
        return done.loss * scale_by, du * scale_by

    def best_point() -> np.ndarray:
        """The u of the lowest loss among the simulations that ran."""
        return np.frombuffer(min(evaluations, key=lambda k: evaluations[k].loss)).copy()

    def _wall(u: np.ndarray) -> tuple[float, np.ndarray]:
        """A trial whose simulation failed: a value above every one seen, rising away from the best point."""
        scale_by = 1.0 / reference[0] if reference[0] > 0 else 1.0
        high = 10.0 * max(1.0, max(e.loss for e in evaluations.values()) * scale_by)
        d = u - best_point()
        r2 = float(d @ d)
        return high, (2.0 * high / r2) * d if r2 > 0 else np.zeros_like(u)

    failed: list[str] = []
    u0 = np.zeros(int(offsets[-1]))
    objective(u0)
    iterations = 0
    if reference[0] == 0.0:  # the initial values reproduce the recording exactly
        res_x, message, converged = u0, "the initial values reproduce the recording exactly", True
    else:
        box = [b for p in specs for b in p.bounds]

        def count(_):
            nonlocal iterations
            iterations += 1

        try:
            res = minimize(objective, u0, jac=True, method="L-BFGS-B", bounds=box, callback=count,
                           options={"maxfun": max_simulations, "ftol": ftol, "gtol": gtol,
                                    "maxiter": max_simulations, "maxls": 20})  # fmt: skip
            res_x, message, converged = res.x, str(res.message), bool(res.success)
            if res_x.tobytes() not in evaluations:  # not expected of L-BFGS-B: then the best point it ran
                res_x = best_point()
        except _Budget:
            res_x = best_point()
            message, converged = f"STOP: max_simulations = {max_simulations} simulations reached", False
    best = evaluations[res_x.tobytes()]
    values = values_at(res_x)
    du = np.concatenate([p.chain(values[p.name], best.gradient[p.name]) for p in specs])
    du = du / reference[0] if reference[0] > 0 else du
    lower = np.array([-np.inf if b[0] is None else b[0] for p in specs for b in p.bounds])
    upper = np.array([np.inf if b[1] is None else b[1] for p in specs for b in p.bounds])
    norm = float(np.linalg.norm(np.clip(res_x - du, lower, upper) - res_x))  # L-BFGS-B's projected gradient
    return FitResult(
        values=values,
        initial={p.name: p.value(np.zeros(p.size)) for p in specs},
        loss=best.loss,
        initial_loss=reference[0],
        rms=simulation.rms(best.loss),
        gradient=dict(best.gradient),
        gradient_norm=norm,
        simulations=len(history),
        iterations=iterations,
        seconds=time.perf_counter() - started,
        converged=converged,
        message=message,
        frames=simulation.frames,
        every=simulation.every,
        dt=simulation.dt,
        scales={p.name: p.scale for p in specs},
        history=history,
        failed=failed,
    )


__all__ = ["SCALES", "fit"]
