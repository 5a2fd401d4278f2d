"""The threads that potentia's compiled kernels and BLAS run on while a system steps: one policy, one module.

- **Numba's pool** (:func:`pool`) is ``numba.config.NUMBA_NUM_THREADS``: the environment variable of
  that name, else the machine's cores, fixed once Numba is imported. It is the one source of a thread
  count that does not depend on what a caller set before.
- **While stepping** (:func:`stepping`), the kernels run on the caller's Numba threads, or on one
  thread below :data:`PARALLEL_MIN_PARTICLES` particles, and BLAS on one thread. The policy is set
  when a run starts and restored when it ends; a step inside a run changes nothing more (Numba's
  count only if the integrator's threshold changed, which costs microseconds).

The results are the same bits on any number of threads: the kernels' blocks are fixed when a term is
added, not by the threads that run them.

Why BLAS runs on one thread: its idle threads spin after each call and take the cores from the
compiled kernels' threads (on 2 cores the 4,800-particle hair scene stepped 2-4x slower with both
pools active), and the banded and sparse solves of these sizes gain nothing from it. Its pools are
found (``threadpoolctl``) on the first run, not at import.
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager

import numba

from .terms._kernels import PARALLEL_MIN_PARTICLES

# Below PARALLEL_MIN_PARTICLES particles the compiled kernels run on one thread while stepping: waking a
# second thread for each kernel costs more than it saves (the 4,800-particle hair scene: 8.1 s on two
# threads, 5.4 s on one). An integrator may lower it (``Integrator.parallel_min_particles``): the strand
# solver wakes the threads once per step, not once per kernel. It is the kernels' own threshold (one constant).

_controller = None
_state = threading.local()  # Numba's thread count is per thread, and so is a run


def pool() -> int:
    """The size of Numba's thread pool in this process (``NUMBA_NUM_THREADS``; default: the cores)."""
    return numba.config.NUMBA_NUM_THREADS


def kernel_threads(n: int, least: int | None = None) -> int:
    """The threads the kernels of an ``n``-particle system step on: one below ``least``, else the caller's.

    Parameters
    ----------
    n : int
        Particles in the system.
    least : int, optional
        Fewest particles for more than one thread (default :data:`PARALLEL_MIN_PARTICLES`).
    """
    caller = getattr(_state, "caller", None)  # inside a run: the threads its caller had
    return 1 if n < (least or PARALLEL_MIN_PARTICLES) else caller or numba.get_num_threads()


def _blas():
    global _controller
    if _controller is None:
        from threadpoolctl import ThreadpoolController

        _controller = ThreadpoolController()
    return _controller


@contextmanager
def stepping(n: int, least: int | None = None) -> Iterator[None]:
    """Numba on :func:`kernel_threads` threads and BLAS on one for the duration; the caller's settings after.

    Nested in another (a step inside a run), only Numba's count is set, and only when it differs.
    """
    threads = kernel_threads(n, least)
    before = numba.get_num_threads()
    outer = getattr(_state, "caller", None)
    if threads != before:
        numba.set_num_threads(threads)
    try:
        if outer is not None:
            yield
        else:
            _state.caller = before
            try:
                with _blas().limit(limits=1, user_api="blas"):
                    yield
            finally:
                _state.caller = None
    finally:
        if numba.get_num_threads() != before:
            numba.set_num_threads(before)
