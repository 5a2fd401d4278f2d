"""What the machine gives a second thread at a given moment: a probe of perfectly parallel arithmetic.

These shared two-core machines do not always give two threads twice the throughput of one. In
some periods a lone thread runs about 1.3x faster than each of two (a vectorised loop on one
thread takes 8.5 ms where it takes 11 ms in other periods, while on two threads it takes 5.7 to
6 ms throughout), so that even work with nothing to share scales only about 1.5x then. A
benchmark that reports its own 2-thread speedup takes this probe's speedup beside it, at the
same moments, so that the code's scaling can be told from the machine's.

The probe is two equal work items with nothing in common: each multiplies and adds (FMA) over
its own 8 KiB array, which stays in the first-level cache, with no branch and no memory traffic.
On one thread the two items run one after the other, on two threads one on each. The ratio of
the two times is the most that vectorised code, which keeps the core's arithmetic units busy,
can gain from the second thread at that moment. A second probe, two chains of square roots that
each wait for the last, tells what code that mostly waits (branchy scalar code) can gain: in the
periods when the FMA loops scale about 1.5x, the chains still scale about 2x, as they would if
the two virtual cores then shared one physical core's units.

    .venv/bin/python benchmarks/machine.py            # ten probes, JSON on stdout
"""

from __future__ import annotations

import json
import math
import time

import numba
import numpy as np
from numba import njit, prange

#: Elements of each work item's array (8 KiB of float64: first-level cache).
ITEM_SIZE = 1024
#: Passes over the array per item: about 10 ms on one thread for both items.
PASSES = 80_000
#: A probe speedup at or above this says the machine gave two whole cores at that moment.
TWO_CORES = 1.8


@njit(cache=True, parallel=True, fastmath=True)
def _items(a, passes, out):
    """out[t] = Σ_i b_i after ``passes`` passes of b_i ← 0.999999 b_i + 1e-7 over a copy b of a, for t = 0, 1.

    Each pass is ``ITEM_SIZE`` independent FMAs (vectorised across the SIMD lanes): the loop is
    bound by the FMA units' throughput, not by latency or memory.
    """
    for t in prange(2):
        b = a.copy()
        for _ in range(passes):
            for i in range(b.shape[0]):
                b[i] = b[i] * 0.999999 + 1e-7
        out[t] = b.sum()


@njit(cache=True, parallel=True)
def _chains(a, steps, out):
    """out[t] = y after ``steps`` steps of the chain y ← √(y + a_(i mod ITEM_SIZE)) from y = 1, for t = 0, 1.

    Each step waits for the last (a square root's latency): the loop leaves the core's units
    mostly idle, as branchy scalar code does, and a second thread on a shared core still has
    room to run.
    """
    for t in prange(2):
        y = 1.0
        for i in range(steps):
            y = math.sqrt(y + a[i % a.shape[0]])
        out[t] = y


#: Steps of each latency chain: about 10 ms on one thread for both.
CHAIN_STEPS = 800_000

_A = np.linspace(0.0, 1.0, ITEM_SIZE)
_OUT = np.empty(2)


def seconds(threads: int, scale: float = 1.0, latency: bool = False) -> float:
    """Wall time (s) of the probe's two items on ``threads`` Numba threads (1 or 2).

    ``latency``: the two latency chains (:func:`_chains`) instead of the FMA loops; ``scale``
    multiplies the work.
    """
    numba.set_num_threads(threads)
    t = time.perf_counter()
    if latency:
        _chains(_A, int(scale * CHAIN_STEPS), _OUT)
    else:
        _items(_A, int(scale * PASSES), _OUT)
    return time.perf_counter() - t


def speedup(scale: float = 1.0, latency: bool = False) -> float:
    """The probe's time on 1 thread over its time on 2, taken back to back: the machine's 2-thread speedup now.

    The FMA loops by default (what vectorised code can gain), the latency chains with
    ``latency`` (what code that waits on each result can gain). The caller's Numba thread
    count is restored.
    """
    threads = numba.get_num_threads()
    try:
        one = seconds(1, scale, latency)
        two = seconds(2, scale, latency)
    finally:
        numba.set_num_threads(threads)
    return one / two


def warm() -> None:
    """Compile the probes (or load them from Numba's cache) and run each once on each thread count."""
    if numba.config.NUMBA_NUM_THREADS >= 2:
        speedup(scale=1e-3)
        speedup(scale=1e-3, latency=True)


def main() -> int:
    warm()
    if numba.config.NUMBA_NUM_THREADS < 2:
        print(json.dumps({"error": "one thread only"}))
        return 0
    fma, chains = [], []
    for _ in range(10):
        fma.append(speedup())
        chains.append(speedup(latency=True))
    print(json.dumps({"fma_speedups_2_threads": [round(r, 3) for r in fma], "fma_median": float(np.median(fma)),
                      "latency_speedups_2_threads": [round(r, 3) for r in chains],
                      "latency_median": float(np.median(chains))}))  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
