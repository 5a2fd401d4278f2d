"""What every command of the ``potentia`` command line shares: its errors, exit codes, parsers and warnings."""

from __future__ import annotations

import argparse
import contextlib
import sys
import warnings
from collections.abc import Callable, Iterator

from .._text import one_line
from ..runs import Failure

__all__ = ["EXIT_BAD_INPUT", "EXIT_BUG", "EXIT_DONE", "EXIT_FAILED", "EXIT_INTERRUPTED", "Failure", "UsageError"]


class UsageError(ValueError):
    """A mistake on the command line (reported in one line, exit code 2)."""


#: Exit codes, as the README documents them.
EXIT_DONE, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_BUG, EXIT_INTERRUPTED = 0, 1, 2, 70, 130

#: ``command(name, help, epilog)``: a subparser of ``potentia``, as :func:`potentia.cli.build_parser` makes them.
Command = Callable[[str, str, str], argparse.ArgumentParser]


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (a :class:`UsageError`), with no usage dump."""

    def error(self, message):
        raise UsageError(f"{self.prog}: {message} (see {self.prog} --help)")


def formatter(prog: str) -> argparse.HelpFormatter:
    """The help layout of every command: descriptions and examples as written."""
    return argparse.RawDescriptionHelpFormatter(prog, max_help_position=32)


@contextlib.contextmanager
def shown_warnings(stream=None) -> Iterator[None]:
    """Within: each warning shown once, as one line ``potentia: warning: MESSAGE`` on ``stream`` (stderr).

    A warning says something the user may act on (the strand solver's fallback to the general
    solve, say), so none is silenced here; the same text is shown once however often it is raised.
    Warnings meant for developers stay hidden, as Python hides them by default (deprecations,
    import and resource warnings).
    """
    seen: set[str] = set()

    def show(message, category, filename, lineno, file=None, line=None) -> None:
        text = one_line(message)
        if text not in seen:
            seen.add(text)
            print(f"potentia: warning: {text}", file=stream or sys.stderr, flush=True)

    with warnings.catch_warnings():
        warnings.simplefilter("default")  # whatever filters the caller's process set (pytest, -W)
        for category in (DeprecationWarning, PendingDeprecationWarning, ImportWarning, ResourceWarning):
            warnings.filterwarnings("ignore", category=category)
        warnings.showwarning = show
        yield
