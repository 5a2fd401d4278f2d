"""Crash-safe trajectory files in H5MD, the HDF5 layout of particle simulation.

Layout (H5MD 1.1, de Buyl et al., Comput. Phys. Commun. 185 (2014) 1546)::

    /h5md                            version, creator (potentia and its version)
    /particles/all/box               dimension 3; boundary "none", or "periodic" with edges (3,) [m]
    /particles/all/position/         step (F,), time (F,), value (F, n, 3)   [m]
    /particles/all/velocity/         step, time, value (F, n, 3)            [m/s]
    /particles/all/image/            periodic box only: step, time, value (F, n, 3) int64, the box
                                     lengths each particle was wrapped by (position + image · edges
                                     is the unwrapped position)
    /particles/all/mass              (n,) [kg]
    /particles/all/fixed             (n,) 1 for fixed particles (potentia's own)
    /observables/kinetic_energy/     step, time, value (F,)                 [J]
    /observables/potential_energy/   step, time, value (F,)                 [J]
    /connectivity/<name>             (m, k) particle indices: springs, bends,
                                     strands (polylines), grid (cloth rows)
    /parameters/potentia             the scene as TOML text, the run settings, and
                                     geometry/ (collider shapes, for drawing)
    /parameters/potentia/checkpoint/ float32 files only: position, velocity (2, n, 3)
                                     float64 and step (2,): the last frames' exact state

Every time-dependent element shares position's ``step`` and ``time`` (hard links;
H5MD requires them for ``image``). The units in brackets are those of a scene in
SI units, and positions, velocities and energies carry theirs as ``unit``
attributes; a scene in reduced units (``[simulation] units = "reduced"``,
:func:`scene_units`) has its numbers in units of its own, and its file stores
no ``unit`` attribute.

**Precision.** Positions and velocities are stored as float64, or as float32
(``precision="float32"``: half the size). Readers return float64 either way. A
float32 frame cannot restart a run exactly, so a float32 file also keeps the
exact float64 state of its last frame, for ``resume``: frame i writes it into
slot i % 2 of the checkpoint, before the frame counts, so that the slot of the
last counted frame is never being overwritten (:meth:`TrajectoryFile.last_state`).

**Crash safety.** The file is written in HDF5's single-writer/multiple-reader
(SWMR) mode: every frame is appended and flushed before the next step, and
SWMR orders metadata writes so that the file on disk is consistent at every
moment. A run killed with SIGKILL leaves a file that opens (read in SWMR
mode, which :class:`TrajectoryFile` falls back to) with every flushed frame.
Frames are counted by the ``step`` datasets, which are extended last; a frame's
image counts are written with its positions, before its step, so that every
counted frame has its images.
"""

from __future__ import annotations

import contextlib
import errno
import os
import resource
import stat
import tomllib
from collections.abc import Callable, Iterator
from pathlib import Path

import h5py
import numpy as np

from ..simulator import Trajectory
from .atomic import fresh_sibling
from .lock import FileBusyError, WriterLock

H5MD_VERSION = (1, 1)
#: How positions and velocities may be stored: float64 (exact), float32 (half the size).
PRECISIONS = ("float64", "float32")
#: The float64 state of the last frames of a float32 file (slot i % 2 holds frame i).
CHECKPOINT = "parameters/potentia/checkpoint"
_TIMED = {
    "position": ("particles/all/position", 3),
    "velocity": ("particles/all/velocity", 3),
    "kinetic_energy": ("observables/kinetic_energy", 1),
    "potential_energy": ("observables/potential_energy", 1),
}
#: H5MD's ``image`` element: the box lengths each particle has been wrapped by, per frame (periodic files only).
IMAGE = "particles/all/image"
#: The units a scene's numbers may be in (``[simulation] units``): SI, or reduced units of the scene's own.
UNIT_SYSTEMS = ("SI", "reduced")


class TrajectoryFileError(ValueError):
    """A trajectory file that cannot be read: missing, not HDF5, truncated, or not potentia's."""


class WriteFailedError(OSError):
    """Writing a frame failed; the message names the file, the frame and the cause."""

    def __str__(self) -> str:
        return str(self.strerror)


class DiskFullError(WriteFailedError):
    """Too little room (free disk space, or the process's file-size limit) to record the next frame.

    Raised *before* anything of that frame is written, so the file stays
    consistent and holds every frame recorded before it; ``potentia resume``
    continues it once there is room again.
    """


#: Room kept beyond a frame's own bytes, for the growth of HDF5's chunk indices and
#: metadata and for closing the file cleanly. Measured: a frame grows the file by at most its
#: own bytes plus 34 KiB (every 1024 frames four 8 KiB chunks of steps, times and energies).
METADATA_MARGIN = 64 * 1024


