"""What a trajectory's connectivity means for drawing and export: polylines and surfaces.

A file's connectivity (``TrajectoryFile.connectivity``) may hold ``strands``
(S, P) particle indices along each strand, a shorter strand padded with −1;
``grid`` (rows, cols) of a sheet; ``springs`` (m, 2) and ``bends`` (m, 3).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def strands(conn: dict) -> list[np.ndarray]:
    """Index arrays of the strands and chains, padding removed (empty without ``strands``)."""
    table = conn.get("strands")
    if table is None:
        return []
    return [row[row >= 0] for row in np.asarray(table)]


def polylines(conn: dict) -> list[np.ndarray]:
    """Index arrays of the lines to draw: strands; else the rows and columns of a grid; else springs."""
    if "strands" in conn:
        return strands(conn)
    if "grid" in conn:
        g = np.asarray(conn["grid"])
        return list(g) + list(g.T)
    if "springs" in conn:
        return list(np.asarray(conn["springs"]))
    return []


def subsample(lines: list[np.ndarray], max_segments: int) -> tuple[list[np.ndarray], int]:
    """Every k-th line, ``lines[::k]``, with k large enough to keep at most ``max_segments`` segments.

    The lines kept are spread evenly over all of them (the first, the (k+1)-th, …),
    not the first ones only. k is the first stride from ⌈segments / max_segments⌉
    up that keeps the bound (a line of p points has p − 1 segments); only a single
    line longer than the bound exceeds it. Returns (the lines kept, k).

    >>> kept, k = subsample([np.arange(5)] * 10, 10)  # 10 lines of 4 segments: 2 of them
    >>> k, len(kept)
    (5, 2)
    """
    if max_segments < 1:
        raise ValueError(f"max_segments must be >= 1, got {max_segments}")
    segments = np.array([max(len(line) - 1, 0) for line in lines], dtype=np.int64)
    total = int(segments.sum())
    k = max(1, -(-total // max_segments))  # the stride if the lines were of one length
    while k < len(lines) and segments[::k].sum() > max_segments:  # lengths differ: widen until it holds
        k += 1
    return lines[::k], k


@dataclass
class Layout:
    """How a trajectory is drawn: lines, a surface, and the particles on neither.

    Attributes
    ----------
    lines : list of int arrays
        Strands and chains; without strands and grid, the springs (two points each).
    kind : str
        "strands", "springs" or "" (no lines).
    grid : (rows, cols) int array, or None
    loose : (k,) int array
        Particles on no line and no grid, drawn as points.
    """

    lines: list[np.ndarray]
    kind: str
    grid: np.ndarray | None
    loose: np.ndarray


def layout(conn: dict, n: int) -> Layout:
    """The :class:`Layout` of a trajectory with ``n`` particles and connectivity ``conn``."""
    lines, kind = strands(conn), "strands"
    grid = np.asarray(conn["grid"]) if "grid" in conn else None
    if not lines and grid is None and "springs" in conn:
        lines, kind = list(np.asarray(conn["springs"])), "springs"
    used = np.zeros(n, dtype=bool)
    for line in lines:
        used[line] = True
    if grid is not None:
        used[grid.ravel()] = True
    return Layout(lines, kind if lines else "", grid, np.flatnonzero(~used))


def grid_quads(grid: np.ndarray) -> np.ndarray:
    """(F, 4) corners of each cell of a (rows, cols) grid, counter-clockwise seen along +y for the cloth scene."""
    g = np.asarray(grid)
    return np.stack([g[:-1, :-1], g[1:, :-1], g[1:, 1:], g[:-1, 1:]], axis=-1).reshape(-1, 4)


def grid_triangles(grid: np.ndarray) -> np.ndarray:
    """(2F, 3) triangles of a (rows, cols) grid, each quad cut along one diagonal."""
    q = grid_quads(grid)
    return np.stack([q[:, [0, 1, 2]], q[:, [0, 2, 3]]], axis=1).reshape(-1, 3)  # the two of quad f at 2f, 2f + 1
