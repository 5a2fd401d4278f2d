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

import pytest

_seconds = {"total": 0.0}
#: Each fuzz test's summary line, as its report carries it (under pytest-xdist the tallies live in the
#: workers, and only the reports reach the process that prints the summary).
_lines: dict[str, str] = {}


@pytest.fixture(autouse=True)
def _report_the_tally(request):
    from fuzz_inputs import Tally

    yield
    tally = Tally.all.get(request.node.name)
    if tally is not None and tally.examples:
        request.node.user_properties.append(("potentia-fuzz", (tally.cases, tally.line())))


def pytest_runtest_logreport(report):
    if "fuzz/" in report.nodeid:  # setup, call and teardown of the fuzz tests
        _seconds["total"] += report.duration
    for key, value in report.user_properties:
        if key == "potentia-fuzz":
            _lines[report.nodeid] = value


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    from fuzz_inputs import LONG

    if not _lines:
        return
    lines = [line for _, line in _lines.values()]
    total = sum(cases for cases, _ in _lines.values())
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
