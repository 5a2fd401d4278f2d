"""The integrator interface."""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from ..system import ParticleSystem


class Integrator:
    """Base class of the time integrators.

    An integrator sees only the system's state (``x``, ``v``), its masses and
    fixed mask, and its derivative evaluations (``accelerations``, and for
    implicit methods ``forces`` and ``jacobians``). Subclasses override
    :meth:`advance`, which returns the new state without changing the
    system's state (``x``, ``v``); the :class:`~potentia.Simulator` checks
    it, puts the driven particles where their motion is at the step's end,
    and commits it. Fixed and driven particles have zero acceleration
    (``ParticleSystem.accelerations``), so an integrator never moves a fixed
    one. The system's ``time`` is the step's start when :meth:`advance` is
    called; an integrator that evaluates at another time sets ``system.time``
    to it first (:func:`at`; implicit Euler evaluates at the step's end), and
    leaves it there: the simulator sets it back to the step's start, and then
    to the step's end once the new state is committed.

    The explicit integrators work in buffers kept between steps
    (:meth:`buffer`), so a step allocates nothing proportional to the system.

    Examples
    --------
    A complete worked example: the explicit midpoint method (second-order Runge–Kutta) as an
    integrator of your own. It evaluates the accelerations at the step's start and at its
    midpoint, setting the system's time to each evaluation's (the simulator sets it back), and
    returns the new state without changing the system's:

    >>> import numpy as np
    >>> import potentia as pt
    >>> class Midpoint(pt.Integrator):
    ...     name = "midpoint"
    ...
    ...     def advance(self, system, dt):
    ...         x, v, t = system.x, system.v, system.time
    ...         a0 = system.accelerations(x, v)
    ...         xm, vm = x + 0.5 * dt * v, v + 0.5 * dt * a0
    ...         system.time = t + 0.5 * dt
    ...         am = system.accelerations(xm, vm)
    ...         return x + dt * vm, v + dt * am

    The simulator takes an instance where it takes a name. On a harmonic oscillator of
    ω = √(k/m) = 2 rad/s (a zero-length spring of k = 2 N/m to a fixed particle, m = 0.5 kg),
    released at rest 1 m away, x(t) = cos(ω t); the method is second order, so halving the
    step divides the error at t = 1 s by about 4:

    >>> def error(steps):
    ...     s = pt.ParticleSystem([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]], masses=[1.0, 0.5], fixed=[0])
    ...     _ = s.add(pt.ZeroLengthSpring([[1, 0]], stiffness=2.0))
    ...     pt.Simulator(s, dt=1.0 / steps, integrator=Midpoint()).run(steps, record_every=steps)
    ...     return abs(s.x[1, 0] - np.cos(2.0))
    >>> round(float(error(100) / error(200)), 1)
    4.0
    """

    #: The name by which ``Simulator(..., integrator=name)`` finds the class.
    name: str = ""
    #: Fewest particles for which the simulator runs the compiled kernels on
    #: every thread (None: ``simulator.PARALLEL_MIN_PARTICLES``).
    parallel_min_particles: int | None = None

    def advance(self, system: ParticleSystem, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """The state one step of ``dt`` after the system's state.

        The system's ``x`` and ``v`` are not changed; its ``time`` may be, to the time of the last
        evaluation (the caller, :class:`~potentia.Simulator`, restores it).

        Parameters
        ----------
        system : ParticleSystem
            The system, at the step's start (its ``time``).
        dt : float
            The step h > 0 (s).

        Returns
        -------
        x1 : (n, 3) float64
            Positions at the step's end (m).
        v1 : (n, 3) float64
            Velocities at the step's end (m/s). Both may be the integrator's own buffers,
            overwritten by the next step.

        Raises
        ------
        potentia.errors.SolverError
            If the step cannot be taken (a linear solve that fails or does not converge); the
            simulator reports it as a :class:`~potentia.SimulationError` naming the step.
        """
        raise NotImplementedError(f"{type(self).__name__} must override advance(system, dt)")

    def buffer(self, name: str, n: int) -> np.ndarray:
        """An (n, 3) float64 work array kept between steps under ``name``.

        Parameters
        ----------
        name : str
            The buffer's name, one per use within a step.
        n : int
            The number of particles; a buffer of another length is replaced by a new one (of zeros).

        Returns
        -------
        (n, 3) float64
            The buffer, holding what the last step left in it.
        """
        store = self.__dict__.setdefault("_buffers", {})
        buf = store.get(name)
        if buf is None or buf.shape[0] != n:
            buf = store[name] = np.zeros((n, 3))
        return buf

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"


def at(system: ParticleSystem, x: np.ndarray, v: np.ndarray, t: float) -> None:
    """Make t the system's time for the next evaluation, with its driven particles' state at t written into x, v."""
    system.time = t
    if system.has_drives:
        system.prescribe(x, v, t)


@njit(cache=True, parallel=True)
def axpy(out, y, a, c):
    """out = y + c a, over (n, 3) arrays (out may be y)."""
    for i in prange(out.shape[0]):
        for r in range(3):
            out[i, r] = y[i, r] + c * a[i, r]
