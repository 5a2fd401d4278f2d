"""The ``potentia`` command: run scenes, resume, render, inspect and check them, and fit them to recordings.

One module per command (:mod:`.run`, :mod:`.resume`, :mod:`.render`, :mod:`.export`, :mod:`.view`,
:mod:`.info`, :mod:`.check`, :mod:`.scenes`, :mod:`.scene`, :mod:`.sweep`, :mod:`.fit`), each with its
``add_parser`` and its ``cmd_*``; here, the parser of them all and :func:`main`, which turns every
error into one line and an exit code. The commands parse and print: a run's lock, writer and
simulator belong to :mod:`potentia.runs`.
"""

from __future__ import annotations

import argparse
import os
import sys
import traceback

import numpy as np

from .. import __version__
from .._compile import watch_compilation
from .._text import one_line
from ..io import TrajectoryFileError
from ..scenes import SceneError
from . import check, export, fit, info, render, resume, run, scene, scenes, sweep, view
from .common import (
    EXIT_BAD_INPUT,
    EXIT_BUG,
    EXIT_DONE,
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    Failure,
    Parser,
    UsageError,
    formatter,
    shown_warnings,
)

__all__ = ["COMMANDS", "EXIT_BAD_INPUT", "EXIT_BUG", "EXIT_DONE", "EXIT_FAILED", "EXIT_INTERRUPTED", "Failure",
           "UsageError", "build_parser", "main"]  # fmt: skip

#: The command modules, in the order ``potentia --help`` lists them.
_MODULES = (run, resume, render, export, view, info, check, scenes, scene, sweep, fit)

#: What each command runs: ``COMMANDS[name](args)`` returns the exit code.
COMMANDS = {
    "run": run.cmd_run, "resume": resume.cmd_resume, "render": render.cmd_render, "export": export.cmd_export,
    "view": view.cmd_view, "info": info.cmd_info, "check": check.cmd_check, "scenes": scenes.cmd_scenes,
    "scene": scene.cmd_scene, "sweep": sweep.cmd_sweep, "fit": fit.cmd_fit,
}  # fmt: skip


def build_parser() -> argparse.ArgumentParser:
    """The parser of ``potentia`` and all its commands (their errors are :class:`UsageError`, in one line)."""
    parser = Parser(
        prog="potentia",
        formatter_class=formatter,
        description="Particle systems from potential functions and their exact derivatives.",
        epilog="examples:\n  potentia run                 # the default hair scene into out/\n"
        "  potentia scenes\n  potentia scene rope > my_rope.toml\n  potentia run my_rope.toml --duration 5\n"
        "  potentia info out/rope.h5\n\n'potentia COMMAND --help' describes each command.",
    )
    parser.add_argument("--version", action="version", version=f"potentia {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)

    def command(name, help, epilog):
        return sub.add_parser(name, help=help, description=help, epilog="examples:\n" + epilog,
                              formatter_class=formatter)  # fmt: skip

    for module in _MODULES:
        module.add_parser(command)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``potentia`` console script; returns the exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        if args.command is None:
            parser.print_help()
            return 0
        # NumPy's floating-point warnings (overflow, invalid value) are known and harmless here: trouble
        # in the user's numbers shows up as the non-finite values that validation and the simulator report
        # in one line, and the warnings would only add lines. Every other warning is shown, once, in one line.
        watch_compilation(sys.stderr if sys.stderr.isatty() else None)  # says so once when kernels compile
        with np.errstate(all="ignore"), shown_warnings():
            return COMMANDS[args.command](args)
    except (UsageError, SceneError, TrajectoryFileError) as exc:
        print(f"potentia: error: {one_line(exc)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except Failure as exc:
        print(f"potentia: error: {one_line(exc)}", file=sys.stderr)
        return EXIT_FAILED
    except MemoryError:
        print("potentia: error: out of memory: the scene or file needs more memory than this machine has",
              file=sys.stderr)  # fmt: skip
        return EXIT_FAILED
    except KeyboardInterrupt:
        print("potentia: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # the reader of the output went away (potentia info ... | head)
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_DONE
    except Exception:
        traceback.print_exc()
        print(
            "potentia: this is a bug in potentia, not a mistake in your input. Please report it with the "
            "command you ran and the traceback above.",
            file=sys.stderr,
        )
        return EXIT_BUG
