"""One simulation of a fit: the system at trial values, run over the recording, its loss and exact gradient."""

from __future__ import annotations

import numbers
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from ..adjoint import PositionLoss, value_and_gradients
from ..adjoint.parameters import resolve
from ..errors import SimulationError
from ..integrators import ImplicitEuler
from ..simulator import Simulator
from ..system import ParticleSystem
from .recording import Recording

#: The relative residual a fit's backward-Euler steps converge to by default. Newton's residual is measured against
#: the step's momentum scale, ‖M v0‖ + h ‖f0‖ (:mod:`potentia.integrators.newton`), which is small for a stiff
#: strand at rest, whose large internal forces cancel: a hair strand hanging still reaches only about 2e-8 in
#: float64, so a tighter default would refuse the first step of such a fit. 1e-6 leaves the gradients accurate to
#: about that, well within what L-BFGS-B needs (the strand of the tests refits to 1e-7).
NEWTON_TOL = 1e-6
#: The recorded initial positions may differ from the built system's by this fraction of its extent (a float32
#: file rounds them to 6e-8 of their size).
INITIAL_TOLERANCE = 1e-6


@dataclass(frozen=True)
class Evaluation:
    """What one simulation found.

    Attributes
    ----------
    loss : float
        L (m²), the :class:`~potentia.PositionLoss` of the run against the recording.
    gradient : dict of str -> float or ndarray
        ∂L/∂θ per parameter name (m² per unit of the parameter).
    """

    loss: float
    gradient: dict


def _describe(target) -> str:
    if isinstance(target, tuple) and len(target) == 2:
        owner, name = target
        label = getattr(owner, "label", None) or type(owner).__name__
        return f"({label}, {name!r})"
    return repr(target)


