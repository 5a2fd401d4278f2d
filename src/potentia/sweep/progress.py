"""A progress bar over a sweep's members (done, failed, running, ETA), drawn on a terminal only."""

from __future__ import annotations

import sys
import time

from .._text import clock


class MemberProgress:
    """Members done, failed and running, and the ETA, redrawn at most 5 times a second.

    Parameters
    ----------
    total : int
        Members in the sweep.
    done : int
        Members complete before this run began (skipped).
    enabled : bool
        Draw at all (False for ``--quiet`` or a non-terminal).
    """

    def __init__(self, total: int, done: int, enabled: bool, stream=None) -> None:
        self.total, self.skipped = total, done
        self.done, self.failed, self.running = done, 0, 0
        self.enabled = enabled
        self.stream = stream or sys.stderr
        self._t0 = time.perf_counter()
        self._last = 0.0

    def start(self) -> None:
        """Count the ETA from now (the members were submitted; the cluster's start is not theirs)."""
        self._t0 = time.perf_counter()

    def update(self, done: int, failed: int, running: int, force: bool = False) -> None:
        self.done, self.failed, self.running = done, failed, running
        if not self.enabled:
            return
        now = time.perf_counter()
        if not force and now - self._last < 0.2:
            return
        self._last = now
        finished = done + failed - self.skipped
        left = self.total - done - failed
        eta = left * (now - self._t0) / finished if finished > 0 else float("inf")
        frac = (done + failed) / self.total if self.total else 1.0
        bar = "#" * int(24 * frac)
        eta_s = clock(eta) if eta != float("inf") else "?"
        self.stream.write(f"\r[{bar:<24}] {done + failed}/{self.total} members: {done} done, {failed} failed, "
                          f"{running} running  ETA {eta_s}  ")  # fmt: skip
        self.stream.flush()

    def close(self) -> None:
        if self.enabled:
            self.update(self.done, self.failed, self.running, force=True)
            self.stream.write("\n")
            self.stream.flush()
