"""``.. potentia-cli::``: the reference of the ``potentia`` command, generated from its argparse parser.

Without an argument the directive writes the top-level command and every subcommand, each under a
title of its own (usage, description, arguments and examples); with command names (``run resume``)
those commands only. The text comes from ``potentia.cli.build_parser``, the parser the console
script runs, so the page lists what the command accepts.
"""

from __future__ import annotations

import argparse
import os
from contextlib import contextmanager

from potentia import cli

from . import GeneratedDirective
from ._rst import escape, list_table, literal, title

#: The width usage lines are wrapped to on the page.
WIDTH = 76


@contextmanager
def _columns(width: int):
    old = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = str(width)
    try:
        yield
    finally:
        if old is None:
            del os.environ["COLUMNS"]
        else:
            os.environ["COLUMNS"] = old


def subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    """The subparsers of ``parser``, by name, in the order ``--help`` lists them."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def _usage(parser: argparse.ArgumentParser) -> str:
    with _columns(WIDTH):
        return parser.format_usage().strip()


def _help(parser: argparse.ArgumentParser, action: argparse.Action) -> str:
    formatter = parser._get_formatter()
    text = formatter._expand_help(action) if action.help else ""
    if action.choices and not isinstance(action, argparse._SubParsersAction) and "{" not in (action.metavar or ""):
        text += ("; " if text else "") + "one of " + ", ".join(str(c) for c in action.choices)
    return text


def _names(action: argparse.Action) -> str:
    if not action.option_strings:
        return literal(action.metavar or action.dest)
    metavar = ""
    if action.nargs != 0:
        shown = action.metavar or action.dest.upper()
        metavar = " " + (" ".join(shown) if isinstance(shown, tuple) else shown)
    return ", ".join(literal(o + metavar) for o in action.option_strings)


def arguments_lines(parser: argparse.ArgumentParser) -> list[str]:
    """The list-table of a parser's arguments and options (help and version left out)."""
    rows = []
    for action in parser._actions:
        if isinstance(action, argparse._HelpAction | argparse._SubParsersAction):
            continue
        rows.append([_names(action), escape(_help(parser, action)) or "—"])
    return list_table(["argument", "meaning"], rows, widths=[30, 70]) if rows else []


def _literal_block(text: str, language: str = "text") -> list[str]:
    return [f".. code-block:: {language}", ""] + ["   " + line for line in text.splitlines()] + [""]


def command_lines(name: str, parser: argparse.ArgumentParser) -> list[str]:
    """Usage, description, arguments and examples of one command (untitled)."""
    out = _literal_block(_usage(parser))
    if parser.description:
        out += [escape(parser.description), ""]
    out += arguments_lines(parser)
    epilog = (parser.epilog or "").removeprefix("examples:\n").strip("\n")
    if epilog:
        out += ["Examples:", ""] + _literal_block(epilog)
    return out


def cli_rst(names: list[str] | None = None, underline: str = "~") -> list[str]:
    """The reference of the given commands (the whole ``potentia`` command when None), as reStructuredText."""
    parser = cli.build_parser()
    commands = subcommands(parser)
    if names is not None:
        unknown = [n for n in names if n not in commands]
        if unknown:
            raise ValueError(f"potentia-cli: unknown command {unknown[0]!r}; known: {', '.join(commands)}")
        out = []
        for name in names:
            out += command_lines(name, commands[name])
        return out
    out = command_lines("potentia", parser)
    for name, sub in commands.items():
        out += title(f"potentia {name}", underline) + command_lines(name, sub)
    return out


class CliDirective(GeneratedDirective):
    """``.. potentia-cli:: [COMMAND ...]``: the command line's reference (every command, titled, by default)."""

    generate = staticmethod(cli_rst)

    def depends_on(self) -> list[str]:
        return [m.__file__ for m in cli._MODULES] + [cli.__file__]
