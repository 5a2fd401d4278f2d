"""Exceptions raised by potentia."""

from __future__ import annotations


class SimulationError(RuntimeError):
    """A simulation whose state became non-finite.

    The system is left at the last finite state, so nothing computed before
    the failing step is lost.

    Attributes
    ----------
    step : int
        The step (counted from the simulator's start, 1-based) that produced
        the non-finite state.
    time : float
        Simulated time at the start of that step, in seconds.
    """

    def __init__(self, message: str, step: int, time: float) -> None:
        super().__init__(message)
        self.step = step
        self.time = time
