"""Cem Yuksel's binary ``.hair`` format: read with validation, write with NumPy alone.

Layout (little-endian): a 128-byte header, then the arrays
whose flag bit is set, in this order::

    bytes 0–3    "HAIR"
    4–7          uint32 strand count H
    8–11         uint32 point count P
    12–15        uint32 flags: 1 segments, 2 points, 4 thickness, 8 transparency, 16 colors
    16–19        uint32 default segment count (strands without a segments array)
    20–23        float32 default thickness
    24–27        float32 default transparency
    28–39        float32[3] default colour
    40–127       88 bytes of information text

    uint16  segments[H]       a strand with s segments has s + 1 points
    float32 points[P, 3]
    float32 thickness[P]
    float32 transparency[P]
    float32 colors[P, 3]

The reader checks the header against the file's size before it allocates
anything, so a corrupt count is refused rather than turned into a huge read.
"""

from __future__ import annotations

import os
import struct
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

MAGIC = b"HAIR"
HEADER_SIZE = 128
INFO_SIZE = 88
SEGMENTS, POINTS, THICKNESS, TRANSPARENCY, COLORS = 1, 2, 4, 8, 16
KNOWN_FLAGS = SEGMENTS | POINTS | THICKNESS | TRANSPARENCY | COLORS
_HEADER = struct.Struct("<4sIIIIff3f88s")  # 128 bytes
MAX_SEGMENTS = 2**16 - 1  # segments are uint16
MAX_COUNT = 2**32 - 1  # counts are uint32


class HairFileError(ValueError):
    """A ``.hair`` file that cannot be read: the message names the file and what is wrong."""


@dataclass
class HairModel:
    """Strands of a ``.hair`` file.

    Attributes
    ----------
    points : (P, 3) float32 array
        Every strand's points, strand after strand, in the file's length unit (m when potentia
        writes them).
    segments : (H,) int64 array
        Segments per strand; strand i has ``segments[i] + 1`` points.
    thickness, transparency : (P,) float32 arrays, or None
        Per point: the strand's thickness, in the unit of the points (m), and its transparency in
        [0, 1] (dimensionless); None: the defaults apply.
    colors : (P, 3) float32 array, or None
        Per point RGB colour in [0, 1]; None: the default applies.
    default_thickness, default_transparency : float
        What applies where no per-point value is stored (same units).
    default_color : (3,) tuple of float
        The RGB colour that applies where no per-point colour is stored.
    info : str
        The header's information text (at most 88 bytes).
    """

    points: np.ndarray
    segments: np.ndarray
    thickness: np.ndarray | None = None
    transparency: np.ndarray | None = None
    colors: np.ndarray | None = None
    default_thickness: float = 1.0
    default_transparency: float = 0.0
    default_color: tuple[float, float, float] = (1.0, 1.0, 1.0)
    info: str = ""

    @property
    def n_strands(self) -> int:
        """Number of strands H."""
        return len(self.segments)

    @property
    def offsets(self) -> np.ndarray:
        """(H + 1,) start of each strand in ``points``; strand i is ``points[offsets[i]:offsets[i + 1]]``."""
        return np.concatenate([[0], np.cumsum(self.segments + 1)])

    def strands(self) -> list[np.ndarray]:
        """The strands, each the points from root to tip.

        Returns
        -------
        list of (s + 1, 3) float32 arrays
            Views of ``points``, one per strand.
        """
        o = self.offsets
        return [self.points[o[i] : o[i + 1]] for i in range(self.n_strands)]