class Simulation:
    """Runs ``build(values)`` over a recording and gets L and ∂L/∂θ (:func:`potentia.gradients`).

    The first run settles the time step and frame interval and checks the recording against the system:
    the same particles, the recorded initial positions, frames a whole number of steps apart.

    Parameters
    ----------
    build : callable
        ``build(values) -> (system or simulator, targets)``, as :func:`potentia.fit` takes it.
    recording : Recording
        The recorded motion.
    dt : float, optional
        Time step (s); default the simulator's, else the recording's.
    every : int, optional
        Steps between frames; default from the frame times.
    frames : int, optional
        Fit the first ``frames`` frames after the initial state only.
    weights : (n,) array_like, optional
        w_i >= 0 per particle (default 1 each).
    newton_tol : float
        The relative residual of each converged step, for a system that build returns.
    checkpoint_every : int, optional
        As for :func:`potentia.gradients`.

    Raises
    ------
    ValueError
        For ``frames`` or ``newton_tol`` that cannot be used.
    """

    def __init__(self, build: Callable, recording: Recording, *, dt=None, every=None, frames=None, weights=None,
                 newton_tol: float = NEWTON_TOL, checkpoint_every=None) -> None:  # fmt: skip
        self.build, self.recording = build, recording
        self._dt, self._every = dt, every
        if frames is not None and (isinstance(frames, bool) or not isinstance(frames, numbers.Integral)
                                   or frames < 1):  # fmt: skip
            raise ValueError(f"frames must be an integer >= 1 (recorded frames to fit), got {frames!r}")
        self._frames = frames
        if isinstance(newton_tol, bool) or not isinstance(newton_tol, numbers.Real) or not 0 < newton_tol < 1:
            raise ValueError(f"newton_tol must be a number in (0, 1), got {newton_tol!r}")
        self.newton_tol = float(newton_tol)
        self.checkpoint_every = checkpoint_every
        self._weights = weights
        self.weights: np.ndarray | None = None
        self.dt: float = 0.0
        self.every: int = 0
        self.frames: int = 0
        self.targets: np.ndarray | None = None
        self._moving = 0.0

    def _settle(self, system: ParticleSystem, simulator: Simulator | None, names: list[str]) -> None:
        """On the first run: dt, every, the frames to fit, the weights, and the recording's checks."""
        rec = self.recording
        dt = self._dt
        if dt is not None:
            if isinstance(dt, bool) or not isinstance(dt, numbers.Real) or not dt > 0:
                raise ValueError(f"dt must be a number > 0 (s), got {dt!r}")
            dt = float(dt)
        if simulator is not None:
            if dt is not None and dt != simulator.dt:
                raise ValueError(f"dt = {dt:g} s, but build returns a Simulator of dt = {simulator.dt:g} s")
            dt = simulator.dt
        if dt is None:
            dt = rec.dt
        if dt is None:
            raise ValueError(f"dt: {rec.label} does not say its time step; give dt= (s)")
        rec = rec.on_grid(dt, self._every)
        if rec.particles != system.n:
            raise ValueError(f"trajectory: {rec.label} holds {rec.particles} particles, build makes {system.n}")
        if self._frames is not None:
            if self._frames > rec.frames:
                raise ValueError(f"frames = {self._frames}, but {rec.label} holds {rec.frames} frames after its "
                                 f"initial state (at {rec.every} steps of dt = {dt:g} s)")  # fmt: skip
            rec = Recording(rec.positions[: self._frames + 1], rec.dt, rec.every, None, rec.label)
        if "positions" not in names:
            x0 = rec.positions[0]
            extent = float(np.ptp(system.x, axis=0).max()) or float(np.abs(system.x).max()) or 1.0
            distance = np.linalg.norm(system.x - x0, axis=1)
            i = int(np.argmax(distance))
            gap = float(distance[i])
            if gap > INITIAL_TOLERANCE * extent:
                raise ValueError(f"trajectory: the first frame of {rec.label} is not the initial state build makes "
                                 f"(particle {i} is {gap:.3g} m from it)")  # fmt: skip
        w = np.ones(system.n) if self._weights is None else np.asarray(self._weights, dtype=np.float64)
        if w.shape != (system.n,) or not np.all(np.isfinite(w)) or np.any(w < 0):
            raise ValueError(f"weights must be {system.n} finite numbers >= 0, one per particle, got shape {w.shape}")
        self.weights = None if self._weights is None else w
        moving = ~system.fixed
        self._moving = float(w[moving].sum())
        self.dt, self.every, self.frames, self.recording = dt, rec.every, rec.frames, rec
        self.targets = rec.positions[1:]

    def rms(self, loss: float) -> float:
        """The root-mean-square distance of a loss.

        Parameters
        ----------
        loss : float
            L (m²).

        Returns
        -------
        float
            √(L / (K Σ w_i)) over the K frames and the particles that move (m).
        """
        count = self.frames * self._moving
        return float(np.sqrt(loss / count)) if count > 0 else 0.0

    def run(self, values: dict, number: int) -> Evaluation:
        """The loss and its gradient at ``values``: one forward run over the recording and its adjoint.

        Parameters
        ----------
        values : dict of str -> float or ndarray
            The trial value of each parameter.
        number : int
            Which simulation of the fit this is (1-based), for messages.

        Returns
        -------
        Evaluation
            L (m²) and ∂L/∂θ per parameter.

        Raises
        ------
        ValueError
            For a build that does not return a system and a target per parameter, a target that cannot be
            differentiated, or a recording that does not match the system.
        SimulationError
            When a step of the run fails, naming the simulation and its values.
        """
        built = self.build(dict(values))
        if not (isinstance(built, tuple) and len(built) == 2):
            raise ValueError(f"build must return (system, targets), got {type(built).__name__}")
        made, targets = built
        if isinstance(made, Simulator):
            simulator, system = made, made.system
            if simulator.step_count != 0:
                raise ValueError(f"build returned a Simulator at step {simulator.step_count}; a fit starts at step 0")
        elif isinstance(made, ParticleSystem):
            simulator, system = None, made
        else:
            raise ValueError(f"build must return a potentia.ParticleSystem or Simulator and the targets, got "
                             f"{type(made).__name__}")  # fmt: skip
        if not isinstance(targets, Mapping):
            raise ValueError(f"build must return the targets as a mapping of parameter names to what each sets, "
                             f"got {type(targets).__name__}")  # fmt: skip
        missing = [name for name in values if name not in targets]
        if missing:
            raise ValueError(f"build returned no target for the parameter {missing[0]!r} (the targets name "
                             f"{', '.join(map(repr, targets)) or 'nothing'})")  # fmt: skip
        flat, owners = [], []
        for name in values:
            given = targets[name]
            for target in given if isinstance(given, list) else [given]:
                flat.append(target)
                owners.append(name)
        if not self.frames:
            self._settle(system, simulator, [t for t in flat if isinstance(t, str)])
            for name, target in zip(owners, flat, strict=True):  # each refusal names the fit's parameter
                try:
                    resolve(system, [target])
                except ValueError as exc:
                    raise ValueError(f"parameters[{name!r}]: its target " + str(exc).removeprefix(
                        "gradients: parameters[0] = ")) from None  # fmt: skip
        if simulator is None:
            simulator = Simulator(system, self.dt, integrator=ImplicitEuler(newton_tol=self.newton_tol))
        elif simulator.dt != self.dt:
            raise ValueError(f"build returned a Simulator of dt = {simulator.dt:g} s; the fit steps dt = {self.dt:g} s")
        if system.n != self.recording.particles:
            raise ValueError(f"build made {system.n} particles at {values}; the recording holds "
                             f"{self.recording.particles}")  # fmt: skip
        loss = PositionLoss(self.targets, self.every, self.weights)
        try:
            value, grads = value_and_gradients(simulator, self.frames * self.every, loss, flat,
                                               checkpoint_every=self.checkpoint_every)  # fmt: skip
        except SimulationError as exc:
            shown = ", ".join(f"{k} = {np.asarray(v).tolist()!r}" for k, v in values.items())
            raise SimulationError(f"fit: simulation {number} ({shown}) failed: {exc}", exc.step, exc.time,
                                  exc.cause) from None  # fmt: skip
        out: dict[str, np.ndarray] = {}
        for name, target, g in zip(owners, flat, grads, strict=True):
            g = _chained(name, values[name], target, np.asarray(g, dtype=np.float64), system)
            out[name] = out[name] + g if name in out else g
        return Evaluation(float(value), {k: float(v) if v.ndim == 0 else v for k, v in out.items()})


def _chained(name: str, value, target, gradient: np.ndarray, system: ParticleSystem) -> np.ndarray:
    """∂L/∂value from the target's gradient: the same array, or its sum for a scalar that sets every entry."""
    shape = np.shape(value)
    if gradient.shape == shape:
        return gradient
    if shape == ():
        held = _held(target, system)
        if held is not None and np.all(held == value):
            return np.asarray(gradient.sum())
        if held is not None:
            raise ValueError(f"parameters[{name!r}] is a scalar, but its target {_describe(target)} holds other "
                             f"values than {value!r}; give the value shaped {gradient.shape}")  # fmt: skip
    raise ValueError(f"parameters[{name!r}] has shape {shape}, but its target {_describe(target)} has shape "
                     f"{gradient.shape}")  # fmt: skip


def _held(target, system: ParticleSystem) -> np.ndarray | None:
    """The values a target holds now, where they can be read: the masses, a term's parameter."""
    if target == "masses":
        return system.masses
    if isinstance(target, tuple) and len(target) == 2 and hasattr(target[0], "get_parameter"):
        return target[0].get_parameter(target[1])
    return None
