"""The recorded motion a fit reads: H5MD files, Trajectories and arrays, their frame grid, and bad recordings."""

from __future__ import annotations

import numpy as np
import pytest

import potentia as pt
from potentia.fitting import Recording, read_recording
from potentia.io import TrajectoryFileError, TrajectoryWriter


def _chain() -> pt.ParticleSystem:
    x = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.2, 0.0, 0.0]])
    s = pt.ParticleSystem(x, masses=1e-3, fixed=[0])
    s.add(pt.Spring([[0, 1], [1, 2]], 50.0, 0.01))
    s.add(pt.Gravity())
    return s


def _record(path, dt: float, every: int, steps: int, parameters: dict | None = None):
    """Run the chain for ``steps`` steps, writing a frame every ``every`` steps and the last, as runs do."""
    s = _chain()
    sim = pt.Simulator(s, dt)
    out = [s.x.copy()]
    with TrajectoryWriter(path, s.masses, s.fixed, {"dt": dt} if parameters is None else parameters) as w:
        w.append(0, 0.0, s.x, s.v, s.kinetic_energy(), s.potential_energy())
        while sim.step_count < steps:
            sim.step(min(every, steps - sim.step_count))
            w.append(sim.step_count, sim.time, s.x, s.v, s.kinetic_energy(), s.potential_energy())
            out.append(s.x.copy())
    return np.array(out)


def test_a_file_gives_its_positions_dt_and_frame_grid(tmp_path):
    recorded = _record(tmp_path / "r.h5", 1e-3, 4, 18)  # frames at steps 0, 4, ..., 16 and the last, 18
    rec = read_recording(tmp_path / "r.h5")
    assert rec.dt == 1e-3 and rec.particles == 3 and len(rec.positions) == 6
    np.testing.assert_array_equal(rec.positions, recorded)
    grid = rec.on_grid(rec.dt)
    assert grid.every == 4 and grid.frames == 4 and grid.dropped == 1  # step 18 is off the grid of 4
    np.testing.assert_array_equal(grid.positions, recorded[:5])
    # a fit stepping half the step counts twice the steps between the same frames
    assert rec.on_grid(5e-4).every == 8


def test_a_file_without_dt_is_counted_in_its_steps(tmp_path):
    _record(tmp_path / "r.h5", 2e-3, 3, 9, parameters={})
    rec = read_recording(str(tmp_path / "r.h5"))
    assert rec.dt == pytest.approx(2e-3, rel=1e-12)
    assert rec.on_grid(rec.dt).every == 3


def test_a_trajectory_and_an_array():
    sim = pt.Simulator(_chain(), 1e-3)
    traj = sim.run(10, 5)
    rec = read_recording(traj)
    assert rec.dt == pytest.approx(1e-3) and rec.on_grid(1e-3).every == 5 and rec.frames == 2
    arr = read_recording(traj.positions.tolist())
    assert arr.times is None and arr.dt is None
    assert arr.on_grid(1e-3, every=5).every == 5
    assert read_recording(arr) is arr


@pytest.mark.parametrize(
    ("trajectory", "message"),
    [
        (np.zeros((1, 3, 3)), r"holds 1 frame\(s\); a fit needs the initial state and at least one frame after it"),
        (np.zeros((4, 3)), r"must hold positions of shape \(F, n, 3\), got \(4, 3\)"),
        (np.full((2, 3, 3), np.nan), r"holds a non-finite position \(frame 0, particle 0\)"),
        ("no such.h5", r"no such file"),
        (object(), r"trajectory must be an H5MD file, a potentia.Trajectory or an \(F, n, 3\) array"),
    ],
)
def test_bad_recordings_are_named(trajectory, message):
    with pytest.raises((ValueError, TrajectoryFileError), match=message):
        read_recording(trajectory)


def test_frames_off_the_step_are_refused():
    times = np.array([0.0, 0.0025, 0.005])
    rec = Recording(np.zeros((3, 1, 3)), None, None, times, "the file")
    with pytest.raises(ValueError, match=r"0.0025 s apart, not a whole number of steps of dt = 0.001 s"):
        rec.on_grid(1e-3)
    with pytest.raises(ValueError, match=r"every: 3 steps of dt = 0.00125 s is not the 0.0025 s between"):
        rec.on_grid(1.25e-3, every=3)
    with pytest.raises(ValueError, match=r"has no frame times; give every="):
        Recording(np.zeros((3, 1, 3)), None, None, None, "the array").on_grid(1e-3)
    with pytest.raises(ValueError, match=r"every must be an integer >= 1"):
        Recording(np.zeros((3, 1, 3)), None, None, None, "the array").on_grid(1e-3, every=0)


def test_a_recording_must_start_at_t_0():
    traj = pt.Simulator(_chain(), 1e-3).run(4, 2)
    traj.times = traj.times + 1.0
    with pytest.raises(ValueError, match=r"is at t = 1 s; a fit simulates from t = 0"):
        read_recording(traj)
