"""``potentia export``: a trajectory as USD, VTK or ``.hair`` files."""

from __future__ import annotations

from pathlib import Path

from ..io.exports import FORMATS, ExportError, export
from ..runs import Failure
from .common import Command, UsageError


def add_parser(command: Command) -> None:
    """Add the ``export`` command."""
    p = command(
        "export",
        "export a trajectory to USD (Blender, Houdini), VTK (ParaView) or .hair files",
        "  potentia export out/hair.h5 --format usd             # out/hair.usdc\n"
        "  potentia export out/cloth.h5 --format vtk --frames ::5 # out/cloth.pvd + out/cloth/*.vtp\n"
        "  potentia export out/hair.h5 --format hair -o frames    # frames/hair_000000.hair ...\n",
    )
    p.add_argument("file", type=Path, help="a trajectory file")
    p.add_argument("--format", required=True, choices=FORMATS, help="usd, vtk or hair")
    p.add_argument("-o", "--output", type=Path, help="the .usd/.usda/.usdc, the .pvd, or the folder of .hair files "
                   "(default: beside the trajectory)")  # fmt: skip
    p.add_argument("--frames", metavar="A:B:STEP", help="frames to export, Python slice rules (default: all)")
    p.add_argument("--width", type=float, help="drawn width of strands and points in metres "
                   "(default: 0.2%% of the scene's extent)")  # fmt: skip
    p.add_argument("--fps", type=float, help="USD: time codes per second (default: the trajectory's frame rate; "
                   "24 for Blender at its default frame rate)")  # fmt: skip
    p.add_argument("--unwrap", action="store_true", help="a periodic box's positions as never wrapped into it, so "
                   "that strands across its faces are drawn whole (default: as stored, in the box)")  # fmt: skip
    p.add_argument("--force", action="store_true", help="replace an existing export")


def cmd_export(args) -> int:
    try:
        written = export(args.file, args.format, args.output, frames=args.frames, width=args.width, fps=args.fps,
                         force=args.force, unwrap=args.unwrap)  # fmt: skip
    except ExportError as exc:
        raise UsageError(str(exc)) from None
    except OSError as exc:
        raise Failure(f"cannot write the export: {exc.strerror or exc}") from None
    print(f"wrote {written}")
    return 0
