"""One LocalCluster (two worker processes of one thread) for the sweep tests that need Dask."""

from __future__ import annotations

import logging

import pytest


@pytest.fixture(scope="session")
def dask_client():
    """A client of a LocalCluster started once for the sweep tests (a LocalCluster takes seconds to start)."""
    distributed = pytest.importorskip("distributed")
    pytest.importorskip("pandas")
    pytest.importorskip("pyarrow")
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0",
                                       silence_logs=logging.ERROR)  # fmt: skip
    client = distributed.Client(cluster, set_as_default=False)
    try:
        yield client
    finally:
        client.close()
        cluster.close()
