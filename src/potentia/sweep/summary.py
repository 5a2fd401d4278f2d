"""The summary of a sweep: one row per member, as a pandas DataFrame, ``summary.csv`` and ``summary.parquet``.

Columns, in order: every varied key and ``seed``; ``member``, ``status`` (done, failed, or pending for a
member an interrupted sweep did not finish) and ``reason``; ``steps``, ``time`` (simulated, s) and
``wall_time`` (s, of the member's last attempt); ``worker`` (the Dask worker's address); the final
``kinetic_energy``, ``potential_energy`` and ``total_energy`` (J); ``max_stretch``, the largest relative
stretch (ℓ − L)/L of any :class:`~potentia.Spring` over the recorded frames; the final bounding box
``bbox_min_x`` … ``bbox_max_z`` (m); and ``resumed_from``, the step the last attempt continued from.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..io import TrajectoryFile
from ..io.atomic import replacing
from ..scenes import Scene
from ..terms import Spring
from . import toml_text

BOX = tuple(f"bbox_{end}_{axis}" for end in ("min", "max") for axis in "xyz")
#: The measured columns (floats; NaN for a member that did not complete).
METRICS = ("kinetic_energy", "potential_energy", "total_energy", "max_stretch", *BOX)
#: The columns after the varied keys and ``seed``.
COLUMNS = ("member", "status", "reason", "steps", "time", "wall_time", "worker", *METRICS, "resumed_from")
CSV, PARQUET = "summary.csv", "summary.parquet"


def max_stretch(scene: Scene, positions) -> float:
    """The largest (ℓ − L)/L of the scene's springs with L > 0 in a frame, NaN without such springs."""
    best = float("nan")
    for term in scene.system.terms:
        if isinstance(term, Spring):
            rest = np.broadcast_to(np.asarray(term.rest_length, dtype=np.float64), (len(term.pairs),))
            keep = rest > 0
            if keep.any():
                stretch = term.lengths(positions)[keep] / rest[keep] - 1.0
                best = float(np.fmax(best, stretch.max()))
    return best


def file_stretch(scene: Scene, f: TrajectoryFile) -> float:
    """The largest spring stretch (:func:`max_stretch`) over every frame of a file, read one frame at a time."""
    stretch = float("nan")
    if any(isinstance(t, Spring) for t in scene.system.terms):
        for _, positions, _ in f.frames():
            stretch = float(np.fmax(stretch, max_stretch(scene, positions)))
    return stretch


def metrics(x, kinetic: float, potential: float, stretch: float) -> dict:
    """The :data:`METRICS` of a member from its last frame's positions and energies and its largest stretch."""
    x = np.asarray(x)
    box = [*x.min(axis=0).tolist(), *x.max(axis=0).tolist()]
    return {"kinetic_energy": float(kinetic), "potential_energy": float(potential),
            "total_energy": float(kinetic) + float(potential), "max_stretch": float(stretch),
            **dict(zip(BOX, box, strict=True))}  # fmt: skip


def _column(values: list):
    """A varied key's values as one type per column: numbers, booleans, strings, else their TOML text."""
    kinds = {type(v) for v in values}
    if kinds <= {int, float} or kinds == {bool} or kinds == {str}:
        return values
    return [toml_text.literal(v) for v in values]


def table(keys: list[str], points: list[dict], seeds: list[int], rows: list[dict]):
    """The summary DataFrame: for each member, its point (the varied keys' values), seed and row."""
    import pandas as pd

    data = {key: _column([p[key] for p in points]) for key in keys}
    data["seed"] = seeds
    for column in COLUMNS:
        data[column] = [row.get(column) for row in rows]
    df = pd.DataFrame(data)
    for column in ("steps", "resumed_from"):
        df[column] = df[column].fillna(0).astype("int64")
    for column in ("time", "wall_time", *METRICS):
        df[column] = df[column].astype("float64")
    for column in ("member", "status", "reason", "worker"):
        df[column] = df[column].fillna("").astype(str)
    return df


def write(df, out: Path) -> list[Path]:
    """Write ``summary.csv`` and ``summary.parquet`` into ``out``, each whole or not at all."""
    written = []
    for name, writer in ((CSV, df.to_csv), (PARQUET, df.to_parquet)):
        with replacing(out / name) as tmp:
            writer(tmp, index=False)
        written.append(out / name)
    return written


def read(out: Path):
    """The summary a sweep wrote into ``out``: its parquet file, else its CSV file."""
    import pandas as pd

    if (out / PARQUET).is_file():
        return pd.read_parquet(out / PARQUET)
    return pd.read_csv(out / CSV)
