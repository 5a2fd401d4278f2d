"""Stepping a system in time, and the recorded trajectory."""

from __future__ import annotations

import numbers
from contextlib import AbstractContextManager
from dataclasses import dataclass

import numpy as np

from . import _threads
from . import _validate as check
from ._threads import PARALLEL_MIN_PARTICLES
from .errors import SimulationError, SolverError
from .integrators import Integrator, make_integrator
from .system import ParticleSystem
from .terms._kernels import all_finite

__all__ = ["PARALLEL_MIN_PARTICLES", "Simulator", "Trajectory"]  # the threshold lives in potentia._threads


@dataclass
class Trajectory:
    """Frames recorded by :meth:`Simulator.run`; F frames, the initial state included.

    Attributes
    ----------
    times : (F,) float64
        Simulated time of each frame (s).
    steps : (F,) int64
        Step count of each frame.
    positions : (F, n, 3) float64
        Positions of each frame (m).
    velocities : (F, n, 3) float64
        Velocities of each frame (m/s).
    kinetic_energy, potential_energy : (F,) float64
        T and U of each frame (J).
    """

    times: np.ndarray
    steps: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    kinetic_energy: np.ndarray
    potential_energy: np.ndarray

    @property
    def total_energy(self) -> np.ndarray:
        """Kinetic plus potential energy, (F,) (J)."""
        return self.kinetic_energy + self.potential_energy

    def __len__(self) -> int:
        return len(self.times)


class Simulator:
    """Advances a :class:`ParticleSystem` with a fixed time step.

    Parameters
    ----------
    system : ParticleSystem
        The system to step; the simulator changes its state in place.
    dt : float
        Time step h > 0 (s).
    integrator : str or Integrator
        One of ``"explicit_euler"``, ``"symplectic_euler"``, ``"verlet"``,
        ``"rk4"``, ``"implicit_euler"`` (default), or an Integrator instance.
    **options
        Passed to the integrator's constructor, e.g. ``definite=False`` or
        ``solver="cg"`` for ``implicit_euler``.

    Attributes
    ----------
    time : float
        Simulated time (s).
    step_count : int
        Steps taken.

    Raises
    ------
    ValueError
        If ``system`` is not a ParticleSystem, ``dt`` is not a positive finite number, or the
        integrator or its options are unknown.
    """

    def __init__(
        self, system: ParticleSystem, dt: float, integrator: str | Integrator = "implicit_euler", **options
    ) -> None:
        if not isinstance(system, ParticleSystem):
            raise ValueError(f"Simulator expects a potentia.ParticleSystem, got {type(system).__name__}")
        self.system = system
        self.dt = check.scalar(dt, "dt", positive=True)
        self.integrator = make_integrator(integrator, **options)
        self.time = 0.0
        self.step_count = 0

    @property
    def time(self) -> float:
        """Simulated time (s): the system's :attr:`~potentia.ParticleSystem.time`."""
        return self.system.time

    @time.setter
    def time(self, value: float) -> None:
        self.system.time = float(value)

    def step(self, n: int = 1) -> None:
        """Take ``n`` steps.

        Parameters
        ----------
        n : int, optional
            The number of steps, >= 0 (default 1).

        Raises
        ------
        SimulationError
            If a step produces a non-finite state or its linear solve fails
            (:class:`~potentia.errors.SolverError`); the system keeps the last
            good state, and the error names the step, the time and the cause.
        ValueError
            If ``n`` is not an integer >= 0.
        """
        n = _count(n, "n")
        with self.stepping():
            self._steps(n)

    def stepping(self) -> AbstractContextManager[None]:
        """The threads the steps run on (:mod:`potentia._threads`), held for a whole run.

        Every :meth:`step` applies them; a caller that steps in a loop holds them once around it
        (as :meth:`run` and ``potentia run`` do), and the caller's Numba threads and BLAS pool are
        restored when it ends::

            with sim.stepping():
                for _ in range(1000):
                    sim.step()

        Returns
        -------
        contextlib.AbstractContextManager
            A context manager that sets the threads on entry and restores them on exit.
        """
        return _threads.stepping(self.system.n, self.integrator.parallel_min_particles)

    def _steps(self, n: int) -> None:
        s = self.system
        for _ in range(n):
            t0 = self.time
            t1 = (self.step_count + 1) * self.dt
            try:
                with np.errstate(all="ignore"):  # overflow shows as a non-finite state, checked below
                    x1, v1 = self.integrator.advance(s, self.dt)
                if s.has_drives:  # driven particles are where their motion puts them at t1
                    s.prescribe(x1, v1, t1)
            except (SolverError, np.linalg.LinAlgError, FloatingPointError, ZeroDivisionError, OverflowError) as exc:
                self.time = t0
                raise self._failure(f"failed: {exc}", "") from None
            finally:
                self.time = t0  # an integrator may have moved it to the time of an evaluation
            if not all_finite(x1, v1):
                raise self._failure(
                    "made the state non-finite",
                    " Try a smaller dt, or integrator='implicit_euler' for stiff systems.",
                )
            s._commit(x1, v1)
            if s.box is not None:
                s.wrap()
            self.step_count += 1
            self.time = t1

    def _failure(self, cause: str, hint: str) -> SimulationError:
        """The error of the step about to be taken, which left the system at the last good state."""
        k = self.step_count + 1
        method = self.integrator.name or type(self.integrator).__name__
        return SimulationError(
            f"step {k} (t = {self.time:.6g} s, {method}, dt = {self.dt:g} s) {cause}; the system was left at "
            f"step {k - 1}.{hint}",
            step=k,
            time=self.time,
            cause=cause,
        )

    def run(self, steps: int, record_every: int = 1) -> Trajectory:
        """Take ``steps`` steps, recording every ``record_every``-th state and the last.

        Frames are the current state, the states after record_every,
        2·record_every, … steps, and the final state: F = ⌈steps / record_every⌉ + 1.

        Parameters
        ----------
        steps : int
            The number of steps, >= 0.
        record_every : int, optional
            Steps between recorded frames, >= 1 (default 1: every step).

        Returns
        -------
        Trajectory
            The F recorded frames.

        Raises
        ------
        SimulationError
            As :meth:`step`; the frames recorded so far are lost, the system keeps the last good state.
        ValueError
            If ``steps`` or ``record_every`` is not an integer in its range.
        """
        steps = _count(steps, "steps")
        record_every = _count(record_every, "record_every", minimum=1)
        s = self.system
        F = -(-steps // record_every) + 1
        traj = Trajectory(
            times=np.empty(F),
            steps=np.empty(F, dtype=np.int64),
            positions=np.empty((F, s.n, 3)),
            velocities=np.empty((F, s.n, 3)),
            kinetic_energy=np.empty(F),
            potential_energy=np.empty(F),
        )
        start = self.step_count
        with self.stepping():
            for frame in range(F):
                if frame:
                    self.step(min(record_every, start + steps - self.step_count))
                traj.times[frame] = self.time
                traj.steps[frame] = self.step_count
                traj.positions[frame] = s.x
                traj.velocities[frame] = s.v
                traj.kinetic_energy[frame] = s.kinetic_energy()
                traj.potential_energy[frame] = s.potential_energy()
        return traj


def _count(value, name: str, minimum: int = 0) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)
