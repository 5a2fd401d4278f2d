"""``potentia scene``: a built-in scene as TOML, or the reference of the format."""

from __future__ import annotations

import sys

from ..scenes import builtin_text, reference
from .common import Command, UsageError


def add_parser(command: Command) -> None:
    """Add the ``scene`` command."""
    p = command(
        "scene",
        "print a built-in scene as TOML, a starting point for your own",
        "  potentia scene rope > my_rope.toml\n  potentia scene --reference   # every key, default and unit\n",
    )
    p.add_argument("name", nargs="?", help="a built-in scene name")
    p.add_argument("--reference", action="store_true", help="list every table and key of the format")


def cmd_scene(args) -> int:
    if args.reference:
        print(reference())
        return 0
    if not args.name:
        raise UsageError("potentia scene: name a built-in scene (see potentia scenes), or pass --reference")
    sys.stdout.write(builtin_text(args.name))
    return 0
