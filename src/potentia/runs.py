"""Runs that write a trajectory: start one at its first frame, continue one from its file, write its frames.

``potentia run``, ``potentia resume`` and each member of a sweep (:mod:`potentia.sweep`) are such runs;
they differ only in how they loop over frames (signals and a progress bar, or a sweep's stop file). What
they share is here, below both the command line and the sweeps:

- :func:`start`: a new file, its layout, and the first frame;
- :class:`Checkpoint`: the last frame of a file, read exactly (also from a float32 file), checked
  against the scene that is to continue it, and made into a simulator at that state;
- :func:`reopen`: the file's writer, to append to it;
- :func:`append`: one frame, after which the run goes on as one resumed from that frame would;
- :class:`Failure`: what went wrong with a run, in one line, with what was kept.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import __version__
from .io import TrajectoryFile, TrajectoryFileError, TrajectoryWriter
from .io.h5md import DiskFullError
from .scenes import Scene
from .simulator import Simulator


class Failure(RuntimeError):
    """The simulation, a check or writing the results failed (reported in one line; the CLI exits with 1)."""


def run_parameters(scene: Scene, **extra) -> dict:
    """The settings a trajectory keeps under ``/parameters`` (a resume rebuilds the run from them), and ``extra``."""
    return {
        "scene": scene.text, "scene_name": scene.name, "scene_label": scene.label,
        "scene_dir": str(scene.base_dir), "dt": scene.dt, "steps": scene.steps,
        "integrator": scene.integrator, "record_every": scene.record_every, "seed": scene.seed,
        "precision": scene.precision, "potentia_version": __version__, **extra,
    }  # fmt: skip


def start(scene: Scene, path: Path, parameters: dict, lock) -> tuple[Simulator, TrajectoryWriter]:
    """A new trajectory at ``path`` holding the scene's first frame, and the simulator at that state.

    Raises
    ------
    Failure
        The disk is too full for the file or its first frame; nothing was written.
    OSError
        The file cannot be created (the caller says how that reads to its user).
    """
    s = scene.system
    try:
        writer = TrajectoryWriter(path, s.masses, s.fixed, parameters, scene.connectivity(), scene.geometry(),
                                  precision=scene.precision, lock=lock, box=s.box)  # fmt: skip
    except DiskFullError as exc:
        raise Failure(f"{exc}; nothing was written") from None
    sim = Simulator(s, scene.dt, scene.integrator)
    try:
        append(writer, sim)
    except OSError as exc:  # DiskFullError included
        writer.discard()
        raise Failure(f"{exc}; nothing was written") from None
    return sim, writer


def reopen(path: Path, lock) -> TrajectoryWriter:
    """The writer of an existing trajectory, to append frames to it (a :class:`Failure` when the disk is full)."""
    try:
        return TrajectoryWriter.reopen(path, lock=lock)
    except DiskFullError as exc:
        raise Failure(str(exc)) from None


def append(writer: TrajectoryWriter, sim: Simulator) -> None:
    """Write the current state as a frame; the run then goes on as one resumed from that frame would.

    The terms restart there (:meth:`~potentia.ParticleSystem.restart`): a resume builds its neighbour
    lists at this state, and so does the run.
    """
    s = sim.system
    writer.append(sim.step_count, sim.time, s.x, s.v, s.kinetic_energy(), s.potential_energy(),
                  images=s.images if s.box is not None else None)  # fmt: skip
    s.restart()


def write_failed(writer: TrajectoryWriter, exc: OSError) -> Failure:
    """The one-line report of a frame that could not be written; closes the writer."""
    try:
        writer.close()
    except (OSError, RuntimeError):
        pass
    kept = f"{writer.path} holds the frames recorded before ({writer.frames})"
    if isinstance(exc, DiskFullError):
        return Failure(f"{exc}. {kept}; make room, then continue with: potentia resume {writer.path}")
    return Failure(f"{exc}. {kept} (the file was left as a killed run leaves it); make room, then continue "
                   f"with: potentia resume {writer.path}")  # fmt: skip


def box_text(box) -> str:
    """ "open space", or "a periodic box of Lx × Ly × Lz"."""
    return "open space" if box is None else f"a periodic box of {' × '.join(f'{e:.6g}' for e in box)}"


@dataclass(frozen=True)
class Checkpoint:
    """The state a run continues from: the last frame of its trajectory.

    Attributes
    ----------
    path : Path, the file
    step : int, the frame's step
    x, v : (n, 3) float64, exact (a float32 file keeps its last frame in float64 too)
    images : (n, 3) int64 or None, the box lengths each particle was wrapped by (None: open space, or
        a periodic file written before potentia kept them)
    box : (3,) float64 or None
    """

    path: Path
    step: int
    x: np.ndarray
    v: np.ndarray
    images: np.ndarray | None
    box: np.ndarray | None

    @classmethod
    def read(cls, f: TrajectoryFile) -> Checkpoint:
        """The last frame of the open file ``f``; a non-finite one cannot be continued (TrajectoryFileError)."""
        step, x, v = f.last_state()
        if not (np.isfinite(x).all() and np.isfinite(v).all()):
            raise TrajectoryFileError(f"{f.path}: its last frame (step {step}) holds non-finite positions or "
                                      "velocities, so the run cannot continue from it")  # fmt: skip
        return cls(Path(f.path), int(step), x, v, f.images(-1) if f.has_images else None, f.box)

    def simulator(self, scene: Scene) -> Simulator:
        """A simulator of the scene's system at this state, step and time: the run continued.

        Raises TrajectoryFileError (one line) when the scene no longer builds the file's particles or box.
        """
        s = scene.system
        if s.n != len(self.x):
            raise TrajectoryFileError(f"{self.path}: the scene now builds {s.n} particles, the file holds "
                                      f"{len(self.x)}")  # fmt: skip
        if (s.box is None) != (self.box is None) or (self.box is not None and not np.array_equal(s.box, self.box)):
            raise TrajectoryFileError(f"{self.path}: the scene now builds {box_text(s.box)}, the file holds "
                                      f"{box_text(self.box)}")  # fmt: skip
        s.set_state(self.x, self.v)  # the frame's positions are in the box already
        if self.images is not None:
            s.images[...] = self.images
        sim = Simulator(s, scene.dt, scene.integrator)
        sim.step_count, sim.time = self.step, self.step * scene.dt
        return sim
