"""The recording settings of a scene: the default frame rate, an explicit interval, and the storage precision."""

from __future__ import annotations

from pathlib import Path

import pytest

from potentia.cli import main
from potentia.io import TrajectoryFile
from potentia.scenes import SceneError, reference, scene_from_text
from potentia.scenes.scene import FRAME_RATE, record_interval

ROPE = "[rope]\npoints = 4\n"


def scene(simulation: str, overrides: dict | None = None):
    return scene_from_text(f"[simulation]\n{simulation}\n{ROPE}", label="s.toml", base_dir=Path.cwd(),
                           overrides=overrides)  # fmt: skip


@pytest.mark.parametrize("dt, every", [(1 / 240, 4), (1e-3, 17), (0.1, 1), (1 / 60, 1), (1 / 120, 2), (1e-4, 167)])
def test_without_record_every_a_scene_records_60_frames_per_simulated_second(dt, every):
    assert FRAME_RATE == 60
    assert record_interval(dt) == every
    assert scene(f"dt = {dt!r}\nsteps = 10").record_every == every


def test_an_explicit_record_every_wins_over_the_frame_rate_and_the_override_over_both():
    assert scene("dt = 0.001\nrecord_every = 3").record_every == 3
    assert scene("dt = 0.001\nrecord_every = 3", {"record_every": 5}).record_every == 5
    assert scene("dt = 0.001", {"record_every": 1}).record_every == 1
    assert scene("dt = 0.001", {"record_every": None}).record_every == 17  # an option not given: the default


def test_the_reference_says_what_the_defaults_are():
    text = reference()
    line = next(line for line in text.splitlines() if line.strip().startswith("record_every"))
    assert "default 60 frames per simulated second" in line and "round(1 / (60 dt))" in line
    line = next(line for line in text.splitlines() if line.strip().startswith("precision"))
    assert "one of float64, float32" in line and "default 'float64'" in line


def test_precision_defaults_to_float64_and_a_bad_value_is_refused_in_one_line():
    assert scene("dt = 0.01").precision == "float64"
    assert scene('dt = 0.01\nprecision = "float32"').precision == "float32"
    assert scene('dt = 0.01\nprecision = "float32"', {"precision": "float64"}).precision == "float64"
    for bad in ('"float16"', '"f32"', "32"):
        with pytest.raises(SceneError) as err:
            scene(f"dt = 0.01\nprecision = {bad}")
        message = str(err.value)
        assert "\n" not in message and message.startswith("s.toml: [simulation] precision: ")
        assert "is not one of float64, float32" in message


def test_run_stores_the_resolved_interval_and_resume_reads_it(tmp_path, capsys):
    (tmp_path / "s.toml").write_text(f"[simulation]\ndt = 0.001\nsteps = 40\n\n{ROPE}")
    assert main(["run", str(tmp_path / "s.toml"), "--out", str(tmp_path / "a"), "--no-preview", "--quiet"]) == 0
    with TrajectoryFile(tmp_path / "a" / "s.h5") as f:
        assert f.parameters["record_every"] == 17 and f.steps.tolist() == [0, 17, 34, 40]
    args = ["run", str(tmp_path / "s.toml"), "--out", str(tmp_path / "b"), "--no-preview", "--quiet"]
    assert main([*args, "--pause-at", "20"]) == 0
    assert main(["resume", str(tmp_path / "b" / "s.h5"), "--quiet", "--no-preview"]) == 0
    with TrajectoryFile(tmp_path / "b" / "s.h5") as f:
        assert f.parameters["record_every"] == 17 and f.steps.tolist() == [0, 17, 34, 40]
    assert main([*args[:3], str(tmp_path / "c"), "--no-preview", "--quiet", "--record-every", "10"]) == 0
    with TrajectoryFile(tmp_path / "c" / "s.h5") as f:
        assert f.parameters["record_every"] == 10 and f.steps.tolist() == [0, 10, 20, 30, 40]


def test_run_refuses_a_bad_precision_in_one_line(tmp_path, capsys):
    (tmp_path / "s.toml").write_text(f'[simulation]\ndt = 0.01\nsteps = 2\nprecision = "float16"\n\n{ROPE}')
    assert main(["run", str(tmp_path / "s.toml"), "--out", str(tmp_path), "--no-preview"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "[simulation] precision: 'float16' is not one of float64, float32" in err
    assert main(["run", "rope", "--precision", "float16", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--precision" in err and "float16" in err
    assert not list(tmp_path.glob("*.h5"))
