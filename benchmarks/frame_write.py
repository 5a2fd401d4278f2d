"""Seconds to write one frame: potentia's TrajectoryWriter against plain h5py, side by side.

    .venv/bin/python benchmarks/frame_write.py [--n 3200000] [--frames 5] [--folder DIR]

Prints JSON: for float64 and float32 storage, the median seconds per frame of (a) potentia's
:class:`~potentia.io.TrajectoryWriter` appending frames (room check, SWMR, flushed, and in float32 the
float64 checkpoint of the last frame), and (b) plain h5py writing the same arrays, and their ratio.
The target of the 3.2M-particle hair head (100,000 strands × 32 points) is a float64 ratio ≤ 1.5.
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path

import h5py
import numpy as np

from potentia.io import TrajectoryWriter


def measure(n: int = 3_200_000, frames: int = 5, precision: str = "float64", folder: Path | None = None) -> dict:
    """Median seconds per frame of potentia's writer and of plain h5py, writing the same frames.

    Both write ``frames`` frames of the same (n, 3) float64 positions and velocities (changed a
    little each frame), a step, a time and two energies, into two files open side by side in one
    temporary folder (``folder``, default the system's), alternating frame by frame so that the
    page cache and the disk treat both alike.

    - potentia: :meth:`TrajectoryWriter.append`, with ``precision`` (its room check, SWMR
      mode, the flush after every frame; in float32 also its float64 checkpoint of the frame).
    - h5py: a fresh file (default settings, not SWMR) with resizable datasets chunked as the
      writer chunks them, one frame per chunk, (1, n, 3), for positions and velocities, and 1024
      values for steps, times and energies; of dtype ``precision`` (h5py converts the float64
      arrays). Each frame is ``resize`` then assignment for each dataset; no flush, which is the
      stricter yardstick (HDF5 keeps the metadata in its cache until the file is closed; frames of
      this size bypass the chunk cache and reach the operating system at assignment). The same
      loop with ``flush()`` after each frame is reported as ``h5py_flush_s``.

    Chunks of one frame, as the writer uses, are fairer than h5py's default chunking: h5py
    would guess chunks of about 1 MiB spanning a few hundred particles, so a frame touches
    hundreds of chunks, slower to write and to read back one frame at a time.

    Returns
    -------
    dict
        ``potentia_s``, ``h5py_s``, ``h5py_flush_s`` (median seconds per frame), ``ratio``
        (``potentia_s / h5py_s``), ``n``, ``frames``, ``precision``, ``frame_mb`` (MB per frame
        as stored, checkpoint excluded).
    """
    dtype = np.dtype(precision)
    rng = np.random.default_rng(0)
    x = rng.normal(size=(n, 3))
    v = rng.normal(size=(n, 3))
    times: dict[str, list[float]] = {"potentia": [], "h5py": [], "h5py_flush": []}
    with tempfile.TemporaryDirectory(prefix="potentia-frame-write-", dir=folder) as tmp:
        tmp = Path(tmp)
        kwargs = {} if precision == "float64" else {"precision": precision}
        writer = TrajectoryWriter(tmp / "potentia.h5", np.ones(n), np.zeros(n, bool), {"scene": ""}, **kwargs)
        plain = {name: _plain_file(tmp / f"{name}.h5", n, dtype) for name in ("h5py", "h5py_flush")}
        try:
            for i in range(frames):
                x += 1e-3  # new values each frame, in place (no allocation inside the timed part)
                v -= 1e-3
                t0 = time.perf_counter()
                writer.append(i, 0.01 * i, x, v, 1.0, 2.0)
                times["potentia"].append(time.perf_counter() - t0)
                for name, (f, datasets) in plain.items():
                    t0 = time.perf_counter()
                    for ds, value in zip(datasets, (x, v, i, 0.01 * i, 1.0, 2.0), strict=True):
                        ds.resize(i + 1, axis=0)
                        ds[i] = value
                    if name == "h5py_flush":
                        f.flush()
                    times[name].append(time.perf_counter() - t0)
        finally:
            writer.close()
            for f, _ in plain.values():
                f.close()
    med = {name: statistics.median(t) for name, t in times.items()}
    return {
        "n": n, "frames": frames, "precision": precision, "frame_mb": round(2 * n * 3 * dtype.itemsize / 1e6, 1),
        "potentia_s": round(med["potentia"], 4), "h5py_s": round(med["h5py"], 4),
        "h5py_flush_s": round(med["h5py_flush"], 4), "ratio": round(med["potentia"] / med["h5py"], 3),
    }  # fmt: skip


def _plain_file(path: Path, n: int, dtype: np.dtype) -> tuple[h5py.File, list[h5py.Dataset]]:
    """A new h5py file with resizable datasets for positions, velocities, step, time and two energies."""
    f = h5py.File(path, "w")
    datasets = [
        f.create_dataset(name, shape=(0, n, 3), maxshape=(None, n, 3), dtype=dtype, chunks=(1, n, 3))
        for name in ("position", "velocity")
    ]
    for name, kind in (("step", np.int64), ("time", np.float64), ("kinetic", np.float64), ("potential", np.float64)):
        datasets.append(f.create_dataset(name, shape=(0,), maxshape=(None,), dtype=kind, chunks=(1024,)))
    return f, datasets


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=3_200_000, help="particles (default: 3,200,000)")
    parser.add_argument("--frames", type=int, default=5, help="frames written by each (default: 5)")
    parser.add_argument("--folder", type=Path, help="where the temporary files go (default: the system's)")
    parser.add_argument("--precision", nargs="*", default=["float64", "float32"], choices=["float64", "float32"])
    args = parser.parse_args()
    results = {p: measure(args.n, args.frames, p, args.folder) for p in args.precision}
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
