"""The motion a fit reproduces: recorded positions at frames a whole number of steps apart.

:func:`read_recording` turns what :func:`potentia.fit` is given as its ``trajectory`` (an H5MD file that
``potentia run`` or a :class:`~potentia.io.TrajectoryWriter` wrote, a :class:`~potentia.Trajectory`, or an
array of positions) into a :class:`Recording`: the positions of every frame, frame 0 being the initial
state at t = 0 and frame k the state after k · every steps of dt.
"""

from __future__ import annotations

import numbers
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..io import TrajectoryFile
from ..simulator import Trajectory

#: Frame times may differ from k · every · dt by this fraction of a step (the file's times are sums of steps).
TIME_TOLERANCE = 1e-6


@dataclass(frozen=True)
class Recording:
    """Recorded positions at frames ``every`` steps of ``dt`` apart; frame 0 is the initial state (t = 0).

    Attributes
    ----------
    positions : (F, n, 3) float64
        Positions of each frame (m).
    dt : float or None
        The time step (s) the frames are counted in, or None where the recording does not say.
    every : int or None
        Steps between frames, or None where the recording does not say (frame times and no dt).
    times : (F,) float64 or None
        The frames' times (s), where the recording has them.
    label : str
        What the recording is, for messages: the file's path, "the Trajectory", "the positions array".
    dropped : int
        Recorded frames left out: those after the last frame on the grid t_k = k · every · dt (the last
        frame of a run that does not end on it).
    """

    positions: np.ndarray
    dt: float | None
    every: int | None
    times: np.ndarray | None
    label: str
    dropped: int = 0

    @property
    def frames(self) -> int:
        """Frames after the initial one, the frames a fit compares: F − 1."""
        return len(self.positions) - 1

    @property
    def particles(self) -> int:
        """Particles of each frame, n."""
        return self.positions.shape[1]

    def on_grid(self, dt: float, every: int | None = None) -> Recording:
        """The recording in steps of ``dt`` (s): its ``every`` from its frame times, the frames on that grid.

        Parameters
        ----------
        dt : float
            The time step (s) of the simulation that is to reproduce it.
        every : int, optional
            Steps between frames, for a recording without times (an array); checked against the times otherwise.

        Returns
        -------
        Recording
            With ``dt`` and ``every`` set, and ``positions`` the frames at t_k = k · every · dt, k = 0, 1, …
            up to the first frame off that grid (the last frame of a run that stopped between frames).

        Raises
        ------
        ValueError
            When the frames are not a whole number of steps of ``dt`` apart, ``every`` disagrees with the
            frame times, or a recording without times has no ``every``.
        """
        if self.times is None:
            every = self.every if every is None else every
            if every is None:
                raise ValueError(f"trajectory: {self.label} has no frame times; give every= (the steps between its "
                                 "frames)")  # fmt: skip
            return Recording(self.positions, dt, _every(every), None, self.label)
        interval = float(self.times[1] - self.times[0])
        ratio = interval / dt
        steps = round(ratio)
        if steps < 1 or abs(ratio - steps) > TIME_TOLERANCE * max(1, steps):
            raise ValueError(f"trajectory: the frames of {self.label} are {interval:.6g} s apart, not a whole "
                             f"number of steps of dt = {dt:.6g} s")  # fmt: skip
        if every is not None and _every(every) != steps:
            raise ValueError(f"every: {every} steps of dt = {dt:.6g} s is not the {interval:.6g} s between the "
                             f"frames of {self.label} ({steps} steps)")  # fmt: skip
        k = np.arange(len(self.times))
        off = np.abs(self.times - k * steps * dt) > TIME_TOLERANCE * dt
        kept = int(np.argmax(off)) if off.any() else len(self.times)
        return Recording(self.positions[:kept], dt, steps, self.times[:kept], self.label, len(self.times) - kept)


def _every(value) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
        raise ValueError(f"every must be an integer >= 1 (steps between recorded frames), got {value!r}")
    return int(value)


def read_recording(trajectory) -> Recording:
    """The recording a fit is given: an H5MD file, a :class:`~potentia.Trajectory`, or an (F, n, 3) array.

    Parameters
    ----------
    trajectory : str, os.PathLike, Trajectory, Recording or (F, n, 3) array_like
        An H5MD trajectory file (read with :class:`~potentia.io.TrajectoryFile`: its positions, frame times
        and the ``dt`` it was run with), a :class:`~potentia.Trajectory` (``Simulator.run``, :func:`potentia.load`),
        or the positions (m) of F frames, frame 0 the initial state (a :class:`Recording` is returned as it is).

    Returns
    -------
    Recording
        With ``times`` from a file or a Trajectory, and ``dt`` from a file's run settings (else from the
        times and step counts of its first two frames).

    Raises
    ------
    TrajectoryFileError
        For a file that is missing or is not a potentia trajectory.
    ValueError
        For fewer than two frames, non-finite positions, or a first frame that is not at t = 0.
    """
    if isinstance(trajectory, Recording):
        return trajectory
    dt = times = steps = None
    if isinstance(trajectory, str | os.PathLike):
        path = Path(trajectory)
        with TrajectoryFile(path) as f:
            recorded = f.to_trajectory()
            given = f.parameters.get("dt")
        dt = float(given) if isinstance(given, numbers.Real) and given > 0 else None
        positions, times, steps, label = recorded.positions, recorded.times, recorded.steps, str(path)
    elif isinstance(trajectory, Trajectory):
        positions, times, steps, label = trajectory.positions, trajectory.times, trajectory.steps, "the Trajectory"
    else:
        label = "the positions array"
        try:
            positions = np.array(trajectory, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"trajectory must be an H5MD file, a potentia.Trajectory or an (F, n, 3) array of "
                             f"positions: {exc}") from None  # fmt: skip
    positions = np.asarray(positions, dtype=np.float64)
    if positions.ndim != 3 or positions.shape[2] != 3:
        raise ValueError(f"trajectory: {label} must hold positions of shape (F, n, 3), got {positions.shape}")
    if len(positions) < 2:
        raise ValueError(f"trajectory: {label} holds {len(positions)} frame(s); a fit needs the initial state and "
                         "at least one frame after it")  # fmt: skip
    bad = ~np.isfinite(positions)
    if bad.any():
        k, i, _ = (int(j) for j in np.argwhere(bad)[0])
        raise ValueError(f"trajectory: {label} holds a non-finite position (frame {k}, particle {i})")
    if times is not None:
        times = np.asarray(times, dtype=np.float64)
        if times[0] != 0.0:
            raise ValueError(f"trajectory: the first frame of {label} is at t = {times[0]:.6g} s; a fit simulates "
                             "from t = 0, so its first frame must be the initial state")  # fmt: skip
        if not np.all(np.diff(times) > 0):
            raise ValueError(f"trajectory: the frame times of {label} do not increase")
        if dt is None and steps[1] > steps[0]:  # the step the frames were counted in
            dt = float(times[1] - times[0]) / int(steps[1] - steps[0])
    return Recording(positions, dt, None, times, label)