def room_left(folder: Path, size: int) -> tuple[int, str]:
    """Bytes a file of ``size`` bytes in ``folder`` may still grow by, and what limits it.

    The smaller of the disk's free space (``statvfs``) and the process's
    file-size limit (``RLIMIT_FSIZE``) less ``size``.
    """
    st = os.statvfs(folder)
    disk = st.f_bavail * st.f_frsize
    soft, _ = resource.getrlimit(resource.RLIMIT_FSIZE)
    if soft != resource.RLIM_INFINITY and soft - size < disk:
        return soft - size, f"the file-size limit of {soft:,} bytes"
    return disk, f"the free space on the disk of {folder}"


def require_room(path: Path, nbytes: int, size: int, purpose: str) -> None:
    """Raise DiskFullError unless the file ``path`` of ``size`` bytes can grow by ``nbytes`` and the margin."""
    room, limit = room_left(path.parent, size)
    if room < nbytes + METADATA_MARGIN:
        raise DiskFullError(
            errno.ENOSPC,
            f"{path}: no room {purpose}: it needs about {nbytes + METADATA_MARGIN:,} bytes and "
            f"{limit} leaves {max(room, 0):,}",
        )


def _frame_bytes(n: int, precision: str = "float64", images: bool = False) -> int:
    """Bytes of one frame of n particles: positions and velocities, step, time, two energies (and image counts).

    The float64 checkpoint of a float32 file is allocated with the file and so adds nothing per frame.
    """
    return 2 * n * 3 * np.dtype(precision).itemsize + 4 * 8 + (n * 3 * 8 if images else 0)


def _checkpoint_bytes(n: int) -> int:
    """Bytes of the checkpoint of a float32 file of n particles: two slots of float64 positions and velocities."""
    return 2 * 2 * n * 3 * 8 + 2 * 8


def _precision(value) -> str:
    if value not in PRECISIONS:
        raise ValueError(f"precision must be one of {', '.join(PRECISIONS)}, got {value!r}")
    return value


def scene_units(text: str) -> str:
    """The units a scene's TOML text states (``[simulation] units``): one of :data:`UNIT_SYSTEMS`.

    "SI" when the text states none, or is not a scene at all (the scene loader
    refuses an invalid value before any file is written).
    """
    try:
        simulation = tomllib.loads(text).get("simulation")
    except tomllib.TOMLDecodeError:
        return UNIT_SYSTEMS[0]
    units = simulation.get("units") if isinstance(simulation, dict) else None
    return units if units in UNIT_SYSTEMS else UNIT_SYSTEMS[0]


