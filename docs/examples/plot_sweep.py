r"""
A sweep, plotted from its summary
=================================

:func:`potentia.sweep` runs one scene many times with some of its keys varied, each member an ordinary run
that writes its own trajectory file, on a `Dask <https://distributed.dask.org>`_ cluster, and summarises the
members in one table: ``summary.csv`` and ``summary.parquet`` in the sweep's folder, and the same table as a
pandas DataFrame. Here the built-in ``rope`` scene (a 1.2 m rope of 5 g particles between fixed points 1 m
apart) runs at five segment stiffnesses and two resolutions, ten members, and the summary shows the rope's
sag tending to the catenary's as it stiffens, its excess sag falling as 1/k.

The command line does the same: ``potentia sweep rope --vary rope.stiffness=300,1000,... --vary
rope.points=20,40 --out DIR``, and ``potentia sweep --plot DIR rope.stiffness bbox_min_z`` draws a metric
against a key.
"""

# %%
# Where the members run
# ---------------------
# Without a client, :func:`~potentia.sweep` starts a ``distributed.LocalCluster`` of worker processes, one
# per core, and stops it at the end; ``scheduler="tcp://HOST:PORT"`` submits to a cluster that is running.
# A script that starts worker processes must call the sweep under ``if __name__ == "__main__":``. This
# example passes a client of its own: an in-process cluster of two threads, which starts in a fraction of a
# second. The sweep uses a client it is given as it is, and leaves it open.
import logging
import shutil
import tempfile
from pathlib import Path

import distributed
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from scipy.optimize import brentq

import potentia as pt

out = Path(tempfile.mkdtemp()) / "stiffness"
vary = {
    "rope.stiffness": [300.0, 1000.0, 3000.0, 10000.0, 30000.0],  # N/m per segment
    "rope.points": [20, 40],
    "simulation.drag": [0.05],  # kg/s per particle: one value, so that every member settles
}
with distributed.Client(processes=False, n_workers=1, threads_per_worker=2, dashboard_address=None,
                        silence_logs=logging.ERROR) as client:  # fmt: skip
    df = pt.sweep("rope", vary, out=out, client=client, steps=600, preview=False)
print(df[["member", "status", "steps", "wall_time"]].to_string())

# %%
# The summary
# -----------
# One row per member: the varied keys, the member's status, its final energies, the largest relative
# stretch of any spring over its frames (``max_stretch``, the fall from the straight start included) and its
# final bounding box (``bbox_min_z`` is the lowest point: minus the sag). The CSV on disk is the same table,
# for any tool that reads CSV, beside a folder per member with its trajectory.
summary = pd.read_csv(out / "summary.csv")
print(f"{sum(p.is_dir() for p in out.iterdir())} member folders, and", sorted(p.name for p in out.glob("summary.*")))
shutil.rmtree(out.parent)  # the sweep's files: the table is in memory
print(summary[["rope.stiffness", "rope.points", "max_stretch", "bbox_min_z", "kinetic_energy"]].to_string())

# %%
# Against the catenary
# --------------------
# An inextensible chain of length 1.2 m between points 1 m apart sags by :math:`a (\cosh(D/2a) - 1)`, with
# :math:`2a \sinh(D/2a) = S` (see the catenary example). A rope of finite stiffness stretches by its
# tension over k and sags further, by an excess that falls as 1/k, until what remains is the lumping of the
# rope's mass into 20 or 40 particles (the 20-point chain's settles just above the catenary).
D, S = 1.0, 1.2
a = brentq(lambda a: 2 * a * np.sinh(D / (2 * a)) - S, 0.05, 10.0)
sag_catenary = a * (np.cosh(D / (2 * a)) - 1)
summary["sag"] = -summary["bbox_min_z"]
for points, rows in summary.groupby("rope.points"):
    excess = rows["sag"].to_numpy() / sag_catenary - 1
    print(f"{points} points: sag / catenary's − 1 = " + ", ".join(f"{e:+.2%}" for e in excess))
    assert (rows["status"] == "done").all() and abs(excess[-1]) < 0.005

fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 4.3))
for points, rows in summary.groupby("rope.points"):
    ax1.semilogx(rows["rope.stiffness"], rows["sag"], "o-", label=f"{points} points")
    ax2.loglog(rows["rope.stiffness"], np.abs(rows["sag"] / sag_catenary - 1), "o-", label=f"{points} points")
ax1.axhline(sag_catenary, color="k", ls="--", label="catenary")
ax1.set(xlabel="segment stiffness k (N/m)", ylabel="sag (m)", title="the sag tends to the catenary's")
ax1.legend()
k_line = np.geomspace(300, 30000, 10)
ax2.loglog(k_line, 0.2 * 300 / k_line, "k:", label="∝ 1/k")
ax2.set(xlabel="segment stiffness k (N/m)", ylabel="|sag / catenary's − 1|", title="the excess sag falls as 1/k")
ax2.legend()
fig.tight_layout()
plt.show()
