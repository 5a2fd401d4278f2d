"""One member, run in this process as a worker runs it: an ordinary run, resumed bit for bit, failing in one line."""

from __future__ import annotations

import numpy as np
import pytest

import potentia as pt
from potentia.cli import main
from potentia.io import TrajectoryFile
from potentia.scenes import builtin_text, load_scene
from potentia.sweep.members import expand
from potentia.sweep.run import RESULT, MemberRun, read_result, run_member

FIELDS = ("times", "steps", "positions", "velocities", "kinetic_energy", "potential_energy")
BASE = load_scene("rope")


def member_run(out, vary, steps=120, stop_file=None, seeds=1, index=0):
    member = expand(BASE.text, BASE.label, vary, seeds=seeds)[index]
    return MemberRun(member, str(out), BASE.label, str(BASE.base_dir), {"steps": steps}, False, stop_file)


def stop_after(monkeypatch, stop, frames: int) -> None:
    """The sweep's stop file appears once ``frames`` frames are on disk, and the member looks for it before every
    frame (a watcher thread polling the file raced a member that finished first on a loaded machine)."""
    from potentia.sweep import run as member_module

    append = member_module.append

    def append_then_stop(writer, sim):
        append(writer, sim)
        if writer.frames >= frames:
            stop.touch()

    monkeypatch.setattr(member_module, "append", append_then_stop)
    monkeypatch.setattr(member_module, "STOP_POLL", 0.0)


def same(a, b):
    return all(np.array_equal(getattr(a, f), getattr(b, f)) for f in FIELDS)


def test_a_member_is_an_ordinary_run_with_its_overrides_recorded(tmp_path, capsys):
    run = member_run(tmp_path / "sweep", {"rope.stiffness": [500.0]}, seeds=2, index=1)
    row = run_member(run)
    assert row["status"] == "done" and row["reason"] == "" and row["steps"] == 120 and row["resumed_from"] == 0
    path = tmp_path / "sweep" / "rope.stiffness=500.0_seed=1" / "rope.h5"
    scene_file = tmp_path / "member.toml"
    scene_file.write_text(run.member.text)  # the member's scene, run as any scene is
    assert main(["run", str(scene_file), "--steps", "120", "--out", str(tmp_path / "direct"), "--no-preview",
                 "--quiet"]) == 0  # fmt: skip
    assert same(pt.load(path), pt.load(tmp_path / "direct" / "rope.h5"))
    with TrajectoryFile(path) as f:
        p = f.parameters
        assert p["sweep_member"] == "rope.stiffness=500.0_seed=1" and p["seed"] == 1 and p["steps"] == 120
        assert p["sweep_overrides"] == '{"rope.stiffness" = 500.0, seed = 1}'
        assert "stiffness = 500.0" in f.scene
        x = f.frame(-1)[0]
        assert row["kinetic_energy"] == f.kinetic_energy[-1] and row["potential_energy"] == f.potential_energy[-1]
        assert row["bbox_min_z"] == x[:, 2].min() and row["bbox_max_x"] == x[:, 0].max()
    assert main(["resume", str(path)]) == 0  # an ordinary file for the other commands too
    assert "already complete" in capsys.readouterr().out
    assert read_result(run)["status"] == "done"


def test_the_stretch_column_is_the_largest_spring_stretch_of_every_frame(tmp_path):
    row = run_member(member_run(tmp_path, {"rope.stiffness": [300.0]}, steps=200))
    traj = pt.load(tmp_path / "rope.stiffness=300.0_seed=0" / "rope.h5")
    with TrajectoryFile(tmp_path / "rope.stiffness=300.0_seed=0" / "rope.h5") as f:
        pairs = f.connectivity["springs"]
    rest = 1.2 / 39  # the rope's rest length over its 39 segments
    lengths = np.linalg.norm(traj.positions[:, pairs[:, 0]] - traj.positions[:, pairs[:, 1]], axis=-1)
    assert row["max_stretch"] == pytest.approx((lengths / rest - 1).max(), rel=1e-12)
    assert row["max_stretch"] > (lengths[-1] / rest - 1).max()  # the largest is not in the last frame


def test_an_interrupted_member_resumes_bit_identically(tmp_path, monkeypatch):
    whole = member_run(tmp_path / "one", {"rope.stiffness": [800.0]}, steps=600)
    assert run_member(whole)["status"] == "done"
    stop = tmp_path / "stop"
    halves = member_run(tmp_path / "two", {"rope.stiffness": [800.0]}, steps=600, stop_file=str(stop))
    path = halves.folder / "rope.h5"
    stop_after(monkeypatch, stop, 20)
    first = run_member(halves)
    monkeypatch.undo()
    assert first["status"] == "stopped" and 0 < first["steps"] < 600, first
    assert not (halves.folder / RESULT).exists() and read_result(halves) is None
    stop.unlink()
    second = run_member(halves)
    assert second["status"] == "done" and second["resumed_from"] == first["steps"] - first["steps"] % 4, second
    assert same(pt.load(path), pt.load(whole.folder / "rope.h5"))
    assert second["max_stretch"] == run_member(whole)["max_stretch"]  # over the frames of both attempts


