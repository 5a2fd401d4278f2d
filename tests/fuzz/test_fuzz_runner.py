"""The fuzz runner itself: forked children run Numba's parallel kernels, and crashes, hangs and stray files are seen."""

from __future__ import annotations

import math
import signal
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
from fuzz_inputs import NAMES, NUMBERS, dumps, same, values
from fuzz_runner import ESCAPE, Case, run_cases, violations, worker
from hypothesis import given, settings
from hypothesis import strategies as st

# A sheet above PARALLEL_MIN_PARTICLES (8000), so that the simulator runs the kernels on every thread.
BIG_CLOTH = """[simulation]\ndt = 0.001\nsteps = 2\nrecord_every = 1\nintegrator = "symplectic_euler"\n
[cloth]\nnx = 90\nny = 90\n"""

PROBE = """
import os, threading, numba, numpy as np
import potentia as pt
from numba.np.ufunc import parallel
before = parallel._is_initialized
n = 20000
x = np.zeros((n, 3))
x[:, 0] = np.linspace(0.0, 1.0, n)
s = pt.ParticleSystem(x, masses=1.0)
s.add(pt.Spring(np.stack([np.arange(n - 1), np.arange(1, n)], axis=1), stiffness=1.0, rest_length=0.5 / n))
numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
f = s.forces()
open("probe.txt", "w").write(f"{before} {numba.threading_layer()} {numba.get_num_threads()} "
                             f"{numba.config.NUMBA_NUM_THREADS} {threading.active_count()} "
                             f"{len(os.listdir('/proc/self/task'))} {float(np.abs(f).sum())!r}")
"""


def test_the_worker_never_starts_numbas_threading_layer():
    info = worker().warmup
    assert info["threading_started"] is False, info


def test_parallel_kernels_run_on_every_thread_in_a_forked_child():
    (r,) = run_cases([Case([], exec=PROBE, outputs=("probe.txt",))], keep=True)
    assert r.code == 0, r.stderr
    before, layer, threads, configured, python_threads, tasks, total = (
        (r.root / "n1/n2/n3/n4/probe.txt").read_text().split()
    )
    assert before == "False"  # the child started its own thread pool ...
    assert layer in ("omp", "tbb", "workqueue"), layer
    assert int(threads) == int(configured)  # ... on every core,
    # ... whose workers exist: fork copies only the calling thread, so every thread beyond the Python
    # threads was started in the child, by its first parallel kernel
    assert int(tasks) >= int(python_threads) + int(configured) - 1, (tasks, python_threads)
    assert float(total) > 0


def test_a_forked_run_gives_the_same_bits_as_a_fresh_interpreter(tmp_path):
    (tmp_path / "big.toml").write_text(BIG_CLOTH)
    argv = ["run", "big.toml", "--out", "out", "--no-preview", "--quiet"]
    fresh = subprocess.Popen([sys.executable, "-m", "potentia", *argv], cwd=tmp_path, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)  # fmt: skip
    (r,) = run_cases([Case(argv, {"big.toml": BIG_CLOTH})], keep=True)  # meanwhile
    _, err = fresh.communicate(timeout=120)
    assert fresh.returncode == 0, err
    assert r.code == 0 and not violations(r), r.stderr
    import h5py

    with h5py.File(r.root / "n1/n2/n3/n4/out/big.h5", "r") as a, h5py.File(tmp_path / "out/big.h5", "r") as b:
        xa, xb = a["particles/all/position/value"][()], b["particles/all/position/value"][()]
    assert xa.shape == xb.shape == (3, 8100, 3)
    assert np.array_equal(xa, xb)
    assert not np.array_equal(xa[0], xa[-1])  # it moved


def test_crashes_hangs_and_stray_files_are_reported():
    cases = [
        Case([], exec="import os, signal\nos.kill(os.getpid(), signal.SIGSEGV)"),
        Case([], exec="import time\ntime.sleep(60)", timeout=0.5),
        Case([], exec="open('../stray', 'w').write('x')"),
        Case([], exec="import sys\nsys.stderr.write('one\\ntwo\\n')\nraise SystemExit(2)"),
        Case([], exec="raise ValueError('boom')"),
        Case([], exec="import os\nos.remove('input.txt')", files={"input.txt": "x"}),
        Case([], exec=f"open({ESCAPE + '.h5'!r}, 'w').close()"),  # a scene named ESCAPE would write there
    ]
    crash, hang, stray, two_lines, traceback, removed, absolute = run_cases(cases)
    assert crash.signal == signal.SIGSEGV and violations(crash)
    assert hang.timed_out and violations(hang)
    assert stray.outside == ["n1/n2/n3/stray"], stray.outside
    assert violations(two_lines) == ["exit 2 with 2 lines on stderr, not one"]
    assert traceback.code == 1 and "a traceback on stderr" in violations(traceback)
    assert removed.changed == ["n1/n2/n3/n4/input.txt"]
    assert absolute.outside == [ESCAPE + ".h5"] and not Path(ESCAPE + ".h5").exists()


@settings(max_examples=60, deadline=None, derandomize=True, database=None)
@given(st.dictionaries(st.text(max_size=5), values, max_size=4), st.dictionaries(st.text(max_size=5),
       st.dictionaries(st.text(max_size=5), values, max_size=4), max_size=3))  # fmt: skip
def test_the_toml_writer_round_trips(top, tables):
    doc = {**{k: v for k, v in top.items() if not isinstance(v, dict)}, **tables}
    assert same(tomllib.loads(dumps(doc)), doc)


def test_the_value_pools_are_toml():
    doc = {"a": {"n": NAMES, "v": [x for x in NUMBERS if not (isinstance(x, float) and math.isnan(x))]}}
    assert same(tomllib.loads(dumps(doc)), doc)