def read_hair(path: str | os.PathLike) -> HairModel:
    """Read a ``.hair`` file, refusing a truncated or inconsistent one.

    Parameters
    ----------
    path : str or path-like
        The file.

    Returns
    -------
    HairModel
        Its strands and per-point arrays.

    Raises
    ------
    HairFileError
        A ValueError naming what is wrong: the file cannot be read, is truncated, has unknown
        flags, inconsistent counts or non-finite points.
    """
    path = Path(path)

    def fail(message: str) -> HairFileError:
        return HairFileError(f"{path}: not a valid .hair file: {message}")

    try:
        size = path.stat().st_size
        with open(path, "rb") as fh:
            header = fh.read(HEADER_SIZE)
            if len(header) < HEADER_SIZE:
                raise fail(f"{size} bytes is shorter than the {HEADER_SIZE}-byte header")
            magic, n_hair, n_points, flags, d_seg, d_thick, d_trans, r, g, b, info = _HEADER.unpack(header)
            if magic != MAGIC:
                raise fail(f"it starts with {magic!r}, not {MAGIC!r}")
            if flags & ~KNOWN_FLAGS:
                raise fail(f"flags {flags:#x} have unknown bits {flags & ~KNOWN_FLAGS:#x} (known: {KNOWN_FLAGS:#x})")
            if not flags & POINTS:
                raise fail("it has no points array (flag 2 is not set)")
            layout = [
                ("segments", SEGMENTS, np.dtype("<u2"), n_hair),
                ("points", POINTS, np.dtype("<f4"), 3 * n_points),
                ("thickness", THICKNESS, np.dtype("<f4"), n_points),
                ("transparency", TRANSPARENCY, np.dtype("<f4"), n_points),
                ("colors", COLORS, np.dtype("<f4"), 3 * n_points),
            ]
            expected = HEADER_SIZE + sum(dt.itemsize * count for _, bit, dt, count in layout if flags & bit)
            if size < expected:
                raise fail(
                    f"its header counts ({n_hair} strands, {n_points} points, flags {flags:#x}) need "
                    f"{expected} bytes but the file has {size}: it is truncated or the counts are wrong"
                )
            if size > expected:
                raise fail(f"{size - expected} bytes follow the arrays its header describes ({expected} bytes)")
            arrays = {}
            for name, bit, dt, count in layout:
                if flags & bit:
                    arrays[name] = np.fromfile(fh, dtype=dt, count=count)
    except OSError as exc:
        raise HairFileError(f"{path}: cannot be read: {exc.strerror or exc}") from None

    if "segments" in arrays:
        total = int(arrays["segments"].sum(dtype=np.int64)) + n_hair
    else:  # counted before anything is allocated: n_hair is not bounded by the file's size here
        total = n_hair * (d_seg + 1)
    if total != n_points:
        source = "the segments array" if "segments" in arrays else f"{n_hair} strands × ({d_seg} default segments + 1)"
        raise fail(f"{source} gives {total} points but the header says {n_points}")
    segments = arrays["segments"].astype(np.int64) if "segments" in arrays else np.full(n_hair, d_seg, np.int64)
    points = arrays["points"].reshape(-1, 3)
    bad = ~np.isfinite(points).all(axis=1)
    if bad.any():
        raise fail(f"point {int(np.argmax(bad))} is not finite: {points[np.argmax(bad)].tolist()}")
    return HairModel(
        points=points.astype(np.float32, copy=False),
        segments=segments,
        thickness=arrays.get("thickness"),
        transparency=arrays.get("transparency"),
        colors=arrays["colors"].reshape(-1, 3) if "colors" in arrays else None,
        default_thickness=float(d_thick),
        default_transparency=float(d_trans),
        default_color=(float(r), float(g), float(b)),
        info=info.split(b"\0", 1)[0].decode("utf-8", errors="replace"),
    )


