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

import pytest


@pytest.fixture(autouse=True)
def _report_the_tally(request):
    """The test's summary line goes with its report: under pytest-xdist the tallies live in the workers, and
    only the reports reach the process that prints the summary (``tests/conftest.py``)."""
    from fuzz_inputs import Tally

    yield
    tally = Tally.all.get(request.node.name)
    if tally is not None and tally.examples:
        request.node.user_properties.append(("potentia-fuzz", (tally.cases, tally.line())))
