"""Scenes in reduced units: ``[simulation] units = "reduced"``, and summaries that print ε and τ, not J and s."""

from __future__ import annotations

import io
import re
import sys

import h5py
import pytest

from potentia.cli import main
from potentia.cli.progress import Progress
from potentia.io import TrajectoryFile
from potentia.scenes import SceneError, load_scene, reference
from potentia.scenes.units import scene_units

#: 27 Lennard-Jones atoms in a periodic box, hot enough to cross it.
LJ = """[simulation]
{units}dt = 0.005
steps = 40
integrator = "verlet"
record_every = 8
gravity = [0.0, 0.0, 0.0]

[lattice]
kind = "sc"
cells = [3, 3, 3]
density = 0.2
temperature = 20.0

[[terms]]
type = "LennardJones"
epsilon = 1.0
sigma = 1.0
cutoff = 2.0
"""
REDUCED = 'units = "reduced"\n'
#: A number followed by an SI unit of energy or simulated time (wall times stay in seconds: "s wall time").
SI_UNIT = re.compile(r"\d (J|s)\b(?! wall time)")


def scene_file(tmp_path, units=REDUCED):
    path = tmp_path / "lj.toml"
    path.write_text(LJ.format(units=units))
    return path


def test_the_built_in_lj_scene_states_reduced_units_and_the_others_si():
    assert load_scene("lj").units == "reduced"
    assert load_scene("rope").units == "SI"


def test_a_reduced_run_prints_energies_in_epsilon_and_times_in_tau(tmp_path, capsys):
    path = scene_file(tmp_path)
    assert main(["run", str(path), "--out", str(tmp_path), "--no-preview", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert re.search(r"40 steps of 0\.005 τ with verlet in \d+\.\d\d s wall time .*, t = 0\.2 τ", out)
    assert re.search(r"energy \S+ ε -> \S+ ε \(relative drift", out)
    assert not SI_UNIT.search(out), out
    assert main(["info", str(tmp_path / "lj.h5")]) == 0
    info = capsys.readouterr().out
    assert "total mass 27 (reduced)" in info and "dt = 0.005 τ" in info and "t = 0..0.2 τ" in info
    assert re.search(r"energy +\S+ ε -> \S+ ε", info)
    assert not SI_UNIT.search(info) and " kg" not in info, info
    with TrajectoryFile(tmp_path / "lj.h5") as f:
        assert scene_units(f.scene) == "reduced"
    with h5py.File(tmp_path / "lj.h5") as h:  # no SI unit attributes on numbers that are not in SI
        assert "unit" not in h["observables/kinetic_energy/value"].attrs
        assert "unit" not in h["particles/all/position/value"].attrs


def test_pause_resume_and_the_progress_bar_speak_reduced_units_too(tmp_path, capsys, monkeypatch):
    path = scene_file(tmp_path)
    assert main(["run", str(path), "--out", str(tmp_path), "--no-preview", "--quiet", "--pause-at", "20"]) == 0
    assert "stopped at step 20 of 40 (t = 0.1 τ)" in capsys.readouterr().err
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True)  # the bar is drawn on a terminal only
    assert main(["resume", str(tmp_path / "lj.h5"), "--no-preview"]) == 0
    captured = capsys.readouterr()
    assert "resuming" in captured.out and "at step 16 of 40 (t = 0.08 τ)" in captured.out
    assert "40/40 steps  t = 0.2 τ" in captured.err
    assert not SI_UNIT.search(captured.out + captured.err)


def test_si_scenes_still_print_joules_and_seconds(tmp_path, capsys):
    path = scene_file(tmp_path, units="")
    assert main(["run", str(path), "--out", str(tmp_path), "--no-preview", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert re.search(r"40 steps of 0\.005 s with verlet .*, t = 0\.2 s", out)
    assert re.search(r"energy \S+ J -> \S+ J", out) and "ε" not in out and "τ" not in out
    assert main(["info", str(tmp_path / "lj.h5")]) == 0
    assert "total mass 27 kg" in capsys.readouterr().out
    with h5py.File(tmp_path / "lj.h5") as h:
        assert h["observables/kinetic_energy/value"].attrs["unit"] == "J"


def test_the_progress_bar_labels_time_in_the_unit_it_is_given():
    for unit in ("s", "τ"):
        stream = io.StringIO()
        bar = Progress(100, 0, 0.01, enabled=True, stream=stream, time_unit=unit)
        bar.update(50, force=True)
        assert f"50/100 steps  t = 0.5 {unit}  " in stream.getvalue()


def test_a_bad_units_value_is_refused_in_one_line(tmp_path, capsys):
    path = scene_file(tmp_path, units='units = "imperial"\n')
    with pytest.raises(SceneError, match=r"\[simulation\] units: 'imperial' is not one of SI, reduced"):
        load_scene(path)
    assert main(["run", str(path), "--out", str(tmp_path), "--no-preview", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "[simulation] units: 'imperial' is not one of SI, reduced" in err
    assert not (tmp_path / "lj.h5").exists()


def test_the_reference_lists_the_units_key():
    text = reference()
    line = next(line for line in text.splitlines() if line.strip().startswith("units"))
    assert "one of SI, reduced" in line and "default 'SI'" in line and "ε" in line
    assert text.splitlines()[0].startswith('Units are SI, as listed, unless [simulation] units = "reduced"')
