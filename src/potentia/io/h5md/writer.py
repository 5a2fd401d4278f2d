"""Writing trajectory files: :class:`TrajectoryWriter` (a new file, or one reopened to append to) and its layout.

A writer holds the file's :class:`~potentia.io.lock.WriterLock` (:func:`acquire_lock`) while it writes,
checks the room for every frame before writing it (:mod:`~potentia.io.h5md.room`), and writes the
layout of the package docstring (:func:`write_layout`).
"""

from __future__ import annotations

import errno
import os
from pathlib import Path

import h5py
import numpy as np

from ..atomic import fresh_sibling
from ..lock import FileBusyError, WriterLock
from .layout import (
    CHECKPOINT,
    H5MD_VERSION,
    IMAGE,
    PRECISIONS,
    TIMED,
    TrajectoryFileError,
    abandon,
    check_layout,
    checkpoint_datasets,
    extended,
    frame_count,
    rewrite_cleanly,
)
from .reader import open_for_reading
from .room import DiskFullError, WriteFailedError, checkpoint_bytes, frame_bytes, require_room
from .swmr import intact_frames

#: The name /h5md/author carries unless the writer is given one (H5MD requires the attribute; no
#: user name is written into a file unless its user asks for it: ``potentia run --author NAME``).
ANONYMOUS = "anonymous"


def _precision(value) -> str:
    if value not in PRECISIONS:
        raise ValueError(f"precision must be one of {', '.join(PRECISIONS)}, got {value!r}")
    return value


def author_name(value) -> str:
    """The name for /h5md/author: ``value``, or :data:`ANONYMOUS` for None; ValueError for an empty or non-text one."""
    if value is None:
        return ANONYMOUS
    if not isinstance(value, str) or not value.strip() or not value.isprintable():
        raise ValueError(f"author must be a name (printable, non-empty text), got {value!r}")
    return value


