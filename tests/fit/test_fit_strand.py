"""A strand recorded with E = 3.9 GPa and ζ = 0.1, refitted from E = 1 GPa and ζ = 0.5 (issue 25, item 4).

The recording is an H5MD file; pt.fit reads it with potentia's own reader, and ``potentia fit`` on the
same file and a scene of the same strand prints the same values.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
from refit_strand import DT, EVERY, NEWTON_TOL, SCENE, START, STEPS, TRUE, build, record

import potentia as pt
from potentia.cli import main


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    folder = tmp_path_factory.mktemp("strand")
    path = folder / "strand.h5"
    return path, record(path)


@pytest.fixture(scope="module")
def fitted(recorded):
    path, _ = recorded
    bounds = {"damping_ratio": (0.0, 10.0)}
    return pt.fit(build, path, dict(START), bounds, newton_tol=NEWTON_TOL, max_simulations=30)


def test_both_values_are_refitted_within_1_percent_in_at_most_30_simulations(fitted):
    assert fitted.converged, fitted.message
    assert fitted.simulations <= 30
    for name, value in TRUE.items():
        assert fitted.values[name] == pytest.approx(value, rel=0.01), name
    assert fitted.initial == START
    assert fitted.scales == {"young_modulus": "log", "damping_ratio": "log"}
    assert fitted.frames == STEPS // EVERY and fitted.dt == DT
    assert fitted.loss < 1e-6 * fitted.initial_loss


def test_the_fit_moves_the_strand_as_recorded(fitted, recorded):
    """The strand of the fitted material, run again, bounces as the recording does (to 1 % of the bounce)."""
    _, traj = recorded
    system, _ = build(fitted.values)
    again = pt.Simulator(system, DT, integrator=pt.ImplicitEuler(newton_tol=NEWTON_TOL)).run(STEPS, EVERY)
    bounce = np.abs(traj.positions - traj.positions[0]).max()
    assert np.abs(again.positions - traj.positions).max() < 0.01 * bounce


def test_potentia_fit_prints_the_same_values(fitted, recorded, tmp_path, capsys):
    path, _ = recorded
    scene = tmp_path / "strand.toml"
    scene.write_text(SCENE)
    code = main(["fit", str(scene), "--data", str(path), "--quiet", "--max-simulations", "30", "--vary", f"material.young_modulus={START['young_modulus']!r}",
                 "--vary", f"material.damping_ratio={START['damping_ratio']!r}"])  # fmt: skip
    out = capsys.readouterr().out
    assert code == 0, out
    assert out.startswith("fit converged after ")
    for name, value in fitted.values.items():
        row = re.search(rf"^\s+rope\.material\.{name}\b.*?\s+(\S+)\s+(\S+)\s+(\S+)$", out, re.MULTILINE)
        assert row is not None, out
        initial, printed = float(row.group(1)), float(row.group(2))
        assert initial == START[name]
        assert printed == pytest.approx(value, rel=1e-5), (name, out)  # the table's 6 significant digits
    assert f"{fitted.simulations} simulations" in out
