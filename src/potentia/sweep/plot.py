"""``potentia sweep --plot DIR KEY [METRIC]``: a metric of the members against a varied key, as a PNG."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ..scenes.scene import _suggest
from . import summary
from .members import SweepError

#: The metric drawn when none is named.
DEFAULT_METRIC = "total_energy"
#: Columns that are not varied keys.
_OWN = {"seed", *summary.COLUMNS}


def plot(out: str | Path, key: str, metric: str = DEFAULT_METRIC, path: str | Path | None = None) -> Path:
    """Draw ``metric`` of the complete members of the sweep in ``out`` against the varied ``key``.

    Members that differ in other varied keys are drawn as separate lines (labelled by those keys), and each
    seed as a point, with the seeds' mean as the line.

    Parameters
    ----------
    out : str or Path
        The sweep's folder (holding ``summary.parquet`` or ``summary.csv``).
    key : str
        A varied key, or ``seed``.
    metric : str, default "total_energy"
        A numeric column of the summary (``max_stretch``, ``kinetic_energy``, ``bbox_min_z``, ``wall_time``, …).
    path : str or Path, optional
        The PNG to write (default: ``out/plot_<key>_<metric>.png``).

    Returns
    -------
    Path
        The PNG written.

    Raises
    ------
    SweepError
        When ``out`` holds no summary, or ``key`` or ``metric`` is not one of its columns.
    """
    out = Path(out)
    if not ((out / summary.PARQUET).is_file() or (out / summary.CSV).is_file()):
        raise SweepError(f"{out}: holds no sweep summary ({summary.CSV} or {summary.PARQUET}); run the sweep first")
    df = summary.read(out)
    keys = [c for c in df.columns if c not in _OWN] + ["seed"]
    if key not in keys:
        raise SweepError(f"--plot: {key!r} is not a varied key of the sweep in {out}{_suggest(key, keys)} "
                         f"(varied: {', '.join(keys)})")  # fmt: skip
    numeric = [c for c in df.columns if c not in keys and df[c].dtype.kind in "iuf"]
    if metric not in numeric:
        raise SweepError(f"--plot: {metric!r} is not a metric of the summary{_suggest(metric, numeric)} "
                         f"(metrics: {', '.join(numeric)})")  # fmt: skip
    done = df[df["status"] == "done"]
    if done.empty:
        raise SweepError(f"--plot: no member of the sweep in {out} is done, so there is nothing to draw")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    others = [k for k in keys if k not in (key, "seed")]
    values = list(dict.fromkeys(done[key].tolist()))
    numeric_x = all(isinstance(v, int | float | np.number) and not isinstance(v, bool) for v in values)
    position = {v: (float(v) if numeric_x else i) for i, v in enumerate(values)}
    fig, ax = plt.subplots(figsize=(7, 4.5), dpi=100)
    try:
        groups = done.groupby(others, sort=False, dropna=False) if others else [((), done)]
        for label, group in groups:
            x = np.array([position[v] for v in group[key]])
            y = group[metric].to_numpy(dtype=np.float64)
            label = label if isinstance(label, tuple) else (label,)
            name = ", ".join(f"{k} = {v}" for k, v in zip(others, label, strict=False)) or None
            line = ax.scatter(x, y, s=16, alpha=0.6)
            xs = sorted(set(x.tolist()))
            means = [np.nanmean(y[x == v]) for v in xs]
            ax.plot(xs, means, "-", color=line.get_facecolor()[0], label=name)
        if not numeric_x:
            ax.set_xticks(range(len(values)), [str(v) for v in values])
        ax.set_xlabel(key)
        ax.set_ylabel(metric)
        ax.set_title(f"{metric} against {key} ({len(done)} of {len(df)} members done)")
        ax.grid(alpha=0.3)
        if others:
            ax.legend(fontsize=8)
        fig.tight_layout()
        target = Path(path) if path is not None else out / f"plot_{_safe(key)}_{_safe(metric)}.png"
        try:
            fig.savefig(target)
        except OSError as exc:
            raise SweepError(f"cannot write {target}: {exc.strerror or exc}") from None
    finally:
        plt.close(fig)
    return target


def _safe(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._=+-]+", "-", text)