class TrajectoryWriter:
    """Appends frames to a new H5MD file, flushing each one.

    The file is built under a hidden temporary name beside ``path`` and
    renamed to ``path`` when its first frame is flushed (or when it is closed
    without frames), so a run killed while the file is being created leaves no
    half-made file, and ``path``'s old content (``--force``) stays whole until
    then. While it writes, the writer holds the file's :class:`~potentia.io.lock.WriterLock`.
    Before each frame it checks that there is room for it (:func:`~potentia.io.h5md.room.room_left`);
    if not, it raises :class:`DiskFullError` and the file keeps every earlier frame.

    Parameters
    ----------
    path : str or Path
        The file to write (created beside under a hidden name, then renamed).
    masses : (n,) array of float
        m_i (kg).
    fixed : (n,) array of bool
        The fixed (and driven) particles.
    parameters : dict of str, int or float
        Stored as attributes of ``/parameters/potentia`` (``scene`` is stored
        as a dataset: the scene's TOML text).
    connectivity : dict of name -> (m, k) int array, optional
        The elements of each term (``/connectivity/NAME``), for viewers and exports.
    geometry : dict of name -> float array, optional
        Geometry drawn beside the particles, e.g. ``spheres`` (k, 4): centre and radius, and
        ``sphere_motions`` (m, 11): the keyframes of the moving ones (:mod:`potentia.io.geometry`)
    precision : {"float64", "float32"}, default "float64"
        How positions and velocities are stored. float32 halves their size; the
        last frame's exact float64 state is kept beside it (``CHECKPOINT``), so a
        run continued from the file (``resume``) is the same as one uninterrupted run.
    lock : WriterLock, optional
        The file's lock, if the caller took it already (:func:`acquire_lock`);
        the writer releases it on closing.
    box : None or (3,) array of float, optional
        The edges (m) of a periodic box (:class:`~potentia.ParticleSystem`'s ``box``):
        stored as ``/particles/all/box/edges``, and every frame then also stores
        the particles' image counts (``/particles/all/image``). None: open space.
    si_units : bool, default True
        Whether the numbers are in SI units: positions, velocities and energies then carry H5MD
        ``unit`` attributes (m, m s-1, J). False for numbers in units of their own (a scene in
        reduced units), which carry none.
    author : str, optional
        The name in ``/h5md/author``, which H5MD requires; default :data:`ANONYMOUS`. No user
        name is written unless it is given here.

    Raises
    ------
    TrajectoryFileError
        When another process is writing ``path``.
    DiskFullError
        When there is no room for the file's layout and a first frame.
    ValueError
        When ``precision`` is not one of :data:`PRECISIONS`, or ``author`` is not a name.
    """

    def __init__(self, path, masses, fixed, parameters: dict, connectivity: dict | None = None,
                 geometry: dict | None = None, *, precision: str = "float64",
                 lock: WriterLock | None = None, box=None, si_units: bool = True,
                 author: str | None = None) -> None:  # fmt: skip
        self.path = Path(path)
        precision = _precision(precision)
        author = author_name(author)
        n = len(masses)
        self._frame_bytes = frame_bytes(n, precision, images=box is not None)
        self._lock = lock if lock is not None else acquire_lock(self.path)
        self._tmp: Path | None = None
        self._abandoned = False
        try:
            arrays = [np.asarray(a) for a in (*(connectivity or {}).values(), *(geometry or {}).values())]
            layout_bytes = 9 * n + sum(a.size * 8 for a in arrays) + len(str(parameters.get("scene", ""))) * 4
            if precision == "float32":
                layout_bytes += checkpoint_bytes(n)
            self._require(layout_bytes + self._frame_bytes, 0, "to create the file")
            self._tmp = fresh_sibling(self.path)
            try:
                f = h5py.File(self._tmp, "w", libver="latest")
            except BaseException:
                self._tmp.unlink(missing_ok=True)
                raise
            try:
                write_layout(f, masses, fixed, parameters, connectivity, geometry, precision, box,
                             si_units=si_units, author=author)  # fmt: skip
                f.swmr_mode = True
            except BaseException:
                abandon(f)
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
        self._values = [f[f"{group}/value"] for group, _ in TIMED.values()]
        self._images = f[f"{IMAGE}/value"] if IMAGE in f else None
        self._keeps_images = self._images is not None
        self._checkpoint = checkpoint_datasets(f, f["particles/all/mass"].shape[0], self.path)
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
        every moment from then on.

        Parameters
        ----------
        path : str or Path
            The trajectory file.
        lock : WriterLock, optional
            The file's lock, if the caller took it already (:func:`acquire_lock`); the writer
            releases it on closing.

        Returns
        -------
        TrajectoryWriter
            A writer that appends after the file's last intact frame.

        Raises
        ------
        PermissionError
            If the file cannot be written.
        TrajectoryFileError
            If another process is writing it, or it is not a potentia file that can be appended to.
        DiskFullError
            If there is no room to open it for appending.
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
            except OSError:  # a killed writer's file: copied, up to its last intact frame
                src = open_for_reading(self.path)
                try:
                    frames, _ = intact_frames(src, frame_count(src)) if src.swmr_mode else (None, None)
                except BaseException:
                    src.close()
                    raise
                rewrite_cleanly(src, self.path, frames)
                f = _open_swmr_writer(self.path)
            try:
                check_layout(f, self.path)
                fixed_size = [name for name in extended(f)
                              if f[name].chunks is None or f[name].maxshape[0] is not None]  # fmt: skip
                if fixed_size:
                    raise TrajectoryFileError(f"{self.path}: inconsistent file: {fixed_size[0]} cannot grow, so no "
                                              "frame can be appended (it is not as potentia writes it)")  # fmt: skip
                self._attach(f)
                frames = frame_count(f)
                for ds in [*self._values, *([self._images] if self._keeps_images else []), self._step, self._time]:
                    if ds.shape[0] > frames:  # a frame half-written when the writer died
                        ds.resize(frames, axis=0)
            except BaseException:
                abandon(f)
                raise
        except BaseException:
            self._lock.release()
            raise
        self._frame_bytes = frame_bytes(f["particles/all/mass"].shape[0], self._precision, self._keeps_images)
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
            The step count of the frame.
        time : float
            Simulated time of the frame (s).
        x : (n, 3) array of float
            Positions (m), wrapped into a periodic box.
        v : (n, 3) array of float
            Velocities (m/s).
        kinetic, potential : float
            T and U of the frame (J).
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

        abandon(self._f, release)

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


def write_layout(f: h5py.File, masses, fixed, parameters: dict, connectivity: dict | None,
                 geometry: dict | None, precision: str = "float64", box=None, *, si_units: bool = True,
                 author: str = ANONYMOUS) -> None:  # fmt: skip
    """Create the H5MD groups and datasets of a new file (see the package docstring)."""
    from ... import __version__

    n = len(masses)
    h5 = f.create_group("h5md")
    h5.attrs["version"] = np.array(H5MD_VERSION, dtype=np.int32)
    h5.create_group("creator").attrs.update({"name": "potentia", "version": __version__})
    h5.create_group("author").attrs["name"] = author
    group = f.create_group("particles/all/box")
    group.attrs["dimension"] = 3
    group.attrs["boundary"] = np.array([b"none" if box is None else b"periodic"] * 3)
    if box is not None:  # H5MD's fixed rectangular box: its edge lengths
        group["edges"] = np.asarray(box, dtype=np.float64)
    f["particles/all/mass"] = np.asarray(masses, dtype=np.float64)
    f["particles/all/fixed"] = np.asarray(fixed, dtype=np.int8)
    step = time = None
    for name, (group, width) in TIMED.items():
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
        if si_units:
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


def _open_swmr_writer(path: Path) -> h5py.File:
    """Open an existing file for appending, directly in SWMR-write mode (no non-SWMR moment)."""
    fapl = h5py.h5p.create(h5py.h5p.FILE_ACCESS)
    fapl.set_libver_bounds(h5py.h5f.LIBVER_LATEST, h5py.h5f.LIBVER_LATEST)
    fid = h5py.h5f.open(os.fsencode(path), h5py.h5f.ACC_RDWR | h5py.h5f.ACC_SWMR_WRITE, fapl=fapl)
    return h5py.File(fid)
