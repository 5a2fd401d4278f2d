"""``potentia fit`` refuses bad input in one line naming the argument, with exit code 2, before any simulation."""

from __future__ import annotations

import re

import pytest
from refit_strand import BOB, SCENE, record

from potentia.cli import main


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("fit_command")
    (folder / "strand.toml").write_text(SCENE)
    (folder / "rk4.toml").write_text(SCENE.replace("[simulation]", '[simulation]\nintegrator = "rk4"'))
    (folder / "coarse.toml").write_text(SCENE.replace("dt = 1e-05", "dt = 3e-05"))
    (folder / "short.toml").write_text(SCENE.replace("points = 16", "points = 12"))
    (folder / "per_element.toml").write_text(SCENE.replace(
        'material = { young_modulus = 3900000000.0, damping_ratio = 0.1 }', "stiffness = 1000.0"))  # fmt: skip
    (folder / "moved.toml").write_text(SCENE.replace("end = [0.0, 0.0, -0.3]", "end = [0.0, 0.0, -0.31]"))
    (folder / "text.h5").write_text("not a trajectory")
    (folder / "sag_free.toml").write_text("[hair]\nstrands = 2\npoints = 8\nsag_free = true\n")
    record(folder / "strand.h5")
    return folder


D = ["--data", "strand.h5"]
CASES = {
    "unknown key": (
        [*D, "--vary", "material.youngs_modulus"],
        r"--vary material.youngs_modulus: 'rope.material.youngs_modulus' names no key of .*strand.toml; "
        r"did you mean 'rope.material.young_modulus'\?",
    ),
    "a key that is not a material's": (
        [*D, "--vary", "rope.points"],
        r"--vary rope.points cannot be varied by a fit: it varies the fields of a strand "
        r"material \(material.young_modulus, ",
    ),
    "a table that is not the scene's": (
        [*D, "--vary", "hair.material.young_modulus"],
        r"--vary hair.material.young_modulus: 'hair.material.young_modulus' names no "
        r"key of",
    ),
    "a bad start": (
        [*D, "--vary", "material.young_modulus=stiff"],
        r"--vary material.young_modulus: the starting value 'stiff' is not a number",
    ),
    "a start of the wrong sign": (
        [*D, "--vary", "material.young_modulus=-1e9"],
        r"--vary material.young_modulus = -1e\+09: a fit starts from a value > 0",
    ),
    "a ratio above its bound": (
        [*D, "--vary", "material.damping_ratio=12"],
        r"--vary material.damping_ratio = 12: a fit starts from a value in \(0, 10\]",
    ),
    "a key twice": (
        [*D, "--vary", "material.young_modulus", "--vary", "rope.material.young_modulus"],
        r"--vary rope.material.young_modulus: rope.material.young_modulus is varied twice",
    ),
    "no key": (D, r"--vary KEY is required"),
    "no data": (["--vary", "material.young_modulus"], r"--data FILE is required"),
    "a missing file": (
        ["--vary", "material.young_modulus", "--data", "missing.h5"],
        r"--data: .*missing.h5: no such file",
    ),
    "a file that is not a trajectory": (
        ["--vary", "material.young_modulus", "--data", "text.h5"],
        r"--data: .*text.h5: not an HDF5 file",
    ),
    "frames beyond the recording": (
        [*D, "--vary", "material.young_modulus", "--frames", "50"],
        r"--frames: frames = 50, but .*strand.h5 holds 12 frames after its initial state",
    ),
    "a bad newton tolerance": (
        [*D, "--vary", "material.young_modulus", "--newton-tol", "2"],
        r"--newton-tol must be in \(0, 1\), got 2",
    ),
}


@pytest.mark.parametrize("case", list(CASES))
def test_bad_input(files, case, capsys, monkeypatch):
    monkeypatch.chdir(files)
    args, pattern = CASES[case]
    code = main(["fit", "strand.toml", "--quiet", *args])
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.count("\n") == 1 and err.startswith("potentia: error: potentia fit: "), err
    assert re.search(pattern, err), err