def test_a_bad_value_fails_the_member_in_one_line(tmp_path):
    row = run_member(member_run(tmp_path, {"rope.points": [-3]}))
    assert row["status"] == "failed" and "\n" not in row["reason"]
    assert row["reason"] == "built-in scene rope: [rope] points: must be >= 2, got -3"
    assert np.isnan(row["total_energy"])


def test_a_blow_up_fails_the_member_and_keeps_its_frames(tmp_path):
    run = member_run(tmp_path, {"simulation.integrator": ["explicit_euler"], "simulation.dt": [0.02]}, steps=400)
    row = run_member(run)
    assert row["status"] == "failed" and "non-finite" in row["reason"] and "Frames recorded so far" in row["reason"]
    assert "\n" not in row["reason"]
    with TrajectoryFile(run.folder / "rope.h5") as f:
        assert 0 < f.n_frames < 101 and row["steps"] == f.steps[-1] > 0 and row["time"] == f.times[-1]
    assert read_result(run) is None  # a failed member runs again when the sweep does


def test_a_complete_member_is_reported_without_running(tmp_path):
    run = member_run(tmp_path, {"rope.stiffness": [500.0]})
    first = run_member(run)
    before = (run.folder / "rope.h5").read_bytes()
    (run.folder / RESULT).unlink()  # as when a worker dies between the last frame and the result
    again = run_member(run)
    assert (run.folder / "rope.h5").read_bytes() == before
    for key in ("status", "steps", "time", "kinetic_energy", "max_stretch", "bbox_min_z"):
        assert again[key] == first[key], key


def test_a_file_of_another_run_is_left_alone(tmp_path):
    assert run_member(member_run(tmp_path, {"rope.stiffness": [500.0]}, steps=40))["status"] == "done"
    before = (tmp_path / "rope.stiffness=500.0_seed=0" / "rope.h5").read_bytes()
    row = run_member(member_run(tmp_path, {"rope.stiffness": [500.0]}, steps=80))
    assert row["status"] == "failed" and "holds another run (its steps differs" in row["reason"]
    assert (tmp_path / "rope.stiffness=500.0_seed=0" / "rope.h5").read_bytes() == before


def test_a_folder_that_cannot_be_written_fails_the_member(tmp_path):
    (tmp_path / "file").write_text("")
    row = run_member(member_run(tmp_path / "file", {"rope.stiffness": [500.0]}))
    assert row["status"] == "failed" and "\n" not in row["reason"] and "file" in row["reason"]


def test_previews_are_drawn_as_potentia_run_draws_them(tmp_path):
    member = expand(builtin_text("oscillator"), "built-in scene oscillator", {"simulation.dt": [0.01]})[0]
    run = MemberRun(member, str(tmp_path), "built-in scene oscillator", str(BASE.base_dir), {"steps": 20}, True)
    assert run_member(run)["status"] == "done"
    assert (run.folder / "oscillator.gif").is_file() and (run.folder / "oscillator_energy.png").is_file()


#: 256 Lennard-Jones atoms in their periodic box: atoms wrap, and neighbour lists are rebuilt.
LIQUID = """[scene]\nname = "liquid"\n[simulation]\nunits = "reduced"\ndt = 0.005\nintegrator = "verlet"
record_every = 10\ngravity = [0.0, 0.0, 0.0]\n[lattice]\ncells = [4, 4, 4]\ntemperature = 1.44\n[[terms]]
type = "LennardJones"\n"""


def test_an_interrupted_periodic_member_resumes_with_its_image_counts(tmp_path, monkeypatch):
    def liquid(out, stop_file=None):
        member = expand(LIQUID, "liquid.toml", {"terms.0.epsilon": [1.0]})[0]
        return MemberRun(member, str(out), "liquid.toml", str(tmp_path), {"steps": 200}, False, stop_file)

    whole = liquid(tmp_path / "one")
    assert run_member(whole)["status"] == "done"
    stop = tmp_path / "stop"
    halves = liquid(tmp_path / "two", str(stop))
    stop_after(monkeypatch, stop, 9)
    assert run_member(halves)["status"] == "stopped"
    monkeypatch.undo()
    stop.unlink()
    assert run_member(halves)["resumed_from"] == 80
    with TrajectoryFile(whole.folder / "liquid.h5") as a, TrajectoryFile(halves.folder / "liquid.h5") as b:
        assert a.n_frames == b.n_frames == 21 and np.abs(a.images(-1)).sum() > 0
        for i in range(a.n_frames):
            assert np.array_equal(a.images(i), b.images(i)), i
            assert np.array_equal(a.unwrapped(i), b.unwrapped(i)), i
    assert same(pt.load(halves.folder / "liquid.h5"), pt.load(whole.folder / "liquid.h5"))
