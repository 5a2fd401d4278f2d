"""``potentia render``: draw the animated preview (GIF or MP4) of a trajectory."""

from __future__ import annotations

from pathlib import Path

from ..io import TrajectoryFile, TrajectoryFileError
from ..runs import Failure
from .common import Command, UsageError


def add_parser(command: Command) -> None:
    """Add the ``render`` command."""
    p = command(
        "render",
        "draw the animated preview of a trajectory",
        "  potentia render out/cloth.h5                 # out/cloth.gif\n"
        "  potentia render out/cloth.h5 -o cloth.mp4    # needs ffmpeg\n",
    )
    p.add_argument("file", type=Path, help="a trajectory file")
    p.add_argument("-o", "--output", type=Path, help="the .gif or .mp4 to write (default: beside the file)")
    p.add_argument("--frames", type=int, default=120, help="at most this many frames (default: 120)")


def cmd_render(args) -> int:
    from ..viz import render_animation

    out = args.output or args.file.with_suffix(".gif")
    if args.frames < 1:
        raise UsageError("potentia render: --frames must be >= 1")
    TrajectoryFile(args.file).close()  # a clear error for a bad file before drawing
    try:
        render_animation(args.file, out, max_frames=args.frames)
    except TrajectoryFileError:
        raise
    except ValueError as exc:  # a bad output name, or MP4 without ffmpeg
        raise UsageError(str(exc)) from None
    except OSError as exc:
        raise Failure(f"cannot write {out}: {exc.strerror or exc}") from None
    print(f"wrote {out}")
    return 0
