"""The H5MD writer and reader: round trip, half-written frames, a killed writer."""

from __future__ import annotations

import stat
import subprocess
import sys
import textwrap

import h5py
import numpy as np
import pytest
from trajectories import LiveWriter, frame_positions

from potentia.io import TrajectoryFile, TrajectoryFileError, TrajectoryWriter, load
from potentia.io.h5md import ANONYMOUS

rng = np.random.default_rng(0)
N = 7


def write(path, frames):
    w = TrajectoryWriter(path, np.ones(N), np.zeros(N, bool), {"scene": "[rope]", "dt": 0.1, "steps": 10},
                         {"springs": np.array([[0, 1], [1, 2]])})  # fmt: skip
    data = []
    for i in range(frames):
        x, v = rng.normal(size=(N, 3)), rng.normal(size=(N, 3))
        w.append(i, 0.1 * i, x, v, float(i), -float(i))
        data.append((x, v))
    return w, data


def test_round_trip(tmp_path):
    w, data = write(tmp_path / "t.h5", 4)
    w.close()
    traj = load(tmp_path / "t.h5")
    assert traj.steps.tolist() == [0, 1, 2, 3]
    assert np.array_equal(traj.positions, np.array([x for x, _ in data]))
    assert np.array_equal(traj.velocities, np.array([v for _, v in data]))
    assert np.array_equal(traj.kinetic_energy, [0.0, 1.0, 2.0, 3.0])
    with TrajectoryFile(tmp_path / "t.h5") as f:
        assert f.parameters["dt"] == 0.1 and f.scene == "[rope]"
        assert f.connectivity["springs"].tolist() == [[0, 1], [1, 2]]


def test_readable_while_being_written(tmp_path):
    w, _ = write(tmp_path / "t.h5", 2)
    with TrajectoryFile(tmp_path / "t.h5") as f:
        assert f.n_frames == 2
    w.append(2, 0.2, np.zeros((N, 3)), np.zeros((N, 3)), 0.0, 0.0)
    with TrajectoryFile(tmp_path / "t.h5") as f:
        assert f.n_frames == 3
    w.close()


def test_a_half_written_frame_is_not_counted_and_is_dropped_on_reopen(tmp_path):
    path = tmp_path / "t.h5"
    w, _ = write(path, 3)
    w.close()
    with h5py.File(path, "a") as f:  # as if the writer died between extending positions and step
        f["particles/all/position/value"].resize(4, axis=0)
    with TrajectoryFile(path) as f:
        assert f.n_frames == 3
    w = TrajectoryWriter.reopen(path)
    assert w.frames == 3 and w.last_step == 2
    w.append(3, 0.3, np.zeros((N, 3)), np.zeros((N, 3)), 0.0, 0.0)
    w.close()
    assert load(path).steps.tolist() == [0, 1, 2, 3]


def test_reopen_after_a_killed_writer_rewrites_the_file_and_keeps_every_frame(tmp_path):
    path = tmp_path / "killed.h5"
    script = textwrap.dedent(f"""
        import os, numpy as np
        from potentia.io import TrajectoryWriter
        w = TrajectoryWriter({str(path)!r}, np.ones({N}), np.zeros({N}, bool), {{"scene": "x"}})
        for i in range(5):
            w.append(i, 0.1 * i, np.full(({N}, 3), float(i)), np.zeros(({N}, 3)), 0.0, 0.0)
        os._exit(0)  # dies without closing, like SIGKILL
    """)
    subprocess.run([sys.executable, "-c", script], check=True)
    path.chmod(0o644)
    with pytest.raises(OSError, match="already open for write"):
        h5py.File(path, "r")
    with TrajectoryFile(path) as f:  # the SWMR fallback
        assert f.n_frames == 5
    w = TrajectoryWriter.reopen(path)
    w.append(5, 0.5, np.full((N, 3), 5.0), np.zeros((N, 3)), 0.0, 0.0)
    w.close()
    traj = load(path)
    assert traj.steps.tolist() == list(range(6))
    assert np.array_equal(traj.positions[:, 0, 0], np.arange(6.0))
    assert stat.S_IMODE(path.stat().st_mode) == 0o644  # the rewritten file keeps the permissions
    with h5py.File(path, "r") as f:
        assert f["particles/all/position/step"] == f["observables/kinetic_energy/step"]


