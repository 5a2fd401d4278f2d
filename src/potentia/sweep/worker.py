"""Preloaded into the workers of the LocalCluster a sweep starts (``LocalCluster(preload=[...])``).

Ctrl-C on a terminal signals every process of the foreground group, the cluster's workers included, which
would each die with a traceback. The workers ignore SIGINT instead, so that only the sweep's own process
sees it: it asks the members to stop at a frame and then closes the cluster, which ends the workers.
"""

from __future__ import annotations

import signal


def dask_setup(worker) -> None:
    """Dask's preload hook, run in the worker process's main thread as it starts."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
