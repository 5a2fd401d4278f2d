"""The potentia command, in process: every built-in scene, round trip, resume, inspection."""

from __future__ import annotations

import re

import numpy as np
import pytest

import potentia as pt
from potentia.cli import COMMANDS, main
from potentia.io import TrajectoryFile, load
from potentia.scenes import builtin_names, load_scene


@pytest.mark.parametrize("name", builtin_names())
def test_every_built_in_scene_runs_from_the_command_line(name, tmp_path, capsys):
    assert main(["run", name, "--steps", "6", "--record-every", "2", "--out", str(tmp_path), "--no-preview"]) == 0
    out = capsys.readouterr().out
    assert f"{name}:" in out and "6 steps of" in out and "energy" in out and f"{name}.h5" in out
    traj = load(tmp_path / f"{name}.h5")
    assert traj.steps.tolist() == [0, 2, 4, 6]
    assert np.all(np.isfinite(traj.positions))


def test_run_writes_a_preview_and_an_energy_plot(tmp_path, capsys):
    assert main(["run", "rope", "--steps", "8", "--record-every", "1", "--out", str(tmp_path)]) == 0
    from PIL import Image

    with Image.open(tmp_path / "rope.gif") as gif:
        assert gif.n_frames == 9
    with Image.open(tmp_path / "rope_energy.png") as png:
        assert png.size[0] > 300
    assert "rope.gif" in capsys.readouterr().out


def test_round_trip_equals_the_in_memory_run(tmp_path):
    assert main(["run", "oscillator", "--steps", "300", "--record-every", "10", "--out", str(tmp_path),
                 "--no-preview", "--quiet"]) == 0  # fmt: skip
    scene = load_scene("oscillator", {"steps": 300, "record_every": 10})
    expected = pt.Simulator(scene.system, scene.dt, scene.integrator).run(300, record_every=10)
    got = pt.load(tmp_path / "oscillator.h5")
    for field in ("times", "steps", "positions", "velocities", "kinetic_energy", "potential_energy"):
        assert np.array_equal(getattr(got, field), getattr(expected, field)), field


def test_resume_after_a_pause_is_bit_identical_to_one_run(tmp_path, capsys):
    one, two = tmp_path / "one", tmp_path / "two"
    common = ["--steps", "90", "--record-every", "4", "--no-preview", "--quiet"]
    assert main(["run", "hair", "--out", str(one), *common]) == 0
    assert main(["run", "hair", "--out", str(two), "--pause-at", "45", *common]) == 0
    err = capsys.readouterr().err
    assert "stopped at step 45 of 90" in err and f"potentia resume {two / 'hair.h5'}" in err
    with TrajectoryFile(two / "hair.h5") as f:
        assert f.steps[-1] == 44  # resume restarts from the last recorded frame
    assert main(["info", str(two / "hair.h5")]) == 0
    assert "incomplete: 44 of 90 steps" in capsys.readouterr().out
    assert main(["resume", str(two / "hair.h5"), "--quiet", "--no-preview"]) == 0
    a, b = load(one / "hair.h5"), load(two / "hair.h5")
    assert a.steps.tolist() == b.steps.tolist() == [*range(0, 90, 4), 90]
    for field in ("times", "positions", "velocities", "kinetic_energy", "potential_energy"):
        assert np.array_equal(getattr(a, field), getattr(b, field)), field
    assert main(["resume", str(two / "hair.h5")]) == 0
    assert "already complete" in capsys.readouterr().out


def test_resume_of_a_float32_file_is_bit_identical_to_one_float32_run(tmp_path, capsys):
    one, two, exact = tmp_path / "one", tmp_path / "two", tmp_path / "exact"
    common = ["--steps", "90", "--record-every", "4", "--no-preview", "--quiet"]
    assert main(["run", "hair", "--out", str(one), "--precision", "float32", *common]) == 0
    assert main(["run", "hair", "--out", str(two), "--precision", "float32", "--pause-at", "45", *common]) == 0
    assert main(["run", "hair", "--out", str(exact), *common]) == 0
    with TrajectoryFile(two / "hair.h5") as f:
        assert f.steps[-1] == 44 and f.precision == "float32" and f.parameters["precision"] == "float32"
    assert main(["resume", str(two / "hair.h5"), "--quiet", "--no-preview"]) == 0
    with TrajectoryFile(two / "hair.h5") as f:
        assert f.precision == "float32"  # continued in float32
    a, b, c = load(one / "hair.h5"), load(two / "hair.h5"), load(exact / "hair.h5")
    assert a.steps.tolist() == b.steps.tolist() == [*range(0, 90, 4), 90]
    for field in ("times", "positions", "velocities", "kinetic_energy", "potential_energy"):
        assert np.array_equal(getattr(a, field), getattr(b, field)), field
    for field in ("positions", "velocities"):  # the float64 run's frames, rounded
        assert np.array_equal(getattr(a, field), getattr(c, field).astype(np.float32).astype(np.float64)), field
    for field in ("times", "kinetic_energy", "potential_energy"):  # not rounded: the run itself is float64
        assert np.array_equal(getattr(a, field), getattr(c, field)), field
    capsys.readouterr()
    assert main(["info", str(two / "hair.h5")]) == 0
    assert "stored as float32, the last frame also in float64" in capsys.readouterr().out


