"""Runs that write a trajectory: start one at its first frame, continue one from its file, write its frames.

``potentia run``, ``potentia resume`` and each member of a sweep (:mod:`potentia.sweep`) are such runs;
they differ only in how they loop over frames (signals and a progress bar, or a sweep's stop file). What
they share is here, below both the command line and the sweeps, which only parse, loop and report: a
run's lock on its file, its writer and its simulator are made here, in this order, and nowhere else.

- :func:`begin`: the lock, then a new file with its layout and first frame, and the simulator;
- :func:`resume`: the lock, then the last frame of an existing file (a :class:`Checkpoint`), checked
  against the scene that is to continue it, the simulator at that state, and the file's writer;
- :func:`resume_or_begin`: :func:`resume` a file that exists, else :func:`begin` it (a sweep's member);
- :func:`append`: one frame, after which the run goes on as one resumed from that frame would;
- :class:`Failure`: what went wrong with a run, in one line, with what was kept.
"""

from __future__ import annotations

import errno
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from . import __version__
from .io import TrajectoryFile, TrajectoryFileError, TrajectoryWriter
from .io.atomic import remove_abandoned
from .io.h5md import DiskFullError, WriterLock, acquire_lock
from .scenes import Scene, scene_from_text
from .simulator import Simulator

#: The run settings a file must hold to be resumed from its own scene, and that a scene given to
#: :func:`resume` must share with the file.
SETTINGS = ("dt", "steps", "integrator", "record_every", "seed")


class Failure(RuntimeError):
    """The simulation, a check or writing the results failed (reported in one line; the CLI exits with 1)."""


class OutputExistsError(FileExistsError):
    """The trajectory of a new run exists already, and it is not to be replaced (``force`` is False)."""


def run_parameters(scene: Scene, **extra) -> dict:
    """The settings a trajectory keeps under ``/parameters`` (a resume rebuilds the run from them), and ``extra``."""
    return {
        "scene": scene.text, "scene_name": scene.name, "scene_label": scene.label,
        "scene_dir": str(scene.base_dir), "dt": scene.dt, "steps": scene.steps,
        "integrator": scene.integrator, "record_every": scene.record_every, "seed": scene.seed,
        "precision": scene.precision, "potentia_version": __version__, **extra,
    }  # fmt: skip


def begin(scene: Scene, path: Path, parameters: dict | None = None, *, force: bool = False,
          author: str | None = None) -> tuple[Simulator, TrajectoryWriter]:  # fmt: skip
    """Take the lock on writing ``path``, then :func:`start` the run there.

    ``parameters``: the settings to keep in the file (default: :func:`run_parameters`); ``force``:
    replace a trajectory that exists (it stays whole until the new one has its first frame);
    ``author``: the name in the file's ``/h5md/author`` (default: none of the user's).

    Raises
    ------
    TrajectoryFileError
        Another process is writing ``path``.
    OutputExistsError
        ``path`` exists and ``force`` is False; nothing was written.
    Failure
        The disk is too full for the file or its first frame; nothing was written.
    OSError
        The lock or the file cannot be created (the caller says how that reads to its user).
    """
    lock = acquire_lock(path)  # before looking at the file: another run may be about to create it
    try:
        if path.exists() and not force:
            raise OutputExistsError(errno.EEXIST, "the trajectory exists", str(path))
        return start(scene, path, run_parameters(scene) if parameters is None else parameters, lock, author=author)
    except BaseException:
        lock.release()  # the writer releases it once made; this is for an error before
        raise


