"""float32 trajectories: frames rounded from float64, half the size, and an exact float64 checkpoint for resume."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from potentia.io import TrajectoryFile, TrajectoryFileError, TrajectoryWriter, load
from potentia.io.h5md import CHECKPOINT

N = 7


def frames(count, n=N, seed=0):
    rng = np.random.default_rng(seed)
    return [(rng.normal(size=(n, 3)), rng.normal(size=(n, 3))) for _ in range(count)]


def write(path, data, precision, n=N):
    with TrajectoryWriter(path, np.ones(n), np.zeros(n, bool), {"scene": "[rope]"}, precision=precision) as w:
        assert w.precision == precision
        for i, (x, v) in enumerate(data):
            w.append(2 * i, 0.1 * i, x, v, float(i), -float(i))


def test_float32_frames_are_the_float64_frames_rounded_and_read_back_as_float64(tmp_path):
    data = frames(5)
    write(tmp_path / "64.h5", data, "float64")
    write(tmp_path / "32.h5", data, "float32")
    a, b = load(tmp_path / "64.h5"), load(tmp_path / "32.h5")
    assert b.positions.dtype == b.velocities.dtype == np.float64
    assert np.array_equal(a.positions, np.array([x for x, _ in data]))
    assert np.array_equal(b.positions, a.positions.astype(np.float32).astype(np.float64))
    assert np.array_equal(b.velocities, a.velocities.astype(np.float32).astype(np.float64))
    assert not np.array_equal(a.positions, b.positions)
    for name in ("steps", "times", "kinetic_energy", "potential_energy"):  # not rounded
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    with TrajectoryFile(tmp_path / "32.h5") as f:
        assert f.precision == "float32"
        x, v = f.frame(-1)
        assert x.dtype == np.float64 and np.array_equal(x, data[-1][0].astype(np.float32))
        step, x, v = f.last_state()  # the exact state of the last frame
        assert step == 8 and np.array_equal(x, data[-1][0]) and np.array_equal(v, data[-1][1])
    with TrajectoryFile(tmp_path / "64.h5") as f:
        assert f.precision == "float64"
        step, x, v = f.last_state()
        assert step == 8 and np.array_equal(x, data[-1][0])
    with h5py.File(tmp_path / "64.h5", "r") as f:
        assert CHECKPOINT not in f  # float64 frames are exact: no checkpoint


def test_a_float32_file_is_about_half_the_size(tmp_path):
    n, count = 20_000, 40
    x = np.random.default_rng(1).normal(size=(n, 3))
    for precision in ("float64", "float32"):
        write(tmp_path / f"{precision}.h5", [(x, x)] * count, precision, n=n)
    ratio = (tmp_path / "float32.h5").stat().st_size / (tmp_path / "float64.h5").stat().st_size
    # frames of half the bytes, plus the checkpoint: two float64 states, as much as 4 float32 frames
    assert 0.45 < ratio < 0.5 + 2.5 / count, ratio


def test_a_bad_precision_is_refused(tmp_path):
    with pytest.raises(ValueError, match="precision must be one of float64, float32, got 'float16'"):
        TrajectoryWriter(tmp_path / "t.h5", np.ones(N), np.zeros(N, bool), {}, precision="float16")
    assert not list(tmp_path.iterdir())


def test_reopen_continues_in_float32_and_keeps_the_checkpoint(tmp_path):
    path = tmp_path / "t.h5"
    data = frames(5)
    write(path, data[:3], "float32")
    w = TrajectoryWriter.reopen(path)
    assert w.precision == "float32" and w.frames == 3
    for i in (3, 4):
        w.append(2 * i, 0.1 * i, *data[i], float(i), -float(i))
    w.close()
    write(tmp_path / "one.h5", data, "float32")
    a, b = load(path), load(tmp_path / "one.h5")
    assert all(np.array_equal(getattr(a, k), getattr(b, k)) for k in ("positions", "velocities", "steps", "times"))
    with TrajectoryFile(path) as f:
        step, x, v = f.last_state()
        assert step == 8 and np.array_equal(x, data[4][0]) and np.array_equal(v, data[4][1])


def test_a_frame_half_written_when_the_writer_died_leaves_the_previous_exact_state(tmp_path):
    """Frame i writes the checkpoint's slot i % 2 before it counts: a writer killed in frame 3 leaves slot 0,
    frame 2's, whole, however far it got with slot 1."""
    path = tmp_path / "t.h5"
    data = frames(3)
    write(path, data, "float32")
    with h5py.File(path, "r+") as f:
        ck = f[CHECKPOINT]
        ck["position"][1] = np.nan  # frame 3 got into its slot, its tag, and its positions, not its step
        ck["step"][1] = 6
        f["particles/all/position/value"].resize(4, axis=0)
    with TrajectoryFile(path) as f:
        assert f.n_frames == 3
        step, x, v = f.last_state()
        assert step == 4 and np.array_equal(x, data[2][0]) and np.array_equal(v, data[2][1])
    w = TrajectoryWriter.reopen(path)  # drops the half frame; frame 3 again, into slot 1
    w.append(6, 0.3, data[0][0], data[0][1], 0.0, 0.0)
    w.close()
    with TrajectoryFile(path) as f:
        step, x, v = f.last_state()
        assert f.n_frames == 4 and step == 6 and np.array_equal(x, data[0][0])


@pytest.mark.parametrize("damage, message", [
    (lambda f: f.__delitem__(CHECKPOINT), "holds no float64 copy of the last one"),
    (lambda f: f[CHECKPOINT].__delitem__("step"), "checkpoint/step is missing"),
    (lambda f: f[CHECKPOINT]["step"].__setitem__(0, 99), r"does not hold the last frame \(step 4\)"),
    (lambda f: f[CHECKPOINT]["velocity"].__setitem__(0, 1.0), r"does not hold the last frame"),
    (lambda f: (f[CHECKPOINT].__delitem__("position"), f[CHECKPOINT].create_dataset("position", data=np.zeros(3))),
     r"checkpoint/position is float64 \(3,\), not as potentia writes it for 7 particles"),
], ids=["no checkpoint", "no step", "another step", "other values", "wrong shape"])  # fmt: skip
def test_a_damaged_checkpoint_is_refused_for_resume_but_the_frames_still_read(tmp_path, damage, message):
    path = tmp_path / "t.h5"
    write(path, frames(3), "float32")
    with h5py.File(path, "r+") as f:
        damage(f)
    with TrajectoryFile(path) as f:
        assert f.n_frames == 3 and f.frame(2)[0].dtype == np.float64
        with pytest.raises(TrajectoryFileError, match=message):
            f.last_state()


@pytest.mark.parametrize("dtypes", [("f2", "f2"), ("f4", "f8"), ("f8", "f4"), ("i4", "i4")])
def test_positions_and_velocities_must_be_both_float64_or_both_float32(tmp_path, dtypes):
    path = tmp_path / "t.h5"
    write(path, frames(2), "float64")
    with h5py.File(path, "r+") as f:
        for name, dtype in zip(("position", "velocity"), dtypes, strict=True):
            old = f[f"particles/all/{name}/value"][()]
            del f[f"particles/all/{name}/value"]
            f.create_dataset(f"particles/all/{name}/value", data=old.astype(dtype), maxshape=(None, N, 3))
    with pytest.raises(TrajectoryFileError, match="inconsistent file"):
        TrajectoryFile(path)
    with pytest.raises(TrajectoryFileError, match="inconsistent file"):
        TrajectoryWriter.reopen(path)