#: 27 atoms in a periodic box under drag, hot enough to cross it twice within the run.
PERIODIC = """[scene]\nname = "box"\n[simulation]\ndt = 0.005\nsteps = 120\nintegrator = "verlet"\nrecord_every = 8
gravity = [0.0, 0.0, 0.0]\ndrag = 0.5\n[lattice]\nkind = "sc"\ncells = [3, 3, 3]\ndensity = 0.2\ntemperature = 100.0
"""


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_resume_of_a_periodic_run_restores_its_image_counts_bit_for_bit(tmp_path, capsys, precision):
    scene = tmp_path / "box.toml"
    scene.write_text(PERIODIC)
    one, two = tmp_path / "one", tmp_path / "two"
    common = [str(scene), "--no-preview", "--quiet", "--precision", precision]
    assert main(["run", "--out", str(one), *common]) == 0
    assert main(["run", "--out", str(two), "--pause-at", "61", *common]) == 0
    with TrajectoryFile(two / "box.h5") as f:
        assert f.steps[-1] == 56 and f.images(-1).any()  # resume has image counts to restore
    assert main(["resume", str(two / "box.h5"), "--quiet", "--no-preview"]) == 0
    with TrajectoryFile(one / "box.h5") as a, TrajectoryFile(two / "box.h5") as b:
        assert a.steps.tolist() == b.steps.tolist() == [*range(0, 120, 8), 120]
        for i in range(a.n_frames):
            for x, y in zip(a.frame(i), b.frame(i), strict=True):
                assert np.array_equal(x, y), i
            assert np.array_equal(a.images(i), b.images(i)), i
        assert np.abs(a.images(-1)).max() >= 2  # particles went round, after the pause too
        box = " × ".join(f"{e:.6g}" for e in a.box)
        assert np.array_equal(a.kinetic_energy, b.kinetic_energy)
        assert np.array_equal(a.potential_energy, b.potential_energy)
    capsys.readouterr()
    assert main(["info", str(two / "box.h5")]) == 0
    assert f"  box         a periodic box of {box}, image counts kept per frame\n" in capsys.readouterr().out


#: 256 Lennard-Jones atoms melting in their box: neighbour lists rebuilt, forces reused across wraps.
LIQUID = """[scene]\nname = "liquid"\n[simulation]\nunits = "reduced"\ndt = 0.005\nsteps = 160\nintegrator = "verlet"
record_every = 16\ngravity = [0.0, 0.0, 0.0]\n[lattice]\ncells = [4, 4, 4]\ntemperature = 1.44\n[[terms]]
type = "LennardJones"\n"""


def test_resume_of_a_lennard_jones_liquid_is_bit_identical(tmp_path):
    """The run restarts its terms at every frame, so the resumed run's fresh neighbour list is the run's own."""
    scene = tmp_path / "liquid.toml"
    scene.write_text(LIQUID)
    one, two = tmp_path / "one", tmp_path / "two"
    common = [str(scene), "--no-preview", "--quiet"]
    assert main(["run", "--out", str(one), *common]) == 0
    assert main(["run", "--out", str(two), "--pause-at", "90", *common]) == 0
    assert main(["resume", str(two / "liquid.h5"), "--quiet", "--no-preview"]) == 0
    with TrajectoryFile(one / "liquid.h5") as a, TrajectoryFile(two / "liquid.h5") as b:
        assert a.steps.tolist() == b.steps.tolist() == list(range(0, 161, 16))
        assert np.abs(a.images(-1)).sum() > 0  # atoms crossed the faces
        for i in range(a.n_frames):
            for x, y in zip(a.frame(i), b.frame(i), strict=True):
                assert np.array_equal(x, y), i
            assert np.array_equal(a.images(i), b.images(i)), i
        assert np.array_equal(a.potential_energy, b.potential_energy)