SCENES = {
    "rk4.toml": r"\[simulation\] integrator = rk4; a fit differentiates converged implicit Euler steps",
    "coarse.toml": r"--data: the frames of .*strand.h5 are 5e-05 s apart, not a whole number of steps of dt = 3e-05 s",
    "short.toml": r"--data: .*strand.h5 holds 16 particles; .*short.toml builds 12",
    "per_element.toml": r"--vary material.young_modulus: .*per_element.toml has no strands of a material",
    "moved.toml": r"--data: the first frame of .*strand.h5 is not the initial state build makes \(particle 15 is ",
    "missing.toml": r"missing.toml: no such scene file",
    "sag_free.toml": r"--vary material.young_modulus cannot be varied by a fit: the scene's \[hair\] sag_free rest "
    r"shape depends on it",
}


@pytest.mark.parametrize("scene", list(SCENES))
def test_a_data_file_that_does_not_match_the_scene(files, scene, capsys, monkeypatch):
    monkeypatch.chdir(files)
    code = main(["fit", scene, "--data", "strand.h5", "--quiet", "--vary", "material.young_modulus"])
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.count("\n") == 1 and err.startswith("potentia: error: "), err
    assert re.search(SCENES[scene], err), err


def test_potentia_fit_refits_the_parameters_of_a_scene_term(tmp_path, capsys, monkeypatch):
    """A bob on a vertical spring, recorded by potentia run, refitted from stiffness 10 N/m and damping 1 N s/m.

    Along the vertical the spring's force is linear in the state, so the linearised steps of potentia run are
    the converged steps the fit differentiates, and the fit finds the recorded values.
    """
    monkeypatch.chdir(tmp_path)
    (tmp_path / "bob.toml").write_text(BOB)
    assert main(["run", "bob.toml", "--out", ".", "--no-preview", "--quiet"]) == 0
    capsys.readouterr()
    code = main(["fit", "bob.toml", "--data", "bob.h5", "--vary", "terms.0.stiffness=10",
                 "--vary", "terms.0.damping=1"])  # fmt: skip
    captured = capsys.readouterr()
    assert code == 0, captured.err
    rows = dict(re.findall(r"^\s+terms\.0\.(\w+)\s+\S+\s+(\S+)", captured.out, re.MULTILINE))
    assert float(rows["stiffness"]) == pytest.approx(40.0, rel=1e-5)
    assert float(rows["damping"]) == pytest.approx(0.3, rel=1e-5)
    assert "simulation 1: stiffness = 10, damping = 1: loss " in captured.err  # a line per simulation


def test_a_term_parameter_that_cannot_be_varied(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "bob.toml").write_text(BOB)
    (tmp_path / "bob.h5").write_text("")
    for key, pattern in (("terms.0.pairs", r"Spring has no parameter 'pairs' to differentiate \(it has stiffness, "),
                         ("terms.0.rest_length", r"terms.0.rest_length: the scene does not set it; give a starting "),
                         ("terms.1.stiffness", r"'terms.1.stiffness' names no key of bob.toml")):  # fmt: skip
        assert main(["fit", "bob.toml", "--data", "bob.h5", "--vary", key]) == 2
        assert re.search(pattern, capsys.readouterr().err)


def test_a_fit_that_stops_before_converging_prints_its_table_and_fails(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "bob.toml").write_text(BOB)
    assert main(["run", "bob.toml", "--out", ".", "--no-preview", "--quiet"]) == 0
    capsys.readouterr()
    code = main(["fit", "bob.toml", "--data", "bob.h5", "--vary", "terms.0.stiffness=10", "--max-simulations", "2",
                 "--quiet"])  # fmt: skip
    captured = capsys.readouterr()
    assert code == 1
    assert captured.out.startswith("fit did not converge after 2 simulations")
    assert re.search(r"^\s+terms\.0\.stiffness\s+10\s+\S+", captured.out, re.MULTILINE)
    assert (
        captured.err.count("\n") == 1 and "the fit stopped before converging (STOP: max_simulations = 2" in captured.err
    )
