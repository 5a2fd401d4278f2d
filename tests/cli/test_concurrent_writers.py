"""One writer per trajectory: a second run or resume on a file being written is refused, and the first is unharmed."""

from __future__ import annotations

import numpy as np
from trajectories import LiveWriter, frame_positions

from potentia.cli import main
from potentia.io import TrajectoryFile, TrajectoryWriter
from potentia.io.lock import lock_path

N = 7


def _one_line_error(capsys, pattern: str) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and pattern in err[0], err
    return err[0]


def test_a_second_run_and_a_resume_are_refused_while_another_process_writes(tmp_path, capsys):
    path = tmp_path / "oscillator.h5"
    writer = LiveWriter(path, N, frames=6, pause_at=3)  # another process, 3 frames written, still writing
    try:
        line = None
        for argv in (["run", "oscillator", "--out", str(tmp_path), "--force", "--steps", "5", "--no-preview"],
                     ["resume", str(path), "--no-preview"]):  # fmt: skip
            assert main(argv) == 2
            line = _one_line_error(capsys, "another process (pid")
            assert f"pid {writer.proc.pid})" in line and "is writing this trajectory" in line
        # readers keep working while it writes
        assert main(["info", str(path)]) == 0
        assert "frames      3" in capsys.readouterr().out
        writer.resume()
    finally:
        assert writer.finish() == 0
    with TrajectoryFile(path) as f:  # the first writer's frames, all of them, unharmed
        assert f.n_frames == 6
        for i in range(6):
            assert np.array_equal(f.frame(i)[0], frame_positions(i, N))
    assert not lock_path(path).exists()  # released when the writer closed
    assert main(["run", "oscillator", "--out", str(tmp_path), "--force", "--steps", "5", "--no-preview"]) == 0


def test_the_lock_is_released_by_a_killed_writer(tmp_path, capsys):
    path = tmp_path / "oscillator.h5"
    writer = LiveWriter(path, N, frames=6, pause_at=2)
    writer.proc.kill()
    writer.proc.communicate()
    assert lock_path(path).exists()  # left behind by the kill, but no longer locked
    assert main(["run", "oscillator", "--out", str(tmp_path), "--force", "--steps", "5", "--no-preview"]) == 0
    with TrajectoryFile(path) as f:
        assert int(f.steps[-1]) == 5 and f.parameters["scene_name"] == "oscillator"
    assert not lock_path(path).exists()


def test_a_writer_in_this_process_holds_the_lock_until_closed(tmp_path):
    path = tmp_path / "t.h5"
    w = TrajectoryWriter(path, np.ones(2), np.zeros(2, bool), {"scene": ""})
    assert not path.exists()  # built under a temporary name until its first frame
    w.append(0, 0.0, np.zeros((2, 3)), np.zeros((2, 3)), 0.0, 0.0)
    assert path.exists() and lock_path(path).exists()
    w.close()
    assert not lock_path(path).exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.h5"]