class TrajectoryWriter:
    """Appends frames to a new H5MD file, flushing each one.

    The file is built under a hidden temporary name beside ``path`` and
    renamed to ``path`` when its first frame is flushed (or when it is closed
    without frames), so a run killed while the file is being created leaves no
    half-made file, and ``path``'s old content (``--force``) stays whole until
    then. While it writes, the writer holds the file's :class:`~potentia.io.lock.WriterLock`.
    Before each frame it checks that there is room for it (:func:`room_left`);
    if not, it raises :class:`DiskFullError` and the file keeps every earlier frame.

    Parameters
    ----------
    path : str or Path
    masses, fixed : (n,) arrays
    parameters : dict of str, int or float
        Stored as attributes of ``/parameters/potentia`` (``scene`` is stored
        as a dataset: the scene's TOML text).
    connectivity : dict of name -> (m, k) int array
    geometry : dict of name -> float array, e.g. ``spheres`` (k, 4): centre and radius
    precision : {"float64", "float32"}, default "float64"
        How positions and velocities are stored. float32 halves their size; the
        last frame's exact float64 state is kept beside it (``CHECKPOINT``), so a
        run continued from the file (``resume``) is the same as one uninterrupted run.
    lock : WriterLock, optional
        The file's lock, if the caller took it already (:func:`acquire_lock`);
        the writer releases it on closing.
    box : None or (3,) array of float
        The edges of a periodic box (:class:`~potentia.ParticleSystem`'s ``box``):
        stored as ``/particles/all/box/edges``, and every frame then also stores
        the particles' image counts (``/particles/all/image``). None: open space.

    Raises
    ------
    TrajectoryFileError
        When another process is writing ``path``.
    DiskFullError
        When there is no room for the file's layout and a first frame.
    ValueError
        When ``precision`` is not one of :data:`PRECISIONS`.
    """

    def __init__(self, path, masses, fixed, parameters: dict, connectivity: dict | None = None,
                 geometry: dict | None = None, *, precision: str = "float64",
                 lock: WriterLock | None = None, box=None) -> None:  # fmt: skip
        self.path = Path(path)
        precision = _precision(precision)
        n = len(masses)
        self._frame_bytes = _frame_bytes(n, precision, images=box is not None)
        self._lock = lock if lock is not None else acquire_lock(self.path)
        self._tmp: Path | None = None
        self._abandoned = False
        try:
            arrays = [np.asarray(a) for a in (*(connectivity or {}).values(), *(geometry or {}).values())]
            layout_bytes = 9 * n + sum(a.size * 8 for a in arrays) + len(str(parameters.get("scene", ""))) * 4
            if precision == "float32":
                layout_bytes += _checkpoint_bytes(n)
            self._require(layout_bytes + self._frame_bytes, 0, "to create the file")
            self._tmp = fresh_sibling(self.path)
            try:
                f = h5py.File(self._tmp, "w", libver="latest")
            except BaseException:
                self._tmp.unlink(missing_ok=True)
                raise
            try:
                _write_layout(f, masses, fixed, parameters, connectivity, geometry, precision, box)
                f.swmr_mode = True
            except BaseException:
                _abandon(f)
                self._tmp.unlink(missing_ok=True)
                raise
        except BaseException:
            self._lock.release()
            raise
        self._attach(f)
        self._frames, self._last_step = 0, None

    def _attach(self, f: h5py.File) -> None:
        """Keep the open file, the datasets every frame extends, and the checkpoint's (or None)."""
        self._f = f
        self._step = f["particles/all/position/step"]
        self._time = f["particles/all/position/time"]
        self._values = [f[f"{group}/value"] for group, _ in _TIMED.values()]
        self._images = f[f"{IMAGE}/value"] if IMAGE in f else None
        self._keeps_images = self._images is not None
        self._checkpoint = _checkpoint(f, f["particles/all/mass"].shape[0], self.path)
        self._precision = str(self._values[0].dtype)

    @property
    def keeps_images(self) -> bool:
        """Whether the file stores image counts with every frame (a periodic box)."""
        return self._keeps_images

    @property
    def precision(self) -> str:
        """How positions and velocities are stored: "float64" or "float32"."""
        return self._precision

    @classmethod
    def reopen(cls, path, *, lock: WriterLock | None = None) -> TrajectoryWriter:
        """Open an existing potentia file to append more frames (for ``resume``).

        A file whose writer was killed still carries HDF5's "open for writing"
        mark and cannot be opened for appending. It is then copied, frame by
        frame, to a new file beside it, which replaces it atomically: the
        original is never modified in place, and never lost. The file is
        opened straight into SWMR mode, so that it is consistent on disk at
        every moment from then on. ``lock``: the file's lock, if the caller
        took it already (:func:`acquire_lock`); the writer releases it on closing.
        """
        self = cls.__new__(cls)
        self.path = Path(path)
        self._tmp, self._abandoned = None, False
        self._lock = lock if lock is not None else acquire_lock(self.path)
        try:
            if not os.access(self.path, os.W_OK):  # not to be replaced by a rewritten copy either
                raise PermissionError(errno.EACCES, "Permission denied", str(self.path))
            # Opening for writing already writes (the truncation of a half-written frame, HDF5's
            # marks): with no room for that, HDF5 would fail half-way, so refuse before opening.
            self._require(0, self.path.stat().st_size, "to open the file for appending")
            try:
                f = _open_swmr_writer(self.path)
            except OSError:
                _rewrite_cleanly(self.path)
                f = _open_swmr_writer(self.path)
            try:
                _check_layout(f, self.path)
                fixed_size = [name for name in _extended(f)
                              if f[name].chunks is None or f[name].maxshape[0] is not None]  # fmt: skip
                if fixed_size:
                    raise TrajectoryFileError(f"{self.path}: inconsistent file: {fixed_size[0]} cannot grow, so no "
                                              "frame can be appended (it is not as potentia writes it)")  # fmt: skip
                self._attach(f)
                frames = _frame_count(f)
                for ds in [*self._values, *([self._images] if self._keeps_images else []), self._step, self._time]:
                    if ds.shape[0] > frames:  # a frame half-written when the writer died
                        ds.resize(frames, axis=0)
            except BaseException:
                _abandon(f)
                raise
        except BaseException:
            self._lock.release()
            raise
        self._frame_bytes = _frame_bytes(f["particles/all/mass"].shape[0], self._precision, self._keeps_images)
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

    def _require(self, nbytes: int, size: int, purpose: str) -> None:
        require_room(self.path, nbytes, size, purpose)

    def _size(self) -> int:
        """The file's size: HDF5's end of file, or the bytes on disk if more."""
        return max(self._f.id.get_filesize(), os.fstat(self._f.id.get_vfd_handle()).st_size)

    def append(self, step: int, time: float, x, v, kinetic: float, potential: float, images=None) -> None:
        """Append one frame and flush it to disk.

        In a float32 file, ``x`` and ``v`` are first written whole, in float64,
        into the checkpoint slot of this frame (i % 2), then rounded to float32
        as the frame (HDF5 rounds them as it writes); the step, extended last,
        makes the frame count.

        Parameters
        ----------
        step : int
        time : float
        x, v : (n, 3) arrays
            Positions (wrapped into a periodic box) and velocities.
        kinetic, potential : float
        images : (n, 3) int array, optional
            The image counts of a periodic box (:attr:`~potentia.ParticleSystem.images`),
            written with the frame when the file keeps them (:attr:`keeps_images`),
            ignored otherwise. Default: zeros (``x`` is unwrapped already).

        Raises
        ------
        ValueError
            When ``images`` is not an (n, 3) integer array; nothing was written.
        DiskFullError
            When there is no room for the frame; nothing of it was written.
        WriteFailedError
            When writing fails all the same (a disk filled by another
            process between the check and the write); the file is then left
            as the failed write left it, and may not open.
        """
        f = self._f
        writes = list(zip(self._values, (x, v, kinetic, potential), strict=True))
        if self._images is not None:  # with the positions, before the step: a counted frame has its images
            writes.append((self._images, _image_counts(images, self._images.shape[1])))
        self._require(self._frame_bytes, self._size(), f"for frame {self._frames} (step {step})")
        i = self._frames
        try:
            if self._checkpoint is not None:  # before the frame counts; slot (i - 1) % 2 stays whole
                position, velocity, steps = self._checkpoint
                position[i % 2] = x
                velocity[i % 2] = v
                steps[i % 2] = step
            for ds, value in writes:
                ds.resize(i + 1, axis=0)
                ds[i] = value
            self._time.resize(i + 1, axis=0)
            self._time[i] = time
            self._step.resize(i + 1, axis=0)  # last: a reader counts frames by step
            self._step[i] = step
            f.flush()
        except (OSError, RuntimeError) as exc:  # h5py reports a failed flush as RuntimeError
            self._abandon()
            self._finish()
            raise WriteFailedError(
                getattr(exc, "errno", None) or errno.EIO,
                f"{self.path}: writing frame {i} (step {step}) failed ({str(exc).splitlines()[0]}); "
                f"{i} frames were flushed before it",
            ) from None
        self._frames, self._last_step = i + 1, int(step)
        if self._tmp is not None:  # the first frame is on disk: the file takes its name
            os.replace(self._tmp, self.path)
            self._tmp = None

    def _finish(self) -> None:
        """Remove a temporary file that never took its name (the writer was abandoned), and give the lock up."""
        if self._tmp is not None:
            self._tmp.unlink(missing_ok=True)
            self._tmp = None
        self._lock.release()

    def close(self) -> None:
        """Close the file and release its lock (idempotent).

        Closing writes HDF5's last metadata. Without room for it, the file is
        left as it is on disk instead (every frame flushed, in SWMR order), as a
        killed writer leaves it, which every reader and ``resume`` accept.
        """
        if self._abandoned or not self._f.id.valid:
            self._finish()
            return
        try:
            if self._tmp is not None:
                os.replace(self._tmp, self.path)
                self._tmp = None
            try:
                self._require(0, self._size(), "to close the file")
            except DiskFullError:
                self._abandon()
                return
            try:
                self._f.close()
            except (OSError, RuntimeError):
                self._abandon()
                raise
        finally:
            self._finish()

    def discard(self) -> None:
        """Close and remove a file that never got a frame (and so never took its name); else :meth:`close`."""
        if self._tmp is None:
            self.close()
            return
        self._abandon()
        self._finish()  # removes the temporary file, as the file is no longer open

    def _abandon(self) -> None:
        self._abandoned = True

        def release():
            self._values, self._step, self._time, self._checkpoint, self._images = [], None, None, None, None

        _abandon(self._f, release)

    def __enter__(self) -> TrajectoryWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def acquire_lock(path: str | os.PathLike) -> WriterLock:
    """The lock on writing the trajectory ``path``; TrajectoryFileError if another process writes it."""
    try:
        return WriterLock(Path(path))
    except FileBusyError as exc:
        raise TrajectoryFileError(str(exc)) from None


