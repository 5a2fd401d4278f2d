"""Crash-safe trajectory files in H5MD, the HDF5 layout of particle simulation.

Layout (H5MD 1.1, de Buyl et al., Comput. Phys. Commun. 185 (2014) 1546)::

    /h5md                            version, creator (potentia and its version)
    /particles/all/box               dimension 3, no periodic boundary
    /particles/all/position/         step (F,), time (F,), value (F, n, 3)   [m]
    /particles/all/velocity/         step, time, value (F, n, 3)            [m/s]
    /particles/all/mass              (n,) [kg]
    /particles/all/fixed             (n,) 1 for fixed particles (potentia's own)
    /observables/kinetic_energy/     step, time, value (F,)                 [J]
    /observables/potential_energy/   step, time, value (F,)                 [J]
    /connectivity/<name>             (m, k) particle indices: springs, bends,
                                     strands (polylines), grid (cloth rows)
    /parameters/potentia             the scene as TOML text, the run settings, and
                                     geometry/ (collider shapes, for drawing)

**Crash safety.** The file is written in HDF5's single-writer/multiple-reader
(SWMR) mode: every frame is appended and flushed before the next step, and
SWMR orders metadata writes so that the file on disk is consistent at every
moment. A run killed with SIGKILL leaves a file that opens (read in SWMR
mode, which :class:`TrajectoryFile` falls back to) with every flushed frame.
Frames are counted by the ``step`` datasets, which are extended last.
"""

from __future__ import annotations

import os
import stat
import tempfile
from collections.abc import Iterator
from pathlib import Path

import h5py
import numpy as np

from ..simulator import Trajectory

H5MD_VERSION = (1, 1)
_TIMED = {
    "position": ("particles/all/position", 3),
    "velocity": ("particles/all/velocity", 3),
    "kinetic_energy": ("observables/kinetic_energy", 1),
    "potential_energy": ("observables/potential_energy", 1),
}


class TrajectoryFileError(ValueError):
    """A trajectory file that cannot be read: missing, not HDF5, truncated, or not potentia's."""


