"""One writer per trajectory file: an advisory lock beside it.

A trajectory is written in HDF5's SWMR mode, which lets readers in while it is
written, and HDF5 gives up its own file lock once SWMR is on. So HDF5 alone
does not stop a second ``potentia run --force`` or ``potentia resume`` from
opening the same file and destroying the first run's work. Every writer
therefore holds an exclusive ``flock`` on ``.NAME.h5.lock`` beside the file
for as long as it writes. The kernel releases the lock when the process ends,
however it ends, so a killed run never leaves a stale lock; the lock file holds
the writer's process id, for the message a second writer sees, and is removed
when the writer closes.

Readers (``info``, ``view``, ``export``) take no lock.

``flock`` is POSIX's: where Python has no :mod:`fcntl` (Windows), ``import potentia`` and every
reader still work, and taking a lock raises :class:`LockUnavailableError`, in one line.
"""

from __future__ import annotations

import errno
import os
from pathlib import Path

try:
    import fcntl
except ImportError:  # not POSIX
    fcntl = None


class FileBusyError(ValueError):
    """Another process is writing the file; the message names it and its process id."""


class LockUnavailableError(OSError):
    """This platform has no POSIX file locks (Python's :mod:`fcntl`), so no trajectory can be written safely."""


#: Close the descriptor in a child after exec (POSIX; Python makes descriptors non-inheritable anyway).
_CLOEXEC = getattr(os, "O_CLOEXEC", 0)


def lock_path(path: Path) -> Path:
    """The lock file of the trajectory ``path``: ``.NAME.lock`` in the same folder."""
    return path.with_name(f".{path.name}.lock")


class WriterLock:
    """An exclusive lock on writing ``path``, held until :meth:`release` (or the process's end).

    Raises
    ------
    FileBusyError
        When another process holds it.
    LockUnavailableError
        Where Python has no :mod:`fcntl` (not POSIX: Windows).
    OSError
        When the lock file cannot be created (a read-only folder, say).
    """

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        self._lock = lock_path(self.path)
        if fcntl is None:
            raise LockUnavailableError(errno.ENOTSUP, "writing a trajectory needs POSIX file locks (Python's fcntl "
                                       "module), which this platform does not have", str(self.path))  # fmt: skip
        while True:
            fd = os.open(self._lock, os.O_RDWR | os.O_CREAT | _CLOEXEC, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
                os.close(fd)
                raise FileBusyError(
                    f"{self.path}: another process (pid {holder}) is writing this trajectory; wait for it to "
                    "finish, or write elsewhere (another --out)"
                ) from None
            # The previous holder removes the lock file when it is done. If it did so between our
            # open and our flock, we hold a lock on a removed file: start again on the current one.
            try:
                current = os.stat(self._lock)
            except FileNotFoundError:
                current = None
            mine = os.fstat(fd)
            if current is not None and (current.st_dev, current.st_ino) == (mine.st_dev, mine.st_ino):
                break
            os.close(fd)
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self._fd: int | None = fd

    @property
    def held(self) -> bool:
        return self._fd is not None

    def release(self) -> None:
        """Give the lock up and remove the lock file (idempotent)."""
        if self._fd is None:
            return
        try:
            self._lock.unlink(missing_ok=True)  # before unlocking: a waiting writer then re-opens a fresh file
        finally:
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> WriterLock:
        return self

    def __exit__(self, *exc) -> None:
        self.release()
