"""Trajectory files (H5MD) and the ``.hair`` strand format."""

from .h5md import TrajectoryFile, TrajectoryFileError, TrajectoryWriter, load
from .hair import HairFileError, HairModel, read_hair, write_hair

__all__ = [
    "HairFileError",
    "HairModel",
    "TrajectoryFile",
    "TrajectoryFileError",
    "TrajectoryWriter",
    "load",
    "read_hair",
    "write_hair",
]
