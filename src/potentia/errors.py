"""Exceptions raised by potentia."""

from __future__ import annotations


class SimulationError(RuntimeError):
    """A step that failed: its state became non-finite, or its linear solve could not be done.

    The system is left at the last good state, so nothing computed before
    the failing step is lost.

    Parameters
    ----------
    message : str
        The one-line message, naming the step, the time and the cause.
    step : int
        The step that failed.
    time : float
        Simulated time at the start of that step (s).
    cause : str, optional
        What went wrong; default the message.

    Attributes
    ----------
    step : int
        The step (counted from the simulator's start, 1-based) that failed.
    time : float
        Simulated time at the start of that step (s).
    cause : str
        What went wrong, in words (e.g. "the state became non-finite").
    """

    def __init__(self, message: str, step: int, time: float, cause: str = "") -> None:
        super().__init__(message)
        self.step = step
        self.time = time
        self.cause = cause or message


class SolverError(ArithmeticError):
    """A linear solve inside a step that no solver could complete.

    Raised by integrators; :class:`~potentia.Simulator` reports it as a
    :class:`SimulationError` that names the step. The message says why: a
    singular matrix, conjugate gradients that did not converge, or a system
    whose entries are not finite.
    """