def start(scene: Scene, path: Path, parameters: dict, lock: WriterLock,
          author: str | None = None) -> tuple[Simulator, TrajectoryWriter]:  # fmt: skip
    """A new trajectory at ``path`` holding the scene's first frame, and the simulator at that state.

    ``lock``: the file's lock, taken by the caller (:func:`begin`); the writer releases it.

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
                                  precision=scene.precision, lock=lock, box=s.box, si_units=scene.units == "SI",
                                  author=author)  # fmt: skip
    except DiskFullError as exc:
        raise Failure(f"{exc}; nothing was written") from None
    sim = Simulator(s, scene.dt, scene.integrator, **scene.integrator_options())
    try:
        append(writer, sim)
    except OSError as exc:  # DiskFullError included
        writer.discard()
        raise Failure(f"{exc}; nothing was written") from None
    return sim, writer


def reopen(path: Path, lock: WriterLock) -> TrajectoryWriter:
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
        sim = Simulator(s, scene.dt, scene.integrator, **scene.integrator_options())
        sim.step_count, sim.time = self.step, self.step * scene.dt
        return sim


@dataclass
class Resumed:
    """A run continued from the last frame of its trajectory (:func:`resume`).

    Attributes
    ----------
    scene : Scene
        The scene, with the file's run settings.
    step : int
        The step of the file's last frame, where the run continues (0 for a run :func:`resume_or_begin` began).
    sim : Simulator
        The scene's system at that frame's state, step and time.
    writer : TrajectoryWriter or None
        The file's writer, holding its lock, to append to; None when the file is complete already
        (``step >= scene.steps``: nothing was opened for writing, and the lock is released).
    found : object
        What ``inspect`` found in the file (None without it, or for a run that began).
    """

    scene: Scene
    step: int
    sim: Simulator
    writer: TrajectoryWriter | None
    found: Any = None

    @property
    def complete(self) -> bool:
        """Whether the file holds every step of the run already."""
        return self.writer is None


def resume(path: Path, scene: Scene | None = None, *,
           inspect: Callable[[TrajectoryFile], Any] | None = None) -> Resumed:  # fmt: skip
    """Take the lock on writing ``path``, then continue the run it holds from its last frame.

    ``scene``: the scene to continue, which must be the one the file holds, with the same run
    settings (a sweep's member); None: the file's own scene and settings (``potentia resume``).
    ``inspect(f)``: called with the open file, under the lock, before anything is written; its
    result is :attr:`Resumed.found`.

    Raises
    ------
    TrajectoryFileError
        The file cannot be read, holds no run settings or another run than ``scene``, holds no
        frame to continue from, its scene no longer builds its particles, or another process is writing it.
    Failure
        No room on the disk to open it for appending.
    OSError
        The lock cannot be taken or the file cannot be opened for writing (a read-only file or folder).
    """
    path = Path(path)
    if not path.is_file():
        TrajectoryFile(path)  # says what the path is instead
    lock = acquire_lock(path)  # first: another process may be writing it
    try:
        return _continue(path, scene, lock, inspect)
    except BaseException:
        lock.release()  # the writer releases it once made; this is for an error before
        raise


def resume_or_begin(scene: Scene, path: Path, parameters: dict | None = None, *,
                    inspect: Callable[[TrajectoryFile], Any] | None = None) -> Resumed:  # fmt: skip
    """:func:`resume` the run of ``scene`` at ``path`` if the file exists, else :func:`begin` it (step 0).

    The lock is taken before the file is looked at, so that two attempts at one run never both begin it.
    Raises as :func:`resume` and :func:`begin` do.
    """
    lock = acquire_lock(path)
    try:
        if path.exists():
            return _continue(path, scene, lock, inspect)
        sim, writer = start(scene, path, run_parameters(scene) if parameters is None else parameters, lock)
        return Resumed(scene, 0, sim, writer)
    except BaseException:
        lock.release()
        raise


def _continue(path: Path, scene: Scene | None, lock: WriterLock,
              inspect: Callable[[TrajectoryFile], Any] | None) -> Resumed:  # fmt: skip
    """:func:`resume` with the lock held: the checks, the simulator, and the writer (unless complete)."""
    with TrajectoryFile(path) as f:
        p = f.parameters
        if scene is None:
            missing = [k for k in (*SETTINGS, "scene_dir") if k not in p]
            if missing or not f.scene:
                raise TrajectoryFileError(f"{path}: has no run settings to resume from (missing {missing or 'scene'})")
        else:
            differs = [k for k in (*SETTINGS, "precision") if p.get(k) != getattr(scene, k)]
            if f.scene != scene.text or differs:
                what = f"its {', '.join(differs)}" if differs else "its scene"
                raise TrajectoryFileError(f"{path}: holds another run ({what} differs from this member's); remove it "
                                          "or choose another --out")  # fmt: skip
        checkpoint = Checkpoint.read(f)  # exact, also in a float32 file (its float64 checkpoint)
        found = inspect(f) if inspect is not None else None
        text = f.scene
    if scene is None:
        scene = scene_from_text(text, label=p.get("scene_label", str(path)), base_dir=Path(p["scene_dir"]),
                                overrides={k: p[k] for k in SETTINGS})  # fmt: skip
    sim = checkpoint.simulator(scene)  # first: a scene that no longer builds the file's particles is refused
    if checkpoint.step >= scene.steps:
        lock.release()
        return Resumed(scene, checkpoint.step, sim, None, found)
    return Resumed(scene, checkpoint.step, sim, reopen(path, lock), found)


def clean_up(folder: Path) -> str | None:
    """Remove the hidden temporaries that killed writers left in ``folder``; a one-line report, or None.

    Only those whose writing process is gone (:func:`~potentia.io.atomic.remove_abandoned`): a
    running writer's are never touched.
    """
    removed = remove_abandoned(folder)
    if not removed:
        return None
    shown = ", ".join(removed[:3]) + (f" and {len(removed) - 3} more" if len(removed) > 3 else "")
    noun = "temporary" if len(removed) == 1 else "temporaries"
    return f"removed {len(removed)} {noun} left in {folder} by killed writers: {shown}"


def total_energy(path: Path) -> np.ndarray:
    """The total energy (kinetic and potential) of every frame of the trajectory ``path``."""
    with TrajectoryFile(path) as f:
        return f.kinetic_energy + f.potential_energy
