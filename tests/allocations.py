"""Allocations of a block of code, in Python and in compiled code, measured in a fresh interpreter.

- ``peak``: tracemalloc's peak, the bytes of NumPy's arrays and of compiled code's arrays alive at
  once (Numba's runtime allocates through CPython's raw allocator, which tracemalloc traces, on every
  thread).
- ``compiled``: the number of allocations compiled code made (Numba's runtime statistics), whatever
  their size and however briefly they lived (many small arrays never raise the peak).

tracemalloc sees every thread of the process, so a test runner's own threads (a pytest-xdist worker's,
a Dask cluster's or a viewer's left by earlier tests) would be counted too: :func:`in_child` runs the
measurement in a new interpreter that has none.
"""

from __future__ import annotations

import inspect
import json
import os
import subprocess
import sys
import tracemalloc
from contextlib import contextmanager
from pathlib import Path

from numba.core.runtime import _nrt_python as nrt


@contextmanager
def allocations():
    """Measures the block: the dict it yields gets ``peak`` (bytes) and ``compiled`` (count) when it ends."""
    seen = {}
    enabled = nrt.memsys_stats_enabled()
    nrt.memsys_enable_stats()
    before = nrt.memsys_get_stats_alloc()
    tracemalloc.start()
    try:
        yield seen
    finally:
        _, seen["peak"] = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        seen["compiled"] = nrt.memsys_get_stats_alloc() - before
        if not enabled:
            nrt.memsys_disable_stats()


_CHILD = """
import importlib.util, json, sys
spec = importlib.util.spec_from_file_location("measured", sys.argv[1])
module = importlib.util.module_from_spec(spec)
spec.loader.exec_module(module)
print(json.dumps(getattr(module, sys.argv[2])(*json.loads(sys.argv[3]))))
"""


def in_child(function, *args):
    """``function(*args)`` called in a fresh interpreter; its result, which must be JSON.

    ``function`` is a module-level function of a test file; the file is loaded anew in the child.
    """
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(Path(__file__).parent),
                                                                     os.environ.get("PYTHONPATH")]))}  # fmt: skip
    r = subprocess.run([sys.executable, "-c", _CHILD, inspect.getfile(function), function.__name__, json.dumps(args)],
                       capture_output=True, text=True, env=env, timeout=600)  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:]
    return json.loads(r.stdout.splitlines()[-1])
