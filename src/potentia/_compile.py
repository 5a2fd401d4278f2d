"""Compilation of potentia's kernels: noticing it, timing it, and keeping the on-disk cache consistent.

The kernels are compiled by Numba on their first call and saved to its cache (``__pycache__`` beside
each module); later runs load them from there. Only a real compilation fires Numba's
``"numba:compile"`` event (a load from the cache does not: ``Dispatcher.compile`` tries the cache
first and triggers the event only on a miss), so :class:`CompileWatch` measures exactly the time
spent compiling, and can say so to the user the first time it happens in a process.

:func:`serialise_cache_access` makes concurrent processes that compile the same functions safe:
Numba's cache index is read, changed and written back without a lock, so two processes saving
different signatures of one function at once may both pick the same data file, and one index then
names the other's machine code (numba/numba#10128). Test workers, a warm-up over two processes and
the runs of a sweep do exactly that on a fresh install.
"""

from __future__ import annotations

import contextlib
import functools
import os
import threading
import time

from numba.core import caching, event

__all__ = ["CompileWatch", "compile_seconds", "serialise_cache_access", "watch_compilation"]

#: The line printed when a run first compiles.
NOTICE = "compiling potentia's kernels (once; later runs load them from the cache)"


class CompileWatch(event.Listener):
    """Listens to Numba's compile events: the seconds spent compiling, and a one-line notice.

    Parameters
    ----------
    notice : file or None
        Where to write :data:`NOTICE` when the first compilation starts (None: say nothing).

    Attributes
    ----------
    seconds : float
        Wall time spent in outermost compilations since the watch started (nested ones, the
        callees a kernel compiles, are inside it and not counted twice).
    compilations : int
        Outermost compilations seen.

    Examples
    --------
    >>> with CompileWatch() as watch:
    ...     pass
    >>> watch.seconds, watch.compilations
    (0.0, 0)
    """

    def __init__(self, notice=None) -> None:
        self.notice = notice
        self.seconds = 0.0
        self.compilations = 0
        self._depth: dict[int, int] = {}
        self._since: dict[int, float] = {}
        self._lock = threading.Lock()
        self._said = False

    def on_start(self, event) -> None:
        me = threading.get_ident()
        with self._lock:
            depth = self._depth.get(me, 0)
            self._depth[me] = depth + 1
            if depth:
                return
            self._since[me] = time.perf_counter()
            say, self._said = self.notice is not None and not self._said, True
        if say:
            print(NOTICE, file=self.notice, flush=True)

    def on_end(self, event) -> None:
        me = threading.get_ident()
        with self._lock:
            self._depth[me] -= 1
            if self._depth[me]:
                return
            self.seconds += time.perf_counter() - self._since.pop(me)
            self.compilations += 1

    def __enter__(self) -> CompileWatch:
        event.register("numba:compile", self)
        return self

    def __exit__(self, *exc) -> None:
        event.unregister("numba:compile", self)


_held = threading.local()  # the cache folders this thread holds the lock of (a load may import, and load again)


@contextlib.contextmanager
def _locked(directory: str):
    """An exclusive lock on ``directory``'s cache files, across processes (none where flock is missing)."""
    held = _held.__dict__.setdefault("folders", set())
    try:
        import fcntl
    except ImportError:  # not POSIX: Numba's own behaviour
        fcntl = None
    if fcntl is None or directory in held:
        yield
        return
    try:
        fd = os.open(os.path.join(directory, ".potentia-cache.lock"), os.O_RDWR | os.O_CREAT, 0o666)
    except OSError:  # a read-only cache folder: Numba falls back on its own
        yield
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        held.add(directory)
        yield
    finally:
        held.discard(directory)
        os.close(fd)  # releases the lock


def _serialised(method):
    @functools.wraps(method)
    def wrapper(self, *args, **kwargs):
        with _locked(self._cache_path):
            return method(self, *args, **kwargs)

    wrapper._potentia_serialised = True
    return wrapper


def serialise_cache_access() -> None:
    """Make every read and write of Numba's cache index and data files in this process take a file lock.

    Idempotent. Processes that all call it never interleave one cache folder's index read, change
    and write; a process that does not call it behaves as Numba does.
    """
    cls = getattr(caching, "IndexDataCacheFile", None)
    if cls is None:  # another Numba layout: leave it as it is
        return
    for name in ("save", "load", "flush"):
        method = getattr(cls, name, None)
        if method is not None and not getattr(method, "_potentia_serialised", False):
            setattr(cls, name, _serialised(method))


_WATCH: CompileWatch | None = None


def watch_compilation(notice=None) -> CompileWatch:
    """Watch this process's compilations from now on, and serialise its access to Numba's cache.

    The command line calls it once, before a command runs. Idempotent: a later call only changes where
    the notice goes.

    Parameters
    ----------
    notice : file or None
        Where to write :data:`NOTICE` when the first compilation starts (the command line passes
        standard error when it is a terminal).
    """
    global _WATCH
    serialise_cache_access()
    if _WATCH is None:
        _WATCH = CompileWatch(notice).__enter__()
    _WATCH.notice = notice
    return _WATCH


def compile_seconds() -> float:
    """Seconds this process has spent compiling since :func:`watch_compilation` (0 before it)."""
    return 0.0 if _WATCH is None else _WATCH.seconds
