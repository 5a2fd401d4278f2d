"""Property-based fuzz tests of the ``potentia`` command line (scenes, .hair models, trajectory files).

Bounded (the default, part of ``make test``; derandomized, so the same cases every run)::

    .venv/bin/python -m pytest tests/fuzz -q

Long (random, 40 times the examples; POTENTIA_FUZZ_FACTOR changes the factor, POTENTIA_FUZZ_LOG
appends the summary lines to a file)::

    POTENTIA_FUZZ=long .venv/bin/python -m pytest tests/fuzz -q

Each test runs all its examples and then fails once, listing every class of contract violation with
its smallest reproducer. The summary at the end of the run has one line per test: examples, cases,
the cost per case, the exit codes seen and the failures. The runner: ``tests/fuzz_runner.py``; the
inputs and the settings: ``tests/fuzz_inputs.py``.
"""

from __future__ import annotations

import os

_seconds = {"total": 0.0}


def pytest_runtest_logreport(report):
    if "fuzz/" in report.nodeid:  # setup, call and teardown of the fuzz tests
        _seconds["total"] += report.duration


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    from fuzz_inputs import LONG, Tally

    tallies = [t for t in Tally.all.values() if t.examples]
    if not tallies:
        return
    lines = [t.line() for t in tallies]
    total = sum(t.cases for t in tallies)
    lines.append(
        f"fuzz total: {total} cases, the fuzz tests took {_seconds['total']:.1f} s ({'long' if LONG else 'bounded'} mode)"
    )
    terminalreporter.section("potentia fuzz")
    for line in lines:
        terminalreporter.write_line(line)
    path = os.environ.get("POTENTIA_FUZZ_LOG")
    if path:
        with open(path, "a") as fh:
            fh.write("\n".join(lines) + "\n")
