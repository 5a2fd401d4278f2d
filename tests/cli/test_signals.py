"""Real processes: SIGKILL leaves a readable file, SIGINT/SIGTERM close it and say how to resume."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

import potentia as pt
from potentia.io import TrajectoryFile, TrajectoryFileError, load
from potentia.scenes import load_scene


def potentia(*args, cwd):
    return subprocess.Popen([sys.executable, "-m", "potentia", *args], cwd=cwd, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)  # fmt: skip


def wait_for_frames(path, count, proc, timeout=120.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        assert proc.poll() is None, proc.communicate()
        if path.exists():
            try:
                with TrajectoryFile(path) as f:
                    if f.n_frames >= count:
                        return f.n_frames
            except (TrajectoryFileError, OSError):
                pass  # the writer is still creating it
        time.sleep(0.05)
    raise AssertionError("the run wrote too few frames in time")


def test_sigkill_leaves_a_file_with_every_flushed_frame_and_resume_continues_it(tmp_path):
    path = tmp_path / "out" / "cloth.h5"
    proc = potentia("run", "cloth", "--steps", "100000", "--record-every", "1", "--out", "out", "--quiet",
                    "--no-preview", cwd=tmp_path)  # fmt: skip
    seen = wait_for_frames(path, 5, proc)
    proc.kill()
    proc.communicate()
    with TrajectoryFile(path) as f:
        assert f.n_frames >= seen
        assert f.steps.tolist() == list(range(f.n_frames))
        assert np.all(np.isfinite(f.frame(-1)[0]))
        killed_frames = f.n_frames
    # resume (for a few more steps) after the kill: the file is rewritten cleanly, then extended
    pause = killed_frames + 5
    resumed = subprocess.run([sys.executable, "-m", "potentia", "resume", str(path), "--pause-at", str(pause),
                              "--quiet", "--no-preview"], capture_output=True, text=True)  # fmt: skip
    assert resumed.returncode == 0, resumed.stderr
    got = load(path)
    assert got.steps.tolist() == list(range(pause + 1))
    scene = load_scene("cloth", {"steps": 100000, "record_every": 1})
    expected = pt.Simulator(scene.system, scene.dt, scene.integrator).run(pause)
    assert np.array_equal(got.positions, expected.positions)
    assert np.array_equal(got.velocities, expected.velocities)


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_sigint_and_sigterm_close_the_file_cleanly_and_say_how_to_resume(tmp_path, sig, code):
    path = tmp_path / "out" / "rope.h5"
    proc = potentia("run", "rope", "--steps", "1000000", "--record-every", "2", "--out", "out", "--no-preview",
                    cwd=tmp_path)  # fmt: skip
    wait_for_frames(path, 3, proc)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == code
    assert f"{signal.Signals(sig).name}: stopped at step" in err
    assert "Continue with: potentia resume out/rope.h5" in err
    assert "Traceback" not in err
    with h5py.File(path, "r") as f:  # closed cleanly: opens without the SWMR fallback
        assert f["particles/all/position/value"].shape[0] >= 3


def test_console_script_reports_bad_input_in_one_line_with_exit_code_2(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[rope]\nstifness = 10.0\n")
    result = subprocess.run([sys.executable, "-m", "potentia", "run", str(bad), "--out", str(tmp_path / "o")],
                            capture_output=True, text=True)  # fmt: skip
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "did you mean 'stiffness'" in lines[0]
    assert not (tmp_path / "o").exists()


def test_progress_bar_on_a_terminal_and_not_otherwise(tmp_path):
    import os
    import pty

    master, slave = pty.openpty()
    proc = subprocess.Popen([sys.executable, "-m", "potentia", "run", "rope", "--steps", "400", "--out", "o1",
                             "--no-preview"], cwd=tmp_path, stdout=subprocess.PIPE, stderr=slave)  # fmt: skip
    os.close(slave)
    chunks = []
    while True:
        try:
            data = os.read(master, 4096)
        except OSError:
            break
        if not data:
            break
        chunks.append(data)
    proc.wait(timeout=60)
    os.close(master)
    bar = b"".join(chunks).decode()
    assert proc.returncode == 0
    assert "400/400 steps" in bar and "steps/s" in bar and "ETA" in bar and "t = 2 s" in bar
    quiet = subprocess.run([sys.executable, "-m", "potentia", "run", "rope", "--steps", "40", "--out", "o2",
                            "--no-preview"], cwd=tmp_path, capture_output=True, text=True)  # fmt: skip
    assert quiet.returncode == 0 and quiet.stderr == ""  # stderr is not a terminal: no bar