def _write_layout(f: h5py.File, masses, fixed, parameters: dict, connectivity: dict | None,
                  geometry: dict | None, precision: str = "float64", box=None) -> None:  # fmt: skip
    """Create the H5MD groups and datasets of a new file (see the module docstring)."""
    from .. import __version__

    n = len(masses)
    si = scene_units(str(parameters.get("scene", ""))) == "SI"
    h5 = f.create_group("h5md")
    h5.attrs["version"] = np.array(H5MD_VERSION, dtype=np.int32)
    h5.create_group("creator").attrs.update({"name": "potentia", "version": __version__})
    h5.create_group("author").attrs["name"] = os.environ.get("USER", "potentia user")
    group = f.create_group("particles/all/box")
    group.attrs["dimension"] = 3
    group.attrs["boundary"] = np.array([b"none" if box is None else b"periodic"] * 3)
    if box is not None:  # H5MD's fixed rectangular box: its edge lengths
        group["edges"] = np.asarray(box, dtype=np.float64)
    f["particles/all/mass"] = np.asarray(masses, dtype=np.float64)
    f["particles/all/fixed"] = np.asarray(fixed, dtype=np.int8)
    step = time = None
    for name, (group, width) in _TIMED.items():
        g = f.create_group(group)
        shape = (n, 3) if width == 3 else ()
        g.create_dataset(
            "value", shape=(0, *shape), maxshape=(None, *shape), dtype=precision if shape else np.float64,
            chunks=(1, *shape) if shape else (1024,),
        )  # fmt: skip
        if step is None:
            step = g.create_dataset("step", shape=(0,), maxshape=(None,), dtype=np.int64, chunks=(1024,))
            time = g.create_dataset("time", shape=(0,), maxshape=(None,), dtype=np.float64, chunks=(1024,))
        else:  # H5MD: elements sampled together share their step and time (hard links)
            g["step"], g["time"] = step, time
        if si:
            g["value"].attrs["unit"] = {"position": "m", "velocity": "m s-1"}.get(name, "J")
    if box is not None:  # H5MD's image element, sampled with position: its step and time are position's
        g = f.create_group(IMAGE)
        g.create_dataset("value", shape=(0, n, 3), maxshape=(None, n, 3), dtype=np.int64, chunks=(1, n, 3))
        g["step"], g["time"] = step, time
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
    if precision == "float32":
        checkpoint = f.create_group(CHECKPOINT)
        for name in ("position", "velocity"):  # fixed size, allocated (and zeroed) now: no growth per frame
            dcpl = h5py.h5p.create(h5py.h5p.DATASET_CREATE)
            dcpl.set_alloc_time(h5py.h5d.ALLOC_TIME_EARLY)
            checkpoint.create_dataset(name, shape=(2, n, 3), dtype=np.float64, dcpl=dcpl, fill_time="alloc")
        checkpoint.create_dataset("step", data=np.full(2, -1, dtype=np.int64))  # -1: no frame yet
        checkpoint.attrs["about"] = "the float64 state of frame i in slot i % 2, for an exact resume"


