"""SIGKILL at each line of a float32 frame's write: the file opens, and resume completes it bit for bit.

A float32 file's frames cannot restart a run exactly; its float64 checkpoint (two slots, frame i in slot
i % 2) does. A real ``python -m potentia run --precision float32`` is killed (the driver of
``tests/kill_campaign.py``) when a line of ``TrajectoryWriter.append`` is reached in its third frame, from
the checkpoint's writes to the flush and the return; then ``potentia resume`` must give the same file,
bit for bit, as one uninterrupted float32 run.
"""

from __future__ import annotations

import signal
import subprocess
import sys

import numpy as np
import pytest
from kill_campaign import FIELDS, LINE_KILL_DRIVER, append_line_runs, function_lines

from potentia.cli import main
from potentia.io import TrajectoryFile, load

APPEND = "potentia.io.h5md.writer:TrajectoryWriter.append"
ARGS = ["run", "rope", "--steps", "24", "--record-every", "4", "--precision", "float32", "--out", "out", "--quiet",
        "--no-preview"]  # fmt: skip


def _kill_points() -> list[tuple[int, int]]:
    """(line, hit) for each line of append from the checkpoint's writes to the flush, and 0 (its return):
    the hit is the line's first run in the third frame (a loop's lines run more than once per frame)."""
    runs, lines = append_line_runs(precision="float32")
    return [(line, 2 * runs[line] + 1) for line in function_lines(APPEND) if line in lines or line == 0]


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    folder = tmp_path_factory.mktemp("reference")
    assert main([*ARGS[:-3], str(folder), *ARGS[-2:]]) == 0
    return load(folder / "rope.h5")


@pytest.mark.parametrize("line, hit", _kill_points(), ids=lambda v: str(v))
def test_a_float32_run_killed_in_a_frame_resumes_bit_for_bit(tmp_path, reference, line, hit):
    killed = subprocess.run([sys.executable, "-c", LINE_KILL_DRIVER, APPEND, str(line), str(hit), *ARGS],
                            cwd=tmp_path, capture_output=True, text=True, timeout=300)  # fmt: skip
    assert killed.returncode == -signal.SIGKILL, killed.stderr
    path = tmp_path / "out" / "rope.h5"
    with TrajectoryFile(path) as f:
        got, n = f.to_trajectory(), f.n_frames
        assert f.precision == "float32" and n in (2, 3)
    for name in FIELDS:
        assert np.array_equal(getattr(got, name), getattr(reference, name)[:n]), name
    resumed = subprocess.run([sys.executable, "-m", "potentia", "resume", "out/rope.h5", "--quiet", "--no-preview"],
                             cwd=tmp_path, capture_output=True, text=True, timeout=300)  # fmt: skip
    assert resumed.returncode == 0, resumed.stderr
    done = load(path)
    for name in FIELDS:
        assert np.array_equal(getattr(done, name), getattr(reference, name)), name
