"""Room on disk for a trajectory file: how much it may still grow, and the error when it may not.

A writer checks before each frame that the file can take it (:func:`require_room`): the smaller of
the disk's free space and the process's file-size limit (``RLIMIT_FSIZE``, where the platform has
one) must hold the frame's bytes (:func:`frame_bytes`) and :data:`METADATA_MARGIN`. Without that
room it raises :class:`DiskFullError` before writing anything of the frame.
"""

from __future__ import annotations

import errno
import shutil
from pathlib import Path

import numpy as np

try:
    import resource  # POSIX only; without it there is no file-size limit to respect
except ImportError:  # pragma: no cover - Windows
    resource = None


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

    The smaller of the disk's free space (``statvfs``: the bytes free to an unprivileged user) and
    the process's file-size limit (``RLIMIT_FSIZE``, on a platform that has one) less ``size``.
    """
    disk = shutil.disk_usage(folder).free  # statvfs's f_bavail · f_frsize on POSIX
    if resource is not None:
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


def frame_bytes(n: int, precision: str = "float64", images: bool = False) -> int:
    """Bytes of one frame of n particles: positions and velocities, step, time, two energies (and image counts).

    The float64 checkpoint of a float32 file is allocated with the file and so adds nothing per frame.
    """
    return 2 * n * 3 * np.dtype(precision).itemsize + 4 * 8 + (n * 3 * 8 if images else 0)


def checkpoint_bytes(n: int) -> int:
    """Bytes of the checkpoint of a float32 file of n particles: two slots of float64 positions and velocities."""
    return 2 * 2 * n * 3 * 8 + 2 * 8
