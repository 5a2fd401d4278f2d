"""What an export writer is given: the open trajectory, the chosen frames, the output and the drawing.

Each format's writer (:mod:`potentia.io.usd`, :mod:`potentia.io.vtk`, and
``write_hair_frames`` in :mod:`potentia.io.exports`) is a function of one
:class:`ExportJob`; :func:`potentia.io.exports.export` builds the job and calls it.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .h5md import TrajectoryFile
from .topology import Layout, layout


@dataclass
class ExportJob:
    """What a format writer needs: the open trajectory, the frames, the output and the drawing."""

    file: TrajectoryFile
    frames: np.ndarray
    out: Path
    width: float  # m, the drawn width of strands and points
    fps: float | None = None  # USD: time codes per second (default: the trajectory's frame rate)
    unwrap: bool = False  # a periodic file's positions as never wrapped (TrajectoryFile.unwrapped)

    @property
    def name(self) -> str:
        return self.file.path.stem

    @property
    def layout(self) -> Layout:
        """Lines (strands, or springs), the grid, and the loose particles (:func:`topology.layout`)."""
        return layout(self.file.connectivity, self.file.n_particles)

    def frames_read(self) -> Iterator[tuple[int, float, np.ndarray, np.ndarray]]:
        """(frame index, time in s, x (n, 3), v (n, 3)) of each chosen frame, read one at a time.

        With ``unwrap``, x is the unwrapped position x + images · L of a periodic file.
        """
        for i in self.frames:
            x, v = self.file.frame(int(i), unwrapped=self.unwrap)
            yield int(i), float(self.file.times[i]), x, v
