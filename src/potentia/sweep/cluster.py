"""Where a sweep runs: a Dask client of the user's, a cluster at an address, or a LocalCluster started for it."""

from __future__ import annotations

import contextlib
import importlib.util
import logging
import os
import urllib.request
from collections.abc import Iterator

from .members import SweepError

#: Seconds to wait for a scheduler given by address before giving up.
CONNECT_TIMEOUT = 10.0
#: Seconds to wait for the dashboard's page, to tell a dashboard from the page that asks for bokeh.
DASHBOARD_TIMEOUT = 1.0
#: The packages of the optional extra ``potentia[sweep]``.
EXTRA = ("distributed", "pandas", "pyarrow")


def require(packages: tuple[str, ...] = EXTRA) -> None:
    """Refuse, in one line, when a package of ``potentia[sweep]`` is not installed."""
    missing = [p for p in packages if importlib.util.find_spec(p) is None]
    if missing:
        raise SweepError(f"sweeps need the optional extra potentia[sweep] (distributed, pandas, pyarrow; "
                         f"{', '.join(missing)} missing): pip install 'potentia[sweep]'")  # fmt: skip


def check(client=None, scheduler: str | None = None, workers: int | None = None) -> None:
    """Refuse more than one of a client, a scheduler and a worker count, and a worker count < 1."""
    if client is not None and (scheduler is not None or workers is not None):
        raise SweepError("give a client, a scheduler address or a number of workers, not more than one")
    if scheduler is not None and workers is not None:
        raise SweepError("give either --workers (a local cluster) or --scheduler (an existing one), not both")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise SweepError(f"--workers must be an integer >= 1, got {workers!r}")
    if scheduler is not None and (not isinstance(scheduler, str) or not scheduler.strip()):
        raise SweepError(f"--scheduler must be an address such as tcp://HOST:8786, got {scheduler!r}")


@contextlib.contextmanager
def client_for(client=None, scheduler: str | None = None, workers: int | None = None,
               timeout: float | None = None) -> Iterator:  # fmt: skip
    """A ``distributed.Client`` for the sweep, closed at the end unless it is the caller's.

    Parameters
    ----------
    client : distributed.Client, optional
        Used as it is, and left open.
    scheduler : str, optional
        The address of a running scheduler (``tcp://HOST:PORT``): ``dask scheduler``, dask-jobqueue, Kubernetes.
    workers : int, optional
        Without ``client`` or ``scheduler``: the worker processes of the LocalCluster started (and stopped)
        here, one thread each; by default one per core.
    timeout : float, optional
        Seconds to reach ``scheduler`` (default :data:`CONNECT_TIMEOUT`).
    """
    check(client, scheduler, workers)
    if client is not None:
        yield client
        return
    from distributed import Client, LocalCluster

    if scheduler is not None:
        timeout = CONNECT_TIMEOUT if timeout is None else timeout
        try:
            connected = Client(scheduler, timeout=timeout, set_as_default=False)
        except (OSError, TimeoutError, ValueError, TypeError) as exc:
            why = " ".join(str(exc).split()) or type(exc).__name__
            raise SweepError(f"cannot reach the Dask scheduler at {scheduler} within {timeout:g} s ({why})") from None
        try:
            yield connected
        finally:
            connected.close()
        return
    if workers is None:
        workers = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    try:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0",
                               silence_logs=logging.ERROR, preload=["potentia.sweep.worker"])  # fmt: skip
    except (RuntimeError, OSError) as exc:  # a worker process that cannot start (in Python read from stdin, say)
        why = " ".join(str(exc).split()) or type(exc).__name__
        raise SweepError(f"cannot start a local Dask cluster of {workers} workers ({why}); in a script, call the "
                         "sweep under if __name__ == '__main__':") from None  # fmt: skip
    try:
        local = Client(cluster, set_as_default=False)
        try:
            yield local
        finally:
            local.close()
    finally:
        cluster.close()


def _info(client) -> dict:
    """The scheduler's information, with every worker (newer versions list only the first 5 by default)."""
    try:
        return client.scheduler_info(n_workers=-1)
    except TypeError:  # distributed before n_workers=
        return client.scheduler_info()


def dashboard(client) -> str | None:
    """The address of the cluster's dashboard, None when it runs none.

    A scheduler without bokeh serves, at the dashboard's address, only a page that asks for bokeh; that
    is not counted as a dashboard. A dashboard this process cannot reach is reported all the same.
    """
    try:
        services = _info(client).get("services", {})
    except (OSError, TimeoutError, AttributeError):
        return None
    if "dashboard" not in services:
        return None
    link = client.dashboard_link
    try:
        with urllib.request.urlopen(link, timeout=DASHBOARD_TIMEOUT) as page:
            if b"needs bokeh" in page.read(4096):
                return None
    except (OSError, ValueError):
        pass
    return link


def running(client, keys: set[str]) -> int:
    """How many of the tasks ``keys`` the workers are executing now (at most one per thread of each)."""
    try:
        processing = client.processing()
        threads = {addr: w.get("nthreads", 1) for addr, w in _info(client)["workers"].items()}
    except (OSError, TimeoutError, KeyError):
        return 0
    return sum(min(len(keys.intersection(map(str, tasks))), threads.get(addr, 1)) for addr, tasks in processing.items())


def host_threads(client) -> dict[str, int]:
    """The Dask threads of all the workers on each host (by its address), which share that host's cores."""
    try:
        workers = _info(client)["workers"].values()
    except (OSError, TimeoutError, KeyError):
        return {}
    shared: dict[str, int] = {}
    for w in workers:
        shared[w.get("host", "")] = shared.get(w.get("host", ""), 0) + int(w.get("nthreads", 1))
    return shared