class TrajectoryWriter:
    """Appends frames to a new H5MD file, flushing each one.

    Parameters
    ----------
    path : str or Path
    masses, fixed : (n,) arrays
    parameters : dict of str, int or float
        Stored as attributes of ``/parameters/potentia`` (``scene`` is stored
        as a dataset: the scene's TOML text).
    connectivity : dict of name -> (m, k) int array
    geometry : dict of name -> float array, e.g. ``spheres`` (k, 4): centre and radius
    """

    def __init__(self, path, masses, fixed, parameters: dict, connectivity: dict | None = None,
                 geometry: dict | None = None) -> None:  # fmt: skip
        from .. import __version__

        self.path = Path(path)
        n = len(masses)
        f = h5py.File(self.path, "w", libver="latest")
        try:
            h5 = f.create_group("h5md")
            h5.attrs["version"] = np.array(H5MD_VERSION, dtype=np.int32)
            h5.create_group("creator").attrs.update({"name": "potentia", "version": __version__})
            h5.create_group("author").attrs["name"] = os.environ.get("USER", "potentia user")
            box = f.create_group("particles/all/box")
            box.attrs["dimension"] = 3
            box.attrs["boundary"] = np.array([b"none"] * 3)
            f["particles/all/mass"] = np.asarray(masses, dtype=np.float64)
            f["particles/all/fixed"] = np.asarray(fixed, dtype=np.int8)
            step = time = None
            for name, (group, width) in _TIMED.items():
                g = f.create_group(group)
                shape = (n, 3) if width == 3 else ()
                g.create_dataset(
                    "value", shape=(0, *shape), maxshape=(None, *shape), dtype=np.float64,
                    chunks=(1, *shape) if shape else (1024,),
                )  # fmt: skip
                if step is None:
                    step = g.create_dataset("step", shape=(0,), maxshape=(None,), dtype=np.int64, chunks=(1024,))
                    time = g.create_dataset("time", shape=(0,), maxshape=(None,), dtype=np.float64, chunks=(1024,))
                else:  # H5MD: elements sampled together share their step and time (hard links)
                    g["step"], g["time"] = step, time
                if name in ("position", "velocity"):
                    g["value"].attrs["unit"] = "m" if name == "position" else "m s-1"
                else:
                    g["value"].attrs["unit"] = "J"
            conn = f.create_group("connectivity")
            for cname, idx in (connectivity or {}).items():
                ds = conn.create_dataset(cname, data=np.asarray(idx, dtype=np.int64))
                ds.attrs["particles_group"] = f["particles/all"].ref
            p = f.create_group("parameters/potentia")
            shapes = p.create_group("geometry")
            for gname, arr in (geometry or {}).items():
                shapes.create_dataset(gname, data=np.asarray(arr, dtype=np.float64))
            for key, value in parameters.items():
                if key == "scene":
                    p.create_dataset("scene", data=str(value), dtype=h5py.string_dtype())
                else:
                    p.attrs[key] = value
            f.swmr_mode = True
        except BaseException:
            f.close()
            raise
        self._attach(f)
        self._frames, self._last_step = 0, None

    def _attach(self, f: h5py.File) -> None:
        """Keep the open file and the datasets every frame extends."""
        self._f = f
        self._step = f["particles/all/position/step"]
        self._time = f["particles/all/position/time"]
        self._values = [f[f"{group}/value"] for group, _ in _TIMED.values()]

    @classmethod
    def reopen(cls, path) -> TrajectoryWriter:
        """Open an existing potentia file to append more frames (for ``resume``).

        A file whose writer was killed still carries HDF5's "open for writing"
        mark and cannot be opened for appending. It is then copied, frame by
        frame, to a new file beside it, which replaces it atomically: the
        original is never modified in place, and never lost.
        """
        self = cls.__new__(cls)
        self.path = Path(path)
        try:
            f = h5py.File(self.path, "a", libver="latest")
        except OSError:
            _rewrite_cleanly(self.path)
            f = h5py.File(self.path, "a", libver="latest")
        _check_layout(f, self.path)
        f.swmr_mode = True
        self._attach(f)
        frames = _frame_count(f)
        for ds in [*self._values, self._step, self._time]:
            if ds.shape[0] > frames:  # a frame half-written when the writer died
                ds.resize(frames, axis=0)
        self._frames = frames
        self._last_step = int(self._step[frames - 1]) if frames else None
        return self

    @property
    def frames(self) -> int:
        """Frames written so far (also after closing)."""
        return self._frames

    @property
    def last_step(self) -> int | None:
        """The step of the last frame written, None before the first."""
        return self._last_step

    def append(self, step: int, time: float, x, v, kinetic: float, potential: float) -> None:
        """Append one frame and flush it to disk."""
        i = self._frames
        for ds, value in zip(self._values, (x, v, kinetic, potential), strict=True):
            ds.resize(i + 1, axis=0)
            ds[i] = value
        self._time.resize(i + 1, axis=0)
        self._time[i] = time
        self._step.resize(i + 1, axis=0)  # last: a reader counts frames by step
        self._step[i] = step
        self._f.flush()
        self._frames, self._last_step = i + 1, int(step)

    def close(self) -> None:
        """Close the file (idempotent)."""
        if self._f.id.valid:
            self._f.close()

    def __enter__(self) -> TrajectoryWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class TrajectoryFile:
    """Read access to a potentia H5MD file, frame by frame or whole.

    Frames are read on demand (:meth:`frame`, :meth:`frames`), so a file larger
    than memory can be processed. Use as a context manager, or call :meth:`close`.

    Raises
    ------
    TrajectoryFileError
        When the file is missing, is not HDF5, or lacks potentia's layout.
    """

    def __init__(self, path) -> None:
        self.path = Path(path)
        self._f = _open_for_reading(self.path)
        try:
            _check_layout(self._f, self.path)
        except BaseException:
            self._f.close()
            raise
        f = self._f
        self.masses = f["particles/all/mass"][()]
        self.fixed = f["particles/all/fixed"][()].astype(bool)
        self.n_particles = len(self.masses)
        self._read_counts()
        p = f["parameters/potentia"]
        self.parameters = {k: _plain(v) for k, v in p.attrs.items()}
        self.scene = p["scene"][()].decode() if "scene" in p else ""
        self.connectivity = {k: ds[()] for k, ds in f["connectivity"].items()}
        self.geometry = {k: ds[()] for k, ds in p["geometry"].items()} if "geometry" in p else {}

    def _read_counts(self) -> None:
        f = self._f
        self.n_frames = _frame_count(f)
        self.steps = f["particles/all/position/step"][: self.n_frames]
        self.times = f["particles/all/position/time"][: self.n_frames]
        self.kinetic_energy = f["observables/kinetic_energy/value"][: self.n_frames]
        self.potential_energy = f["observables/potential_energy/value"][: self.n_frames]

    def refresh(self) -> int:
        """Take in the frames a running writer has flushed since the file was opened; returns the frame count.

        A file that a writer holds open is read in HDF5's SWMR mode, where new
        frames appear only after this call. ``steps``, ``times`` and the
        energies are re-read when the count has grown.
        """
        f = self._f
        if f.swmr_mode:
            for group, _ in _TIMED.values():
                for part in ("step", "time", "value"):
                    f[f"{group}/{part}"].refresh()
        if _frame_count(f) != self.n_frames:
            self._read_counts()
        return self.n_frames

    def frame(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """(positions, velocities) of frame ``i``, each (n, 3); negative i counts from the end."""
        if not -self.n_frames <= i < self.n_frames:
            raise IndexError(f"frame {i} out of range: {self.path} holds {self.n_frames} frames")
        i %= self.n_frames
        return (
            self._f["particles/all/position/value"][i],
            self._f["particles/all/velocity/value"][i],
        )

    def frames(self, start: int = 0, stop: int | None = None, step: int = 1) -> Iterator[tuple]:
        """Yield (time, positions, velocities) for frames start:stop:step, one at a time."""
        for i in range(*slice(start, stop, step).indices(self.n_frames)):
            x, v = self.frame(i)
            yield self.times[i], x, v

    def to_trajectory(self) -> Trajectory:
        """Load every frame into a :class:`~potentia.Trajectory`."""
        F = self.n_frames
        return Trajectory(
            times=self.times.copy(),
            steps=self.steps.copy(),
            positions=self._f["particles/all/position/value"][:F],
            velocities=self._f["particles/all/velocity/value"][:F],
            kinetic_energy=self.kinetic_energy.copy(),
            potential_energy=self.potential_energy.copy(),
        )

    def close(self) -> None:
        if self._f.id.valid:
            self._f.close()

    def __enter__(self) -> TrajectoryFile:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def load(path) -> Trajectory:
    """Read a trajectory file written by ``potentia run`` into a :class:`~potentia.Trajectory`.

    For files too large for memory, use :class:`TrajectoryFile` and read frame by frame.
    """
    with TrajectoryFile(path) as f:
        return f.to_trajectory()


# -- helpers ---------------------------------------------------------------------------
def _open_for_reading(path: Path) -> h5py.File:
    if not path.exists():
        raise TrajectoryFileError(f"{path}: no such file")
    if not h5py.is_hdf5(path):
        raise TrajectoryFileError(
            f"{path}: not an HDF5 file (a potentia trajectory is H5MD, written by 'potentia run')"
        )
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        if "already open for write" not in str(exc):
            raise TrajectoryFileError(f"{path}: cannot be read, the file is damaged or truncated ({exc})") from None
        try:  # a writer is running, or was killed: SWMR readers still see every flushed frame
            f = h5py.File(path, "r", swmr=True, libver="latest")
        except OSError as exc:
            raise TrajectoryFileError(f"{path}: cannot be read, the file is damaged ({exc})") from None
    if f.id.get_filesize() > path.stat().st_size:  # HDF5's own end of file lies past the real one
        f.close()
        raise TrajectoryFileError(f"{path}: the file is truncated (shorter than HDF5 says it is)")
    return f


def _check_layout(f: h5py.File, path: Path) -> None:
    required = [
        "h5md",
        "particles/all/mass",
        "particles/all/fixed",
        "parameters/potentia",
        "connectivity",
        *(f"{group}/{part}" for group, _ in _TIMED.values() for part in ("step", "time", "value")),
    ]
    try:
        missing = [name for name in required if name not in f]
    except (OSError, RuntimeError, KeyError) as exc:
        raise TrajectoryFileError(f"{path}: cannot be read, the file is damaged or truncated ({exc})") from None
    if missing:
        raise TrajectoryFileError(f"{path}: not a potentia trajectory (missing {missing[0]})")
    n = f["particles/all/mass"].shape[0]
    if f["particles/all/position/value"].shape[1:] != (n, 3):
        raise TrajectoryFileError(f"{path}: inconsistent file: positions do not match {n} particles")


def _frame_count(f: h5py.File) -> int:
    return min(
        f["particles/all/position/step"].shape[0],
        *(f[f"{group}/value"].shape[0] for group, _ in _TIMED.values()),
    )


def _plain(value):
    if isinstance(value, bytes):
        return value.decode()
    if isinstance(value, np.generic):
        return value.item()
    return value


def _rewrite_cleanly(path: Path) -> None:
    """Copy a file left open by a killed writer into a fresh file that replaces it."""
    src = _open_for_reading(path)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        frames = _frame_count(src)
        with h5py.File(tmp, "w", libver="latest") as dst:
            for name in src:
                src.copy(src[name], dst, name=name)
            first = _TIMED["position"][0]
            for group, _ in _TIMED.values():
                if group != first:  # copying broke the shared step and time: link them again
                    for part in ("step", "time"):
                        del dst[f"{group}/{part}"]
                        dst[f"{group}/{part}"] = dst[f"{first}/{part}"]
                for part in ("value", "step", "time"):
                    ds = dst[f"{group}/{part}"]
                    if ds.shape[0] > frames:
                        ds.resize(frames, axis=0)
        src.close()
        os.chmod(tmp, stat.S_IMODE(path.stat().st_mode))
        os.replace(tmp, path)
    except BaseException:
        src.close()
        Path(tmp).unlink(missing_ok=True)
        raise
