"""Sweeps and ensembles: one scene run many times, with some keys varied and several seeds, on a Dask cluster.

``potentia sweep SCENE --vary KEY=V1,V2,... --out DIR`` and :func:`sweep` in Python run every member as an
ordinary run (``DIR/<member>/<scene>.h5``), on a ``distributed.LocalCluster`` started for the sweep or on a
cluster given by its scheduler's address or a client, and write the summary ``DIR/summary.csv`` and
``DIR/summary.parquet``. Dask, pandas and pyarrow are the optional extra ``potentia[sweep]``, imported only
when a sweep runs.

Modules: :mod:`~potentia.sweep.members` (the members and their names), :mod:`~potentia.sweep.run` (one
member on a worker), :mod:`~potentia.sweep.driver` (the sweep), :mod:`~potentia.sweep.summary` (the
table), :mod:`~potentia.sweep.plot`, :mod:`~potentia.sweep.cluster` (where it runs).
"""

from .driver import sweep
from .members import Member, SweepError

__all__ = ["Member", "SweepError", "sweep"]
