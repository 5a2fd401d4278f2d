"""Exports of trajectory files to the formats other tools read: USD, VTK and ``.hair``.

    pt.export("hair.h5", "usd")                      # hair.usdc beside the trajectory
    pt.export("cloth.h5", "vtk", frames="::10")      # cloth.pvd + cloth/cloth_000000.vtp …
    pt.export("hair.h5", "hair", out="frames")       # frames/hair_000000.hair …

Frames are read from the trajectory one at a time. Every format writes to a
temporary name first and renames it into place when complete, so an export
that fails or is interrupted never leaves a half-written file under the final
name, and an existing output is replaced only with ``force=True``.

Writers (one module per format) take an :class:`~potentia.io.export_job.ExportJob`
and write one output, under the temporary names of :mod:`potentia.io.atomic`;
USD needs the extra ``potentia[usd]`` (``usd-core``), VTK ``potentia[vtk]``.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np

from .atomic import replace_folder, temporary_sibling
from .export_job import ExportJob
from .h5md import TrajectoryFile
from .hair import INFO_SIZE, write_hair
from .topology import strands

FORMATS = ("usd", "vtk", "hair")
#: The widest drawn width (m): the formats store widths as float32.
MAX_WIDTH = 1e30
SUFFIX = {"usd": ".usdc", "vtk": ".pvd", "hair": "_hair"}  # the default output: NAME + this


class ExportError(ValueError):
    """An export that cannot be done as asked; the message says why."""


def parse_frames(text: str | slice | None, n_frames: int) -> np.ndarray:
    """Frame indices from ``"A:B:STEP"`` (Python slice rules, each part optional) or one index ``"I"``.

    >>> parse_frames("::2", 5).tolist(), parse_frames("-1", 5).tolist(), parse_frames(None, 3).tolist()
    ([0, 2, 4], [4], [0, 1, 2])
    """
    if text is None:
        return np.arange(n_frames)
    if isinstance(text, slice):
        chosen = np.arange(n_frames)[text]
    else:
        parts = str(text).split(":")
        try:
            values = [int(p) if p.strip() else None for p in parts]
        except ValueError:
            raise ExportError(
                f"--frames {text!r}: write A:B:STEP with integers, e.g. 0:100:5, or one frame index"
            ) from None
        if len(parts) == 1:
            i = values[0]
            if i is None or not -n_frames <= i < n_frames:
                raise ExportError(f"--frames {text!r}: the trajectory has frames 0 … {n_frames - 1}")
            return np.array([i % n_frames])
        if len(parts) > 3 or (len(parts) == 3 and values[2] == 0):
            raise ExportError(f"--frames {text!r}: write A:B:STEP with STEP != 0")
        chosen = np.arange(n_frames)[slice(*values)]
    if len(chosen) == 0:
        raise ExportError(f"--frames {text}: selects no frame of the {n_frames} in the trajectory")
    return chosen


def _default_width(f: TrajectoryFile) -> float:
    x, _ = f.frame(0)
    size = float(np.linalg.norm(np.ptp(x, axis=0))) if len(x) > 1 else 1.0
    return min(0.002 * size, MAX_WIDTH) if 0 < size < np.inf else 1e-3  # NaN or inf in a damaged file: 1 mm


def export(
    path: str | os.PathLike,
    format: str,
    out: str | os.PathLike | None = None,
    *,
    frames: str | slice | None = None,
    width: float | None = None,
    fps: float | None = None,
    force: bool = False,
    unwrap: bool = False,
) -> Path:
    """Export the trajectory file ``path`` to ``format`` ("usd", "vtk" or "hair").

    Parameters
    ----------
    path : str or path-like
        A trajectory file written by ``potentia run`` or :class:`~potentia.io.TrajectoryWriter`.
    format : {"usd", "vtk", "hair"}
        "usd": one ``.usd``/``.usda``/``.usdc`` stage with time samples; "vtk": a ``.pvd``
        collection and one ``.vtp`` per frame in a folder named after it; "hair": a folder with one
        ``.hair`` file per frame.
    out : str or path-like, optional
        The output path; None (default): beside the trajectory, NAME.usdc, NAME.pvd or NAME_hair/.
    frames : str, int or slice, optional
        "A:B:STEP" or one index (Python slice rules), or a slice; None (default): every frame.
    width : float, optional
        Drawn width of strands and points (m); None (default): 0.2 % of the first frame's extent.
    fps : float, optional
        USD only: the stage's time codes (and frames) per second (1/s), default the trajectory's
        frame rate, so that frame i is time code i. An application that maps time codes to its
        frames one to one (Blender's importer does) plays the stage at the simulated speed when its
        frame rate is this; ``fps=24`` suits such an application at its default rate, the points
        between two recorded frames then interpolated linearly by USD.
    force : bool, optional
        Replace an existing output (default False).
    unwrap : bool, optional
        A periodic file's positions as if never wrapped into the box (x + images · L), so that a
        strand across a face of the box is drawn whole; False (default): the positions as stored, in
        the box.

    Returns
    -------
    pathlib.Path
        What was written: the stage, the ``.pvd`` file, or the folder of ``.hair`` files.

    Raises
    ------
    potentia.io.exports.ExportError
        A ValueError naming what is wrong: an unknown format, a file without frames, frames out of
        range, a width or fps out of range, ``unwrap`` without a box, or an output that exists
        without ``force``.
    """
    if format not in FORMATS:
        raise ExportError(f"unknown export format {format!r}; choose one of {', '.join(FORMATS)}")
    path = Path(path)
    with TrajectoryFile(path) as f:
        if f.n_frames == 0:
            raise ExportError(f"{path}: the trajectory has no frames to export")
        chosen = parse_frames(frames, f.n_frames)
        if width is not None and not (np.isfinite(width) and 0 < width <= MAX_WIDTH):
            raise ExportError(f"width = {width} must be a positive number of metres, at most {MAX_WIDTH:g}")
        if fps is not None and not (np.isfinite(fps) and fps > 0):
            raise ExportError(f"fps = {fps} must be a positive number of frames per second")
        if fps is not None and format != "usd":
            raise ExportError(f"fps applies to the USD export only, not to {format}")
        if unwrap and f.box is None:
            raise ExportError(f"{path}: unwrap applies to a periodic box, and the trajectory is in open space")
        if unwrap and not f.has_images:
            raise ExportError(f"{path}: the trajectory keeps no image counts (written before potentia kept "
                              "them), so it cannot be unwrapped")  # fmt: skip
        default = (
            path.with_name(path.stem + SUFFIX[format]) if format != "hair" else path.with_name(f"{path.stem}_hair")
        )
        target = Path(out) if out is not None else default
        if format == "usd" and target.suffix not in (".usd", ".usda", ".usdc"):
            raise ExportError(f"{target}: a USD stage is named .usd, .usda or .usdc")
        if format == "vtk" and target.suffix != ".pvd":
            raise ExportError(f"{target}: the VTK export is a .pvd collection (its frames go in a folder beside it)")
        outputs = [target, target.with_suffix("")] if format == "vtk" else [target]
        existing = [p for p in outputs if p.exists()]
        if existing and not force:
            raise ExportError(f"{existing[0]} exists; pass --force (force=True) to replace it")
        if not target.parent.is_dir():
            raise ExportError(f"{target.parent}: no such folder for the output")
        job = ExportJob(f, chosen, target, width if width is not None else _default_width(f), fps, unwrap)
        writer = _writer(format)
        writer(job)
    return target


def _writer(format: str):
    if format == "usd":
        try:
            from .usd import write_usd
        except ImportError as exc:
            raise ExportError(f"USD export needs usd-core: pip install 'potentia[usd]' ({exc})") from None
        return write_usd
    if format == "vtk":
        try:
            from .vtk import write_vtk
        except ImportError as exc:
            raise ExportError(f"VTK export needs vtk: pip install 'potentia[vtk]' ({exc})") from None
        return write_vtk
    return write_hair_frames


def write_hair_frames(job: ExportJob) -> None:
    """One ``.hair`` file per frame (NAME_000123.hair, the frame index) in the folder ``job.out``.

    Points in metres, the strands' thickness the export width (m).
    """
    lines = strands(job.file.connectivity)
    if not lines:
        raise ExportError(f"{job.file.path}: .hair export needs strands (hair, rope scenes); this trajectory has none")
    tmp = temporary_sibling(job.out, "")
    tmp.mkdir()
    try:
        for i, t, x, _ in job.frames_read():
            info = f"potentia {job.name} frame {i} t = {t:.9g} s".encode()[:INFO_SIZE].decode("utf-8", "ignore")
            write_hair(tmp / f"{job.name}_{i:06d}.hair", [x[s] for s in lines], default_thickness=job.width, info=info)
        replace_folder(tmp, job.out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
