"""Reading trajectory files: :class:`TrajectoryFile` (frame by frame) and :func:`load` (whole).

A file is opened for reading by :func:`open_for_reading`, which also opens the file of a running or
killed writer (in HDF5's SWMR mode, with bounded metadata reads: :mod:`~potentia.io.h5md.swmr`) and
reads what a truncated one holds whole; its layout is then checked (:mod:`~potentia.io.h5md.layout`)
before anything of it is read, and frames a killed writer damaged are left out of its count.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import h5py
import numpy as np

from ...simulator import Trajectory
from ...system import unwrap
from ..geometry import sphere_motions
from .layout import (
    CHECKPOINT,
    IMAGE,
    TrajectoryFileError,
    check_layout,
    check_parameters,
    checkpoint_datasets,
    damage,
    extended,
    frame_count,
    scene_text,
)
from .swmr import intact_frames, open_swmr_reader, open_truncated, real_size


class TrajectoryFile:
    """Read access to a potentia H5MD file, frame by frame or whole.

    Frames are read on demand (:meth:`frame`, :meth:`frames`), so a file larger
    than memory can be processed. Use as a context manager, or call :meth:`close`.

    Parameters
    ----------
    path : str or path-like
        The trajectory file, opened for reading (in HDF5's SWMR mode when a writer holds it).

    Raises
    ------
    TrajectoryFileError
        When the file is missing, is not HDF5, or lacks potentia's layout.
    """

    def __init__(self, path) -> None:
        self.path = Path(path)
        self._f = open_for_reading(self.path)
        try:
            with damage(self.path):
                check_layout(self._f, self.path)
                self._read_header()
        except BaseException:
            self._f.close()
            raise

    def _read_header(self) -> None:
        f = self._f
        self.masses = f["particles/all/mass"][()].astype(np.float64, copy=False)
        self.fixed = f["particles/all/fixed"][()].astype(bool)
        edges = f["particles/all/box"].get("edges") if "particles/all/box" in f else None
        #: (3,) edge lengths of a periodic box (m), or None for open space.
        self.box = None if edges is None else edges[()]
        if self.box is not None:
            if not (isinstance(edges, h5py.Dataset) and edges.shape == (3,) and edges.dtype.kind == "f"
                    and np.all(np.isfinite(self.box)) and np.all(self.box > 0)):  # fmt: skip
                raise TrajectoryFileError(f"{self.path}: inconsistent file: /particles/all/box/edges is not three "
                                          "positive edge lengths")  # fmt: skip
            self.box = self.box.astype(np.float64)
        #: Whether the file stores each frame's image counts (/particles/all/image): a periodic box.
        self.has_images = IMAGE in f
        if self.has_images and self.box is None:
            raise TrajectoryFileError(f"{self.path}: inconsistent file: it has /{IMAGE} but no periodic box "
                                      "(/particles/all/box/edges) for the image counts to count")  # fmt: skip
        self.n_particles = len(self.masses)
        #: How the file stores positions and velocities: "float64" or "float32" (read as float64 either way).
        self.precision = str(f["particles/all/position/value"].dtype)
        self._read_counts()
        p = f["parameters/potentia"]
        self.parameters = {k: _plain(v) for k, v in p.attrs.items()}
        check_parameters(self.parameters, self.path)
        self.scene = scene_text(p["scene"][()], self.path) if "scene" in p else ""
        self.connectivity = {k: ds[()] for k, ds in f["connectivity"].items()}
        for name, idx in self.connectivity.items():
            if idx.ndim != 2 or idx.size and (idx.min() < -1 or idx.max() >= self.n_particles):
                raise TrajectoryFileError(f"{self.path}: inconsistent file: /connectivity/{name} does not index "
                                          f"{self.n_particles} particles")  # fmt: skip
        self.geometry = {k: ds[()] for k, ds in p["geometry"].items()} if "geometry" in p else {}
        spheres = self.geometry.get("spheres")
        if spheres is not None and (spheres.ndim != 2 or spheres.shape[1] != 4):
            raise TrajectoryFileError(f"{self.path}: inconsistent file: geometry/spheres is not (k, 4)")
        try:
            sphere_motions(self.geometry)  # the keyframes of moving spheres, drawn at each frame's time
        except ValueError as exc:
            raise TrajectoryFileError(f"{self.path}: inconsistent file: {exc}") from None

    def _read_counts(self) -> None:
        f = self._f
        #: Frames on disk (counted by the step datasets), the intact ones among them included.
        self.frames_on_disk = frame_count(f)
        #: None, or what cannot be read: the file of a killed writer may end in frames whose index
        #: it was writing; those are left out of :attr:`n_frames` (``resume`` continues before them).
        self.damage = None
        F = self.frames_on_disk
        if f.swmr_mode:  # a running, killed or starved writer's file: do its last frames read?
            F, failed = intact_frames(f, F)
            if failed is not None:
                cause = ("the file ends before them: a full disk stopped its writer" if real_size(f) is not None
                         else "the writer was killed while writing them")  # fmt: skip
                self.damage = f"frames {F}..{self.frames_on_disk - 1} cannot be read (/{failed}: {cause})"
        self.n_frames = F
        self.steps = f["particles/all/position/step"][:F].astype(np.int64, copy=False)
        self.times = f["particles/all/position/time"][:F].astype(np.float64, copy=False)
        self.kinetic_energy = f["observables/kinetic_energy/value"][:F].astype(np.float64, copy=False)
        self.potential_energy = f["observables/potential_energy/value"][:F].astype(np.float64, copy=False)

    def refresh(self) -> int:
        """Take in the frames a running writer has flushed since the file was opened; returns the frame count.

        A file that a writer holds open is read in HDF5's SWMR mode, where new
        frames appear only after this call. ``steps``, ``times`` and the
        energies are re-read when the count has grown.

        Returns
        -------
        int
            The number of intact frames, :attr:`n_frames`.
        """
        f = self._f
        with damage(self.path):
            if f.swmr_mode:
                for name in extended(f):
                    f[name].refresh()
            if frame_count(f) != self.frames_on_disk:
                self._read_counts()
        return self.n_frames

    def _index(self, i: int) -> int:
        if not -self.n_frames <= i < self.n_frames:
            raise IndexError(f"frame {i} out of range: {self.path} holds {self.n_frames} frames")
        return i % self.n_frames

    def frame(self, i: int, unwrapped: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """The positions and velocities of frame ``i``.

        In a periodic box the positions are wrapped into it; with ``unwrapped`` they are
        positions + images · edges instead, as if never wrapped (raises as :meth:`images` does).

        Parameters
        ----------
        i : int
            The frame; negative counts from the end.
        unwrapped : bool, optional
            Rebuild the positions as if never wrapped into the box (default False).

        Returns
        -------
        positions : (n, 3) float64
            Positions (m).
        velocities : (n, 3) float64
            Velocities (m/s).

        Raises
        ------
        IndexError
            If ``i`` is out of range.
        TrajectoryFileError
            If the frame cannot be read, or, with ``unwrapped``, as :meth:`images`.
        """
        i = self._index(i)
        x, v = (self._read(f"particles/all/{name}/value", i) for name in ("position", "velocity"))
        if unwrapped and self.box is not None:
            x = unwrap(x, self.images(i), self.box)
        return x, v

    def _read(self, name: str, i: int) -> np.ndarray:
        """Frame ``i`` of the dataset ``name``, as float64 whatever the file stores (another writer may use float32)."""
        with damage(self.path, f"frame {i} of /{name}"):
            return self._f[name][i].astype(np.float64, copy=False)

    def images(self, i: int) -> np.ndarray:
        """The image counts of frame ``i``, (n, 3) int64: the box lengths each particle has been wrapped by.

        As :attr:`~potentia.ParticleSystem.images` was when the frame was recorded;
        zeros for a file in open space (no periodic box).

        Parameters
        ----------
        i : int
            The frame; negative counts from the end.

        Returns
        -------
        (n, 3) int64
            The image counts.

        Raises
        ------
        IndexError
            If ``i`` is out of range.
        TrajectoryFileError
        TrajectoryFileError
            When the file has a periodic box but no image counts (written before
            potentia kept them), or they cannot be read.
        """
        i = self._index(i)
        if self.box is None:
            return np.zeros((self.n_particles, 3), dtype=np.int64)
        if not self.has_images:
            raise TrajectoryFileError(f"{self.path}: holds no image counts (/{IMAGE}; it was written before potentia "
                                      "kept them), so its unwrapped positions cannot be rebuilt")  # fmt: skip
        with damage(self.path, f"frame {i} of /{IMAGE}/value (its image counts)"):
            return self._f[f"{IMAGE}/value"][i].astype(np.int64, copy=False)

    def unwrapped(self, i: int) -> np.ndarray:
        """The positions of frame ``i`` as if never wrapped into the box, (n, 3): positions + images · edges.

        The positions themselves (:meth:`frame`) for a file in open space.

        Parameters
        ----------
        i : int
            The frame; negative counts from the end.

        Returns
        -------
        (n, 3) float64
            The unwrapped positions (m).

        Raises
        ------
        IndexError
            If ``i`` is out of range.
        TrajectoryFileError
            As :meth:`images` does.
        """
        return self.frame(i, unwrapped=True)[0]

    def last_state(self) -> tuple[int, np.ndarray, np.ndarray]:
        """The step, positions and velocities of the last frame, exactly as the simulation had them.

        What ``resume`` continues from: the last frame itself in a float64 file;
        in a float32 file, its float64 copy in the checkpoint (see the module
        docstring), checked against the frame.

        Returns
        -------
        step : int
            The step count of the last frame.
        x : (n, 3) float64
            Its positions (m).
        v : (n, 3) float64
            Its velocities (m/s).

        Raises
        ------
        TrajectoryFileError
            When the file holds no frame, or its frames are float32 and it has
            no intact float64 copy of the last one.
        """
        F = self.n_frames
        if F == 0:
            raise TrajectoryFileError(f"{self.path}: holds no frame to resume from")
        x, v = self.frame(-1)
        step = int(self.steps[-1])
        if self.precision == "float64":
            return step, x, v
        ck = checkpoint_datasets(self._f, self.n_particles, self.path)
        if ck is None:
            raise TrajectoryFileError(f"{self.path}: its frames are stored as {self.precision} and it holds no "
                                      f"float64 copy of the last one (/{CHECKPOINT}), so no run can continue "
                                      "from it exactly")  # fmt: skip
        slot = (F - 1) % 2
        with damage(self.path, f"the checkpoint of frame {F - 1}"):
            position, velocity, steps = ck
            tag = int(steps[slot])
            exact = position[slot], velocity[slot]
        stored = np.dtype(self.precision)
        if tag != step or not all(np.array_equal(e.astype(stored).astype(np.float64), r, equal_nan=True)
                                  for e, r in zip(exact, (x, v), strict=True)):  # fmt: skip
            held = f"step {tag}" if tag >= 0 else "no frame"
            raise TrajectoryFileError(f"{self.path}: inconsistent file: the float64 checkpoint (slot {slot}: "
                                      f"{held}) does not hold the last frame (step {step}), so no run can "
                                      "continue from it exactly")  # fmt: skip
        return step, *exact

    def frames(self, start: int = 0, stop: int | None = None, step: int = 1) -> Iterator[tuple]:
        """The frames start:stop:step (Python slice rules), read one at a time.

        Parameters
        ----------
        start : int, optional
            The first frame (default 0).
        stop : int, optional
            The frame to stop before; None (default): after the last.
        step : int, optional
            The stride (default 1).

        Yields
        ------
        time : float
            Simulated time of the frame (s).
        positions : (n, 3) float64
            Positions (m).
        velocities : (n, 3) float64
            Velocities (m/s).
        """
        for i in range(*slice(start, stop, step).indices(self.n_frames)):
            x, v = self.frame(i)
            yield self.times[i], x, v

    def to_trajectory(self) -> Trajectory:
        """Load every frame into a :class:`~potentia.Trajectory`.

        Returns
        -------
        Trajectory
            Every intact frame.

        Raises
        ------
        TrajectoryFileError
            If a frame cannot be read (naming it).
        """
        F = self.n_frames
        values = {}
        for name in ("position", "velocity"):
            ds = f"particles/all/{name}/value"
            try:
                values[name] = self._f[ds][:F].astype(np.float64, copy=False)
            except (OSError, RuntimeError):  # a damaged frame: name it
                for i in range(F):
                    self._read(ds, i)
                with damage(self.path, f"/{ds}"):
                    raise
        with damage(self.path):
            return Trajectory(
                times=self.times.copy(),
                steps=self.steps.copy(),
                positions=values["position"],
                velocities=values["velocity"],
                kinetic_energy=self.kinetic_energy.copy(),
                potential_energy=self.potential_energy.copy(),
            )

    def close(self) -> None:
        """Close the file (again: nothing); the context manager calls it."""
        if self._f.id.valid:
            self._f.close()

    def __enter__(self) -> TrajectoryFile:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def load(path) -> Trajectory:
    """Read a trajectory file written by ``potentia run`` into a :class:`~potentia.Trajectory`.

    For files too large for memory, use :class:`TrajectoryFile` and read frame by frame.

    Parameters
    ----------
    path : str or path-like
        The trajectory file (H5MD).

    Returns
    -------
    Trajectory
        Every intact frame of the file.

    Raises
    ------
    potentia.io.TrajectoryFileError
        A ValueError naming what is wrong: the file is missing, not HDF5, truncated beyond its
        frames, or not potentia's.
    """
    with TrajectoryFile(path) as f:
        return f.to_trajectory()


def open_for_reading(path: Path) -> h5py.File:
    """The HDF5 file at ``path``, open for reading (in SWMR mode if a writer holds it, or was killed holding it).

    A file shorter than HDF5 says (a full disk stopped its writer) is read from a padded copy
    (:func:`~potentia.io.h5md.swmr.open_truncated`). Raises TrajectoryFileError when it is missing,
    not HDF5, damaged, or truncated beyond that.
    """
    if not path.exists():
        raise TrajectoryFileError(f"{path}: no such file")
    if not h5py.is_hdf5(path):
        raise TrajectoryFileError(
            f"{path}: not an HDF5 file (a potentia trajectory is H5MD, written by 'potentia run')"
        )
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        if "truncated file" in str(exc) and (f := open_truncated(path, str(exc))) is not None:
            return f  # a full disk stopped its writer: the frames it holds whole are read
        if "already open for write" not in str(exc):
            raise TrajectoryFileError(f"{path}: cannot be read, the file is damaged or truncated ({exc})") from None
        try:  # a writer is running, or was killed: SWMR readers still see every flushed frame
            f = open_swmr_reader(path)
        except (OSError, RuntimeError) as exc:
            raise TrajectoryFileError(f"{path}: cannot be read, the file is damaged ({exc})") from None
    if f.id.get_filesize() > path.stat().st_size:  # HDF5's own end of file lies past the real one
        f.close()
        raise TrajectoryFileError(f"{path}: the file is truncated (shorter than HDF5 says it is)")
    return f


def _plain(value):
    """An attribute's value as plain Python: str for bytes, int or float for a NumPy scalar."""
    if isinstance(value, bytes):
        return value.decode()
    if isinstance(value, np.generic):
        return value.item()
    return value
