"""Trajectory files (H5MD)."""

from .h5md import TrajectoryFile, TrajectoryFileError, TrajectoryWriter, load

__all__ = ["TrajectoryFile", "TrajectoryFileError", "TrajectoryWriter", "load"]