def _image_counts(images, n: int) -> np.ndarray:
    """``images`` as the (n, 3) int64 image counts of a frame (None: zeros); ValueError if it is not one."""
    if images is None:
        return np.zeros((n, 3), dtype=np.int64)
    arr = np.asarray(images)
    if arr.shape != (n, 3) or arr.dtype.kind not in "iu":
        raise ValueError(f"images must be an ({n}, 3) integer array (the image counts of a periodic box), "
                         f"got {arr.dtype} {arr.shape}")  # fmt: skip
    return arr.astype(np.int64, copy=False)


def _checkpoint(f: h5py.File, n: int, path: Path) -> tuple[h5py.Dataset, ...] | None:
    """The checkpoint's (position, velocity, step) datasets, None if the file has none.

    Raises TrajectoryFileError when one is missing or not as potentia writes it.
    """
    if CHECKPOINT not in f:
        return None
    with _damage(path):
        g = f[CHECKPOINT]
        expected = {"position": ("f", (2, n, 3)), "velocity": ("f", (2, n, 3)), "step": ("iu", (2,))}
        for name, (kinds, shape) in expected.items():
            ds = g.get(name) if isinstance(g, h5py.Group) else None
            if not isinstance(ds, h5py.Dataset) or ds.dtype.kind not in kinds or ds.shape != shape or (
                    kinds == "f" and ds.dtype != np.float64):  # fmt: skip
                what = f"{ds.dtype} {ds.shape}" if isinstance(ds, h5py.Dataset) else "missing"
                raise TrajectoryFileError(f"{path}: inconsistent file: /{CHECKPOINT}/{name} is {what}, not as "
                                          f"potentia writes it for {n} particles")  # fmt: skip
        return g["position"], g["velocity"], g["step"]


def _open_swmr_writer(path: Path) -> h5py.File:
    """Open an existing file for appending, directly in SWMR-write mode (no non-SWMR moment)."""
    fapl = h5py.h5p.create(h5py.h5p.FILE_ACCESS)
    fapl.set_libver_bounds(h5py.h5f.LIBVER_LATEST, h5py.h5f.LIBVER_LATEST)
    fid = h5py.h5f.open(os.fsencode(path), h5py.h5f.ACC_RDWR | h5py.h5f.ACC_SWMR_WRITE, fapl=fapl)
    return h5py.File(fid)


