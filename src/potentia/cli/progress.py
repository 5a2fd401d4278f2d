"""A progress bar for long runs, drawn on a terminal only, and the speed a run reports at its end.

Time spent compiling kernels (:func:`potentia._compile.compile_seconds`) is not stepping: the rates
leave it out, and the closing line says it apart.
"""

from __future__ import annotations

import sys
import time

from .._compile import compile_seconds
from .._text import clock


class Progress:
    """Steps, simulated time, steps per second and ETA, redrawn at most 10 times a second.

    Parameters
    ----------
    total : int
        The step count at the end of the run.
    start : int
        The step count now (non-zero when resuming).
    dt : float
        The time step, in ``time_unit``.
    enabled : bool
        Draw at all (the caller passes False for ``--quiet`` or a non-terminal).
    stream : file, optional
        Where to draw (default: standard error).
    time_unit : str, default "s"
        How simulated time is labelled ("τ" for a scene in reduced units).
    """

    def __init__(self, total: int, start: int, dt: float, enabled: bool, stream=None, time_unit: str = "s") -> None:
        self.total, self.start, self.dt, self.time_unit = total, start, dt, time_unit
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self._t0 = time.perf_counter()
        self._compiled0 = compile_seconds()
        self._last = 0.0
        self._step = start

    def update(self, step: int, force: bool = False) -> None:
        self._step = step
        if not self.enabled:
            return
        now = time.perf_counter()
        if not force and now - self._last < 0.1:
            return
        self._last = now
        done = step - self.start
        rate = done / max(now - self._t0 - self.compiling(), 1e-9)
        eta = (self.total - step) / rate if rate > 0 else float("inf")
        frac = step / self.total if self.total else 1.0
        bar = "#" * int(24 * frac)
        eta_s = clock(eta) if eta != float("inf") else "?"
        self.stream.write(
            f"\r[{bar:<24}] {step}/{self.total} steps  t = {step * self.dt:.4g} {self.time_unit}  {rate:,.0f} steps/s  "
            f"ETA {eta_s}  "
        )
        self.stream.flush()

    def compiling(self) -> float:
        """Seconds spent compiling kernels since the bar was made."""
        return compile_seconds() - self._compiled0

    def timing(self, steps: int) -> str:
        """How long the ``steps`` steps since the bar was made took, compilation apart.

        For example "in 5.10 s wall time (94 steps/s)", followed by ", after 35.2 s compiling kernels
        once" when kernels were compiled meanwhile.
        """
        compiling = self.compiling()
        wall = time.perf_counter() - self._t0 - compiling
        text = f"in {wall:.2f} s wall time ({steps / max(wall, 1e-9):,.0f} steps/s)"
        return text + (f", after {compiling:.1f} s compiling kernels once" if compiling > 0 else "")

    def close(self) -> None:
        if self.enabled:
            self.update(self._step, force=True)
            self.stream.write("\n")
            self.stream.flush()