def test_not_a_potentia_file(tmp_path):
    path = tmp_path / "other.h5"
    with h5py.File(path, "w") as f:
        f["x"] = 1
    with pytest.raises(TrajectoryFileError, match="not a potentia trajectory \\(missing h5md\\)"):
        TrajectoryFile(path)


def test_refresh_takes_in_frames_a_running_writer_flushes(tmp_path):
    """A reader opened while another process writes sees new frames after refresh() (SWMR)."""
    writer = LiveWriter(tmp_path / "live.h5", N, frames=4, pause_at=2)
    try:
        with TrajectoryFile(tmp_path / "live.h5") as f:
            assert f.n_frames == 2 and f.refresh() == 2
            writer.resume()
            assert f.refresh() == 4
            assert f.times.tolist() == [0.0, 0.5, 1.0, 1.5]
            assert f.kinetic_energy.tolist() == [0.0, 1.0, 2.0, 3.0]
            assert np.array_equal(f.frame(3)[0], frame_positions(3, N))
    finally:
        assert writer.finish() == 0


def test_no_user_name_is_written_unless_an_author_is_given(tmp_path, monkeypatch):
    """H5MD requires /h5md/author with a name: a neutral one by default, whatever $USER says; the given one else."""
    monkeypatch.setenv("USER", "zq_user_name_xq")
    w, _ = write(tmp_path / "t.h5", 1)
    w.close()
    with h5py.File(tmp_path / "t.h5", "r") as f:
        assert f["h5md/author"].attrs["name"] == ANONYMOUS
    assert b"zq_user_name_xq" not in (tmp_path / "t.h5").read_bytes()
    with TrajectoryWriter(tmp_path / "a.h5", np.ones(N), np.zeros(N, bool), {"scene": ""}, author="Ada Lovelace") as w:
        w.append(0, 0.0, np.zeros((N, 3)), np.zeros((N, 3)), 0.0, 0.0)
    with h5py.File(tmp_path / "a.h5", "r") as f:
        assert f["h5md/author"].attrs["name"] == "Ada Lovelace"


@pytest.mark.parametrize("author", ["", "  ", "two\nlines", 7])
def test_an_author_that_is_not_a_name_is_refused_before_anything_is_written(tmp_path, author):
    with pytest.raises(ValueError, match="author must be a name"):
        TrajectoryWriter(tmp_path / "t.h5", np.ones(N), np.zeros(N, bool), {"scene": ""}, author=author)
    assert list(tmp_path.iterdir()) == []  # no file, no temporary file, no lock file


def test_unit_attributes_are_written_for_si_numbers_only(tmp_path):
    """The writer is told whether the numbers are SI (the scene's units are not the file format's business)."""
    for si in (True, False):
        path = tmp_path / f"{si}.h5"
        with TrajectoryWriter(path, np.ones(N), np.zeros(N, bool), {"scene": ""}, si_units=si) as w:
            w.append(0, 0.0, np.zeros((N, 3)), np.zeros((N, 3)), 0.0, 0.0)
        with h5py.File(path, "r") as f:
            units = {name: f[f"{group}/value"].attrs.get("unit") for name, group in
                     [("x", "particles/all/position"), ("v", "particles/all/velocity"),
                      ("K", "observables/kinetic_energy"), ("U", "observables/potential_energy")]}  # fmt: skip
        assert units == ({"x": "m", "v": "m s-1", "K": "J", "U": "J"} if si else dict.fromkeys(units))
