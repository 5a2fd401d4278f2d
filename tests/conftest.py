"""Settings of the whole suite, which ``make test`` runs over every core with pytest-xdist.

- Numba's cache is shared by the workers (and by the ``potentia`` processes the tests start, which
  lock it themselves): its index is read and written under a file lock, so that two workers compiling
  the same kernel at once cannot leave an index that names the other's machine code
  (:func:`potentia._compile.serialise_cache_access`).
- The fuzz tests' summary (a line per test: cases, exit codes, failures) is gathered from their reports.
- Tests that share a costly fixture run on one worker: the sweep tests share one Dask cluster
  (``tests/sweep/conftest.py``), and a module's module-scoped fixtures (the kill campaign's reference
  runs, a fuzz test's worker) are built once; ``--dist loadgroup`` keeps each group on one worker.
"""

from __future__ import annotations

import os

import pytest

_seconds = {"total": 0.0}
#: Each fuzz test's cases and summary line, from its report (``tests/fuzz/conftest.py``).
_lines: dict[str, tuple[int, str]] = {}

#: Folders and files whose tests run on one worker, as one group.
GROUPS = {"tests/sweep/": "sweep"}


def pytest_configure(config):
    from potentia._compile import serialise_cache_access

    # pytest-xdist registers the mark only when it distributes; a run in one process (-p no:xdist) knows it too
    config.addinivalue_line("markers", "xdist_group(name): run the tests of one group on one worker")

    serialise_cache_access()


def pytest_collection_modifyitems(config, items):
    for item in items:
        path = item.nodeid.split("::")[0]
        group = next((g for prefix, g in GROUPS.items() if path.startswith(prefix)), None)
        if group is None and _module_fixtures(item):
            group = path
        if group is not None:
            item.add_marker(pytest.mark.xdist_group(group))


def _module_fixtures(item) -> bool:
    """Whether the test uses a fixture that is built once per module or class (and would be built on each worker)."""
    info = getattr(item, "_fixtureinfo", None)
    if info is None:
        return False
    for name in info.names_closure:
        for definition in info.name2fixturedefs.get(name, ()):
            if definition.scope in ("module", "class", "package"):
                return True
    return False


# -- the fuzz tests' summary, printed by the process that prints the run's (the xdist controller) ------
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
