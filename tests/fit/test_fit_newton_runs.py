"""``[simulation] newton_tol``: potentia run records the converged steps that potentia fit differentiates.

A bob on a spring, let go horizontally, swings down and stretches it: its forces are not linear in the
state, so the linearised step and the converged one differ. Recorded with converged steps, the fit finds
the recorded stiffness and damping; recorded with the linearised ones, it finds other values.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
from refit_strand import BOB

import potentia as pt
from potentia.cli import main

PENDULUM = BOB.replace("[0.0, 0.0, -1.0]", "[1.0, 0.0, 0.0]").replace(
    "record_every = 5\n", "record_every = 5\nnewton_tol = 1e-10\n"
)
FIT = ["--vary", "terms.0.stiffness=10", "--vary", "terms.0.damping=1", "--quiet"]


def _fitted(out: str) -> dict[str, float]:
    return {k: float(v) for k, v in re.findall(r"^\s+terms\.0\.(\w+)\s+\S+\s+(\S+)", out, re.MULTILINE)}


def test_a_run_of_converged_steps_is_refitted_exactly(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "newton.toml").write_text(PENDULUM)
    (tmp_path / "linear.toml").write_text(PENDULUM.replace("newton_tol = 1e-10\n", ""))
    for name in ("newton", "linear"):
        assert main(["run", f"{name}.toml", "--out", ".", "--no-preview", "--quiet"]) == 0
    capsys.readouterr()
    assert main(["fit", "newton.toml", "--data", "newton.h5", *FIT]) == 0
    exact = _fitted(capsys.readouterr().out)
    assert exact["stiffness"] == pytest.approx(40.0, rel=1e-6) and exact["damping"] == pytest.approx(0.3, rel=1e-6)
    assert main(["fit", "newton.toml", "--data", "linear.h5", *FIT]) == 0
    other = _fitted(capsys.readouterr().out)
    assert abs(other["stiffness"] / 40.0 - 1) > 1e-3  # the linearised steps are another discretisation


def test_the_run_is_that_of_the_converged_simulator(tmp_path, monkeypatch):
    """potentia run with newton_tol steps as pt.Simulator with ImplicitEuler(newton_tol) does, and resumes bit for bit."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "newton.toml").write_text(PENDULUM)
    assert main(["run", "newton.toml", "--out", "whole", "--no-preview", "--quiet"]) == 0
    assert main(["run", "newton.toml", "--out", "halves", "--no-preview", "--quiet", "--pause-at", "30"]) == 0
    assert main(["resume", "halves/newton.h5", "--no-preview", "--quiet"]) == 0
    whole, halves = pt.load("whole/newton.h5"), pt.load("halves/newton.h5")
    np.testing.assert_array_equal(whole.positions, halves.positions)
    s = pt.ParticleSystem([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]], masses=0.2, fixed=[0])
    s.add(pt.Spring([[0, 1]], 40.0, 0.3))
    s.add(pt.Gravity())
    direct = pt.Simulator(s, 0.01, integrator=pt.ImplicitEuler(newton_tol=1e-10)).run(60, 5)
    np.testing.assert_array_equal(whole.positions, direct.positions)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (
            'newton_tol = 1e-10\nintegrator = "rk4"',
            r"\[simulation\] newton_tol: applies to integrator = "
            r"\"implicit_euler\" only, not rk4",
        ),
        ("newton_tol = 2.0", r"\[simulation\] newton_tol: must be below 1 \(a relative residual\), got 2.0"),
        ("newton_tol = -1e-9", r"\[simulation\] newton_tol: must be > 0"),
    ],
)
def test_a_bad_newton_tol_is_refused(tmp_path, capsys, change, message):
    (tmp_path / "bad.toml").write_text(PENDULUM.replace("newton_tol = 1e-10", change))
    assert main(["run", str(tmp_path / "bad.toml"), "--out", str(tmp_path), "--no-preview", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and re.search(message, err), err
