"""``potentia scenes``: the built-in scenes, one line each."""

from __future__ import annotations

import tomllib

from ..scenes import builtin_names, builtin_text
from .common import Command


def add_parser(command: Command) -> None:
    """Add the ``scenes`` command."""
    command("scenes", "list the built-in scenes", "  potentia scenes\n")


def cmd_scenes(args) -> int:
    for name in builtin_names():
        description = tomllib.loads(builtin_text(name)).get("scene", {}).get("description", "")
        print(f"{name:<12} {description}")
    return 0