def _abandon(f: h5py.File, release: Callable[[], None] | None = None) -> None:
    """Close a file without letting HDF5 write to it again (after a failed write, or with no room).

    After a write error HDF5's cache is in a state it may not flush sanely (it
    crashed with SIGSEGV on closing such a file under a file-size limit). The
    file's descriptor is pointed at /dev/null first, so whatever HDF5 writes
    on closing goes nowhere and the file on disk stays as it was, as a killed
    writer leaves it. ``release`` drops the caller's dataset handles, after
    that and before the file is closed (closing a dataset writes too).
    """
    if not f.id.valid:
        return
    try:
        fd = f.id.get_vfd_handle()
        null = os.open(os.devnull, os.O_RDWR)
        try:
            os.dup2(null, fd)
        finally:
            os.close(null)
    except (OSError, RuntimeError, ValueError):
        pass
    if release is not None:
        release()
    try:
        f.close()
    except (OSError, RuntimeError):
        pass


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
            with _damage(self.path):
                _check_layout(self._f, self.path)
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
        _check_parameters(self.parameters, self.path)
        self.scene = _text(p["scene"][()], self.path) if "scene" in p else ""
        self.connectivity = {k: ds[()] for k, ds in f["connectivity"].items()}
        for name, idx in self.connectivity.items():
            if idx.ndim != 2 or idx.size and (idx.min() < -1 or idx.max() >= self.n_particles):
                raise TrajectoryFileError(f"{self.path}: inconsistent file: /connectivity/{name} does not index "
                                          f"{self.n_particles} particles")  # fmt: skip
        self.geometry = {k: ds[()] for k, ds in p["geometry"].items()} if "geometry" in p else {}
        spheres = self.geometry.get("spheres")
        if spheres is not None and (spheres.ndim != 2 or spheres.shape[1] != 4):
            raise TrajectoryFileError(f"{self.path}: inconsistent file: geometry/spheres is not (k, 4)")
        self._units: str | None = None

    @property
    def units(self) -> str:
        """The units of the file's numbers, as its scene states them: "SI", or "reduced" (see :func:`scene_units`)."""
        if self._units is None:
            self._units = scene_units(self.scene)
        return self._units

    def _read_counts(self) -> None:
        f = self._f
        self.n_frames = _frame_count(f)
        F = self.n_frames
        self.steps = f["particles/all/position/step"][:F].astype(np.int64, copy=False)
        self.times = f["particles/all/position/time"][:F].astype(np.float64, copy=False)
        self.kinetic_energy = f["observables/kinetic_energy/value"][:F].astype(np.float64, copy=False)
        self.potential_energy = f["observables/potential_energy/value"][:F].astype(np.float64, copy=False)

    def refresh(self) -> int:
        """Take in the frames a running writer has flushed since the file was opened; returns the frame count.

        A file that a writer holds open is read in HDF5's SWMR mode, where new
        frames appear only after this call. ``steps``, ``times`` and the
        energies are re-read when the count has grown.
        """
        f = self._f
        with _damage(self.path):
            if f.swmr_mode:
                for name in _extended(f):
                    f[name].refresh()
            if _frame_count(f) != self.n_frames:
                self._read_counts()
        return self.n_frames

    def _index(self, i: int) -> int:
        if not -self.n_frames <= i < self.n_frames:
            raise IndexError(f"frame {i} out of range: {self.path} holds {self.n_frames} frames")
        return i % self.n_frames

    def frame(self, i: int, unwrapped: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """(positions, velocities) of frame ``i``, each (n, 3); negative i counts from the end.

        In a periodic box the positions are wrapped into it; with ``unwrapped`` they are
        positions + images · edges instead, as if never wrapped (raises as :meth:`images` does).
        """
        i = self._index(i)
        with _damage(self.path, f"frame {i}"):
            # float64 whatever the file stores (another writer may use float32)
            x = self._f["particles/all/position/value"][i].astype(np.float64, copy=False)
            v = self._f["particles/all/velocity/value"][i].astype(np.float64, copy=False)
        if unwrapped and self.box is not None:
            x = x + self.images(i) * self.box
        return x, v

    def images(self, i: int) -> np.ndarray:
        """The image counts of frame ``i``, (n, 3) int64: the box lengths each particle has been wrapped by.

        As :attr:`~potentia.ParticleSystem.images` was when the frame was recorded;
        zeros for a file in open space (no periodic box). Negative i counts from the end.

        Raises
        ------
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
        with _damage(self.path, f"the image counts of frame {i}"):
            return self._f[f"{IMAGE}/value"][i].astype(np.int64, copy=False)

    def unwrapped(self, i: int) -> np.ndarray:
        """The positions of frame ``i`` as if never wrapped into the box, (n, 3): positions + images · edges.

        The positions themselves (:meth:`frame`) for a file in open space.

        Raises
        ------
        TrajectoryFileError
            As :meth:`images` does.
        """
        return self.frame(i, unwrapped=True)[0]

    def last_state(self) -> tuple[int, np.ndarray, np.ndarray]:
        """The step, positions and velocities of the last frame, exactly as the simulation had them.

        What ``resume`` continues from: the last frame itself in a float64 file;
        in a float32 file, its float64 copy in the checkpoint (see the module
        docstring), checked against the frame.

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
        ck = _checkpoint(self._f, self.n_particles, self.path)
        if ck is None:
            raise TrajectoryFileError(f"{self.path}: its frames are stored as {self.precision} and it holds no "
                                      f"float64 copy of the last one (/{CHECKPOINT}), so no run can continue "
                                      "from it exactly")  # fmt: skip
        slot = (F - 1) % 2
        with _damage(self.path, f"the checkpoint of frame {F - 1}"):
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
        """Yield (time, positions, velocities) for frames start:stop:step, one at a time."""
        for i in range(*slice(start, stop, step).indices(self.n_frames)):
            x, v = self.frame(i)
            yield self.times[i], x, v

    def to_trajectory(self) -> Trajectory:
        """Load every frame into a :class:`~potentia.Trajectory`."""
        F = self.n_frames
        with _damage(self.path):
            return Trajectory(
                times=self.times.copy(),
                steps=self.steps.copy(),
                positions=self._f["particles/all/position/value"][:F].astype(np.float64, copy=False),
                velocities=self._f["particles/all/velocity/value"][:F].astype(np.float64, copy=False),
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


@contextlib.contextmanager
def _damage(path: Path, what: str = "the file"):
    """Report HDF5's errors on reading a damaged file as one TrajectoryFileError."""
    try:
        yield
    except (OSError, RuntimeError, KeyError, TypeError, UnicodeDecodeError) as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise TrajectoryFileError(f"{path}: {what} cannot be read, the file is damaged ({first})") from None


#: What each dataset must be: (dtype kinds, number of dimensions, shape after the first axis; n: particles).
_SHAPES = {
    "particles/all/mass": ("f", 1, ()),
    "particles/all/fixed": ("biu", 1, ()),
    "particles/all/position/value": ("f", 3, ("n", 3)),
    "particles/all/velocity/value": ("f", 3, ("n", 3)),
    "observables/kinetic_energy/value": ("f", 1, ()),
    "observables/potential_energy/value": ("f", 1, ()),
    **{f"{group}/step": ("iu", 1, ()) for group, _ in _TIMED.values()},
    **{f"{group}/time": ("f", 1, ()) for group, _ in _TIMED.values()},
}
#: The datasets that every frame extends (step and time are shared by the groups, as hard links).
_EXTENDED = tuple(f"{group}/{part}" for group, _ in _TIMED.values() for part in ("step", "time", "value"))

#: The run settings that ``info`` and ``resume`` read, and their types.
_PARAMETERS = {"dt": float, "steps": int, "record_every": int, "seed": int, "integrator": str, "scene_dir": str,
               "scene_name": str, "scene_label": str, "potentia_version": str, "precision": str}  # fmt: skip


def _extended(f: h5py.File) -> tuple[str, ...]:
    """The datasets that every frame of ``f`` extends: :data:`_EXTENDED`, and the image counts if it has them."""
    return (*_EXTENDED, *(f"{IMAGE}/{part}" for part in ("step", "time", "value"))) if IMAGE in f else _EXTENDED


def _check_layout(f: h5py.File, path: Path) -> None:
    required = ["h5md", "parameters/potentia", "connectivity", *_SHAPES]
    with _damage(path):
        missing = [name for name in required if name not in f]
        if missing:
            raise TrajectoryFileError(f"{path}: not a potentia trajectory (missing {missing[0]})")
        mass = f["particles/all/mass"]
        n = mass.shape[0] if isinstance(mass, h5py.Dataset) and mass.ndim == 1 else 0
        for name, (kinds, ndim, rest) in _SHAPES.items():
            ds = f[name]
            shape = tuple(n if r == "n" else r for r in rest)
            dataset = isinstance(ds, h5py.Dataset)
            if not dataset or ds.dtype.kind not in kinds or ds.ndim != ndim or ds.shape[1:] != shape:
                what = f"{ds.dtype} {ds.shape}" if dataset else "a group"
                raise TrajectoryFileError(f"{path}: inconsistent file: {name} is {what}, not as potentia writes it"
                                          f"{f' for {n} particles' if 'n' in rest else ''}")  # fmt: skip
        stored = {name: f[f"particles/all/{name}/value"].dtype for name in ("position", "velocity")}
        if not set(stored.values()) <= {np.dtype(p) for p in PRECISIONS} or len(set(stored.values())) != 1:
            raise TrajectoryFileError(f"{path}: inconsistent file: positions are {stored['position']} and "
                                      f"velocities {stored['velocity']}; potentia writes both as float64 or "
                                      "both as float32")  # fmt: skip
        if f["particles/all/fixed"].shape != (n,):
            raise TrajectoryFileError(f"{path}: inconsistent file: particles/all/fixed does not match {n} particles")
        if IMAGE in f:
            _check_images(f, n, path)
        for name in ("connectivity", "parameters/potentia"):
            if not isinstance(f[name], h5py.Group):
                raise TrajectoryFileError(f"{path}: inconsistent file: {name} is not a group")
        for name, ds in f["connectivity"].items():
            if not isinstance(ds, h5py.Dataset) or ds.dtype.kind not in "iu":
                raise TrajectoryFileError(f"{path}: inconsistent file: /connectivity/{name} is not an index array")


def _check_images(f: h5py.File, n: int, path: Path) -> None:
    """The image element: an (F, n, 3) integer value, with position's step and time (hard links, as H5MD requires)."""
    g = f[IMAGE]
    value = g.get("value") if isinstance(g, h5py.Group) else None
    if not (isinstance(value, h5py.Dataset) and value.dtype.kind in "iu" and value.ndim == 3
            and value.shape[1:] == (n, 3)):  # fmt: skip
        what = f"{value.dtype} {value.shape}" if isinstance(value, h5py.Dataset) else "missing"
        raise TrajectoryFileError(f"{path}: inconsistent file: /{IMAGE}/value is {what}, not the (frames, {n}, 3) "
                                  f"integer image counts potentia writes for {n} particles")  # fmt: skip
    for part in ("step", "time"):
        if not (isinstance(g.get(part), h5py.Dataset) and g[part] == f[f"particles/all/position/{part}"]):
            raise TrajectoryFileError(f"{path}: inconsistent file: /{IMAGE}/{part} is not position's {part} "
                                      "(H5MD links them: a frame's image counts go with its positions)")  # fmt: skip


def _check_parameters(parameters: dict, path: Path) -> None:
    for key, kind in _PARAMETERS.items():
        value = parameters.get(key)
        if value is None:
            continue
        ok = isinstance(value, str) if kind is str else (
            isinstance(value, int | float) and not isinstance(value, bool) and np.isfinite(value)
            and (kind is float or float(value).is_integer()))  # fmt: skip
        if not ok:
            raise TrajectoryFileError(f"{path}: inconsistent file: the run setting {key} = {value!r} is not "
                                      f"a {'string' if kind is str else 'finite number'}")  # fmt: skip
        parameters[key] = kind(value) if kind is not str else value


def _text(value, path: Path) -> str:
    if isinstance(value, bytes):
        try:
            return value.decode()
        except UnicodeDecodeError:
            raise TrajectoryFileError(f"{path}: inconsistent file: the stored scene is not UTF-8 text") from None
    if isinstance(value, str):
        return value
    raise TrajectoryFileError(f"{path}: inconsistent file: the stored scene is not text")


def _frame_count(f: h5py.File) -> int:
    """Frames that every timed dataset holds (a writer extends them one after the other)."""
    return min(f[name].shape[0] for name in _extended(f))


def _plain(value):
    if isinstance(value, bytes):
        return value.decode()
    if isinstance(value, np.generic):
        return value.item()
    return value


def _rewrite_cleanly(path: Path) -> None:
    """Copy a file left open by a killed writer into a fresh file that replaces it.

    The copy needs room for the whole file; without it, :class:`DiskFullError`
    is raised before anything is written, and the original is untouched.
    """
    src = _open_for_reading(path)
    try:
        _check_layout(src, path)
        require_room(path, path.stat().st_size, 0, "to repair the file of a killed run")
        tmp = fresh_sibling(path)
    except BaseException:
        src.close()
        raise
    dst = None
    try:
        frames = _frame_count(src)
        dst = h5py.File(tmp, "w", libver="latest")
        for name in src:
            src.copy(src[name], dst, name=name)
        first = _TIMED["position"][0]
        for group in [group for group, _ in _TIMED.values()] + ([IMAGE] if IMAGE in dst else []):
            if group != first:  # copying broke the shared step and time: link them again
                for part in ("step", "time"):
                    del dst[f"{group}/{part}"]
                    dst[f"{group}/{part}"] = dst[f"{first}/{part}"]
        for name in _extended(dst):
            if dst[name].shape[0] > frames:
                dst[name].resize(frames, axis=0)
        dst.close()
        src.close()
        os.chmod(tmp, stat.S_IMODE(path.stat().st_mode))
        os.replace(tmp, path)
    except BaseException:
        if dst is not None:
            _abandon(dst)
        src.close()
        Path(tmp).unlink(missing_ok=True)
        raise
