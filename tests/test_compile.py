"""Compilation: seen only when it happens (not on a cache load), said once, timed apart from stepping; the cache locked."""

from __future__ import annotations

import io
import os
import subprocess
import sys
import textwrap
import time

import numpy as np
from numba import njit

from potentia import _compile
from potentia._compile import NOTICE, CompileWatch
from potentia.cli.progress import Progress


def fresh_kernel():
    """A function Numba has never compiled (a new one each call)."""

    @njit
    def kernel(x):
        return x * 2.0 + 1.0

    return kernel


def test_a_compilation_is_seen_timed_and_said_once():
    out = io.StringIO()
    with CompileWatch(out) as watch:
        a, b = fresh_kernel(), fresh_kernel()
        a(1.0)
        a(2.0)  # compiled already
        b(np.ones(3))
    assert watch.compilations == 2 and watch.seconds > 0
    assert out.getvalue() == NOTICE + "\n"
    fresh_kernel()(1.0)  # after the watch
    assert watch.compilations == 2


MODULE = """
from numba import njit

@njit(cache=True)
def cached(x):
    return x * 3.0 - 1.0
"""

LOAD = """
import sys
sys.path.insert(0, sys.argv[1])
from potentia._compile import CompileWatch, serialise_cache_access
serialise_cache_access()
import cachedmod
print("ready", flush=True)
with CompileWatch() as watch:
    assert cachedmod.cached(2.0) == 5.0
print(watch.compilations)
"""


def test_a_load_from_the_cache_is_not_a_compilation(tmp_path):
    (tmp_path / "cachedmod.py").write_text(MODULE)

    def compilations():
        r = subprocess.run([sys.executable, "-c", LOAD, str(tmp_path)], capture_output=True, text=True, check=True)
        return int(r.stdout.split()[-1])

    assert compilations() == 1  # compiled, and saved
    assert compilations() == 0  # loaded


def test_the_cache_is_locked_while_another_process_holds_it(tmp_path):
    import fcntl

    (tmp_path / "cachedmod.py").write_text(MODULE)
    cache = tmp_path / "__pycache__"
    cache.mkdir()
    fd = os.open(cache / ".potentia-cache.lock", os.O_RDWR | os.O_CREAT)
    fcntl.flock(fd, fcntl.LOCK_EX)
    try:
        child = subprocess.Popen([sys.executable, "-c", LOAD, str(tmp_path)], stdout=subprocess.PIPE, text=True)
        assert child.stdout.readline() == "ready\n"  # imported: about to look in the cache
        time.sleep(3)  # far longer than compiling and saving this function takes
        assert child.poll() is None, "the child read or wrote the cache while it was locked"
        assert not list(cache.glob("*.nbi")), "the child wrote an index while the cache was locked"
    finally:
        os.close(fd)
    out, _ = child.communicate(timeout=120)
    assert child.returncode == 0 and int(out) == 1, out
    assert list(cache.glob("*.nbi"))


def test_the_progress_rate_leaves_compilation_out(monkeypatch):
    compiled = {"s": 0.0}
    monkeypatch.setattr("potentia.cli.progress.compile_seconds", lambda: compiled["s"])
    progress = Progress(100, 0, 0.01, enabled=False)
    assert "compiling" not in progress.timing(10)
    time.sleep(0.3)
    compiled["s"] = 0.25  # of the 0.3 s, 0.25 s compiling
    text = progress.timing(10)
    assert text.endswith(", after 0.2 s compiling kernels once") or text.endswith(
        ", after 0.3 s compiling kernels once"
    )
    wall = float(text.split()[1])
    assert 0.04 <= wall < 0.25, text


def test_the_watch_of_the_command_line_counts_real_compilations():
    watch = _compile.watch_compilation(None)
    before = _compile.compile_seconds()
    fresh_kernel()(3.0)
    assert _compile.compile_seconds() > before and watch is _compile.watch_compilation(None)


def test_the_command_line_says_once_on_a_terminal_that_it_compiles():
    """A command that compiles twice prints the notice once on a terminal's stderr, and nothing elsewhere."""
    code = textwrap.dedent("""
        import io, sys
        from numba import njit
        import potentia.cli as cli

        class Terminal(io.StringIO):
            def isatty(self):
                return %s

        def compiles_twice(args):
            for k in (1.0, 2.0):
                njit(lambda x: x + k)(1.0)
            return 0

        cli.COMMANDS["scenes"] = compiles_twice
        err, sys.stderr = sys.stderr, Terminal()
        code = cli.main(["scenes"])
        text, sys.stderr = sys.stderr.getvalue(), err
        print(repr(text))
        sys.exit(code)
    """)
    for tty, expected in ((True, NOTICE + "\n"), (False, "")):
        r = subprocess.run([sys.executable, "-c", code % tty], capture_output=True, text=True, check=True)
        assert r.stdout.strip() == repr(expected), r.stdout


def test_the_warm_up_runs_a_built_in_scene_through_the_command_line(tmp_path):
    from potentia import warmup
    from potentia.io import TrajectoryFile

    warmup.warm("oscillator", tmp_path)  # compiles what is not cached yet, loads the rest
    with TrajectoryFile(tmp_path / "oscillator" / "oscillator.h5") as f:
        assert list(f.steps) == [0, 1, 2]
    assert warmup.warm("oscillator", tmp_path) == (0.0, 0)  # everything it needs is compiled now
    grouped = [name for group in warmup.GROUPS for name in group]
    assert len(grouped) == len(set(grouped))  # disjoint