def test_resume_refuses_a_file_whose_box_the_scene_no_longer_builds(tmp_path, capsys):
    import h5py

    scene = tmp_path / "box.toml"
    scene.write_text(PERIODIC)
    assert main(["run", str(scene), "--out", str(tmp_path), "--no-preview", "--quiet", "--pause-at", "20"]) == 0
    with h5py.File(tmp_path / "box.h5", "a") as h:
        h["particles/all/box/edges"][0] = 6.0
    capsys.readouterr()
    assert main(["resume", str(tmp_path / "box.h5"), "--quiet", "--no-preview"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "the scene now builds a periodic box of 5.12993 × 5.12993 × 5.12993, the " \
        "file holds a periodic box of 6 × 5.12993 × 5.12993" in err  # fmt: skip


def test_run_says_its_wall_time_and_speed(tmp_path, capsys):
    assert main(["run", "rope", "--steps", "8", "--out", str(tmp_path), "--no-preview", "--quiet"]) == 0
    line = next(line for line in capsys.readouterr().out.splitlines() if "steps of" in line)
    assert re.search(r"8 steps of 0.005 s with implicit_euler in \d+\.\d\d s wall time \([\d,]+ steps/s\)", line)
    args = ["run", "rope", "--steps", "8", "--out", str(tmp_path / "p"), "--no-preview", "--quiet", "--pause-at", "5"]
    assert main(args) == 0
    assert re.search(r"paused: .* after 5 steps in \d+\.\d\d s wall time \([\d,]+ steps/s\)", capsys.readouterr().err)


def test_trajectory_file_layout_is_h5md(tmp_path):
    import h5py

    main(["run", "cloth", "--steps", "2", "--record-every", "1", "--out", str(tmp_path), "--no-preview", "--quiet"])
    with h5py.File(tmp_path / "cloth.h5", "r") as f:
        assert tuple(f["h5md"].attrs["version"]) == (1, 1)
        assert f["h5md/creator"].attrs["name"] == "potentia"
        assert f["particles/all/position/value"].shape == (3, 900, 3)
        assert f["particles/all/velocity/step"][:].tolist() == [0, 1, 2]
        assert f["observables/kinetic_energy/value"].shape == (3,)
        assert f["particles/all/position/step"] == f["observables/potential_energy/step"]  # shared (hard link)
        assert f["connectivity/grid"].shape == (30, 30)
        assert f["connectivity/springs"].shape[1] == 2
        assert "[cloth]" in f["parameters/potentia/scene"][()].decode()
        assert f["parameters/potentia"].attrs["potentia_version"] == pt.__version__


def test_frames_are_read_one_at_a_time(tmp_path):
    main(["run", "rope", "--steps", "12", "--record-every", "3", "--out", str(tmp_path), "--no-preview"])
    whole = load(tmp_path / "rope.h5")
    with TrajectoryFile(tmp_path / "rope.h5") as f:
        seen = list(f.frames(1, None, 2))
        assert [t for t, _, _ in seen] == list(whole.times[1::2])
        assert all(np.array_equal(x, whole.positions[i]) for (_, x, _), i in zip(seen, range(1, 5, 2), strict=True))
        x, v = f.frame(-1)
        assert np.array_equal(v, whole.velocities[-1])
        with pytest.raises(IndexError, match="frame 5 out of range"):
            f.frame(5)


def test_scenes_scene_and_reference(capsys):
    assert main(["scenes"]) == 0
    out = capsys.readouterr().out
    for name in builtin_names():
        assert name in out
    assert main(["scene", "rope"]) == 0
    text = capsys.readouterr().out
    assert "[rope]" in text and "stiffness" in text
    assert main(["scene", "--reference"]) == 0
    ref = capsys.readouterr().out
    assert "[simulation]" in ref and "dt" in ref and "[s]" in ref and "N/m" in ref


def test_a_printed_scene_runs_as_a_file(tmp_path, capsys):
    main(["scene", "cloth"])
    path = tmp_path / "my_cloth.toml"
    path.write_text(capsys.readouterr().out.replace("nx = 30", "nx = 10"))
    assert main(["run", str(path), "--steps", "3", "--out", str(tmp_path), "--no-preview"]) == 0
    assert load(tmp_path / "cloth.h5").positions.shape[1] == 300


def test_check_passes_built_in_scenes(capsys):
    assert main(["check", "rope"]) == 0
    out = capsys.readouterr().out
    assert "initial state" in out and "perturbed state" in out and "all terms pass" in out


def test_check_exits_1_when_a_term_fails(tmp_path, capsys, monkeypatch):
    from potentia.terms import _bend_kernels

    original = _bend_kernels.bend_blocks

    def wrong(*args):  # a deliberately broken Jacobian: the blocks are the last argument
        original(*args)
        args[-1][...] *= 1.5

    monkeypatch.setattr(_bend_kernels, "bend_blocks", wrong)
    assert main(["check", "rope"]) == 1
    captured = capsys.readouterr()
    assert "FAIL" in captured.out and "BendSpring" in captured.out
    err = captured.err.strip().splitlines()
    assert len(err) == 1 and "rope: derivative check failed for BendSpring (initial state)" in err[0], err


def test_every_command_has_help_with_examples(capsys):
    for command in COMMANDS:
        with pytest.raises(SystemExit) as exit_:
            main([command, "--help"])
        assert exit_.value.code == 0
        assert "examples:" in capsys.readouterr().out


def test_render_from_a_file(tmp_path, capsys):
    main(["run", "orbit", "--steps", "40", "--out", str(tmp_path), "--no-preview"])
    out = tmp_path / "preview.gif"
    assert main(["render", str(tmp_path / "orbit.h5"), "-o", str(out), "--frames", "5"]) == 0
    from PIL import Image

    with Image.open(out) as gif:
        assert gif.n_frames == 3  # 40 steps / 20 per record + 1 frames, fewer than asked
