"""``potentia fit`` refuses bad input in one line naming the argument, with exit code 2, before any simulation."""

from __future__ import annotations

import re

import pytest
from refit_strand import SCENE, record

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
    record(folder / "strand.h5")
    return folder


D = ["--data", "strand.h5"]
CASES = {
    "unknown key": ([*D, "--vary", "material.youngs_modulus"],
                    r"--vary material.youngs_modulus: 'rope.material.youngs_modulus' names no key of .*strand.toml; "
                    r"did you mean 'rope.material.young_modulus'\?"),
    "a key that is not a material's": ([*D, "--vary", "rope.points"],
                                       r"--vary rope.points cannot be varied by a fit: it varies the fields of a strand "
                                       r"material \(material.young_modulus, "),
    "a table that is not the scene's": ([*D, "--vary", "hair.material.young_modulus"],
                                        r"--vary hair.material.young_modulus: 'hair.material.young_modulus' names no "
                                        r"key of"),
    "a bad start": ([*D, "--vary", "material.young_modulus=stiff"],
                    r"--vary material.young_modulus: the starting value 'stiff' is not a number"),
    "a start of the wrong sign": ([*D, "--vary", "material.young_modulus=-1e9"],
                                  r"--vary material.young_modulus = -1e\+09: a fit starts from a value > 0"),
    "a ratio above its bound": ([*D, "--vary", "material.damping_ratio=12"],
                                r"--vary material.damping_ratio = 12: a fit starts from a value in \(0, 10\]"),
    "a key twice": ([*D, "--vary", "material.young_modulus", "--vary", "rope.material.young_modulus"],
                    r"--vary rope.material.young_modulus: rope.material.young_modulus is varied twice"),
    "no key": (D, r"--vary KEY is required"),
    "no data": (["--vary", "material.young_modulus"], r"--data FILE is required"),
    "a missing file": (["--vary", "material.young_modulus", "--data", "missing.h5"],
                       r"--data: .*missing.h5: no such file"),
    "a file that is not a trajectory": (["--vary", "material.young_modulus", "--data", "text.h5"],
                                        r"--data: .*text.h5: not an HDF5 file"),
    "frames beyond the recording": ([*D, "--vary", "material.young_modulus", "--frames", "50"],
                                    r"--frames: frames = 50, but .*strand.h5 holds 20 frames after its initial state"),
    "a bad newton tolerance": ([*D, "--vary", "material.young_modulus", "--newton-tol", "2"],
                               r"--newton-tol must be in \(0, 1\), got 2"),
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
}


@pytest.mark.parametrize("scene", list(SCENES))
def test_a_data_file_that_does_not_match_the_scene(files, scene, capsys, monkeypatch):
    monkeypatch.chdir(files)
    code = main(["fit", scene, "--data", "strand.h5", "--quiet", "--vary", "material.young_modulus"])
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.count("\n") == 1 and err.startswith("potentia: error: "), err
    assert re.search(SCENES[scene], err), err