def write_hair(
    path: str | os.PathLike,
    strands,
    *,
    thickness=None,
    transparency=None,
    colors=None,
    default_thickness: float = 1.0,
    default_transparency: float = 0.0,
    default_color=(1.0, 1.0, 1.0),
    info: str = "",
) -> Path:
    """Write strands to a ``.hair`` file, atomically (a partly written file never replaces one).

    When every strand has the same number of points the segments array is
    left out and the header's default segment count says it, as the format allows.

    Parameters
    ----------
    path : str or path-like
        The file to write (replaced whole if it exists).
    strands : list of (s_i + 1, 3) arrays, or a :class:`HairModel`
        The points of each strand (m, or the unit of your own), each strand at least one. Stored
        as float32. A HairModel brings its per-point arrays and defaults, which replace the
        other arguments.
    thickness, transparency : (P,) arrays, optional
        Per point, P the total point count: thickness in the unit of the points (m) and
        transparency in [0, 1] (dimensionless); otherwise the defaults are stored.
    colors : (P, 3) array, optional
        Per point RGB colour in [0, 1].
    default_thickness : float, optional
        The thickness (m) where none is stored per point, default 1.0.
    default_transparency : float, optional
        The transparency (dimensionless) where none is stored per point, default 0.
    default_color : (3,) sequence of float, optional
        The RGB colour where none is stored per point, default white.
    info : str, optional
        At most 88 bytes of UTF-8.

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    ValueError
        If a strand is not (points, 3) with at least one point or has more segments than the
        format stores, a point is not finite, a per-point array is of the wrong shape, or
        ``info`` is too long.
    """
    path = Path(path)
    if isinstance(strands, HairModel):
        model = strands
        strands = model.strands()
        thickness, transparency, colors = model.thickness, model.transparency, model.colors
        default_thickness, default_transparency = model.default_thickness, model.default_transparency
        default_color, info = model.default_color, model.info
    strands = [np.asarray(s, dtype=np.float64) for s in strands]
    for i, s in enumerate(strands):
        if s.ndim != 2 or s.shape[1] != 3 or len(s) == 0:
            raise ValueError(f"write_hair: strand {i} must have shape (points, 3) with points >= 1, got {s.shape}")
        if len(s) - 1 > MAX_SEGMENTS:
            raise ValueError(
                f"write_hair: strand {i} has {len(s) - 1} segments; the format stores at most {MAX_SEGMENTS}"
            )
    segments = np.array([len(s) - 1 for s in strands], dtype=np.int64)
    points = np.concatenate(strands) if strands else np.zeros((0, 3))
    if len(points) > MAX_COUNT or len(strands) > MAX_COUNT:
        raise ValueError("write_hair: more points or strands than a .hair file's 32-bit counts hold")
    if not np.isfinite(points).all():
        raise ValueError("write_hair: points must be finite")
    info_bytes = info.encode("utf-8")
    if len(info_bytes) > INFO_SIZE:
        raise ValueError(f"write_hair: info is {len(info_bytes)} bytes; the header holds {INFO_SIZE}")

    n = len(points)
    flags = POINTS
    uniform = len(segments) > 0 and np.all(segments == segments[0])
    body = []
    if not uniform and len(segments):
        flags |= SEGMENTS
        body.append(segments.astype("<u2"))
    body.append(points.astype("<f4"))
    for name, bit, value, shape in (
        ("thickness", THICKNESS, thickness, (n,)),
        ("transparency", TRANSPARENCY, transparency, (n,)),
        ("colors", COLORS, colors, (n, 3)),
    ):
        if value is not None:
            arr = np.asarray(value, dtype="<f4")
            if arr.shape != shape:
                raise ValueError(f"write_hair: {name} must have shape {shape}, got {arr.shape}")
            flags |= bit
            body.append(arr)
    header = _HEADER.pack(
        MAGIC, len(strands), n, flags, int(segments[0]) if uniform else 0,
        default_thickness, default_transparency, *map(float, default_color), info_bytes,
    )  # fmt: skip
    mode = path.stat().st_mode & 0o777 if path.exists() else 0o644
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".part")
    try:
        os.fchmod(fd, mode)
        with os.fdopen(fd, "wb") as fh:
            fh.write(header)
            for arr in body:
                fh.write(np.ascontiguousarray(arr).tobytes())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path
