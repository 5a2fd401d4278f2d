"""The [lattice] generator: fcc and simple cubic lattices filling a periodic box at a temperature."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from potentia.scenes import SceneError, generators, scene_from_text


@pytest.mark.parametrize("kind, per_cell, neighbours", [("fcc", 4, 12), ("sc", 1, 6)])
def test_a_lattice_has_its_density_nearest_neighbours_and_box(kind, per_cell, neighbours):
    st = generators.lattice(kind, cells=(3, 4, 5), density=0.8442, temperature=1.44, seed=2)
    n = 3 * 4 * 5 * per_cell
    assert len(st.positions) == n
    assert n / np.prod(st.box) == pytest.approx(0.8442, rel=1e-12)
    a = st.box[0] / 3
    d = st.positions[:, None] - st.positions[None]
    d -= st.box * np.round(d / st.box)  # minimum image
    r = np.linalg.norm(d, axis=-1) + np.eye(n) * 1e9
    nearest = a / np.sqrt(2) if kind == "fcc" else a
    assert r.min() == pytest.approx(nearest, rel=1e-12)
    assert np.all(np.sum(np.abs(r - nearest) < 1e-9 * a, axis=1) == neighbours)


def test_maxwell_boltzmann_velocities_have_the_temperature_and_no_net_momentum():
    st = generators.lattice("fcc", cells=(6, 6, 6), temperature=1.44, mass=2.0, seed=5)
    v, m = st.velocities, st.masses
    n = len(v)
    assert np.abs((m[:, None] * v).sum(axis=0)).max() <= 1e-12 * np.abs(v).max() * n
    assert np.sum(m[:, None] * v * v) / (3 * n - 3) == pytest.approx(1.44, rel=1e-12)  # 2K / (k_B (3N − 3))
    # Gaussian per component: kurtosis 3 (a uniform distribution would give 1.8)
    z = v.ravel() / v.std()
    assert np.mean(z**4) == pytest.approx(3.0, abs=0.25)
    again = generators.lattice("fcc", cells=(6, 6, 6), temperature=1.44, mass=2.0, seed=5)
    assert np.array_equal(again.velocities, v)


def test_lattice_scenes_and_their_refusals():
    s = scene_from_text("[simulation]\nsteps = 1\n[lattice]\ncells = [2, 2, 2]\n", "l.toml", Path(".")).system
    assert s.n == 32 and s.box is not None
    for text, message in (
        ("[lattice]\ncells = [2, 2]\n", r"\[lattice\] cells: must be three integers >= 1"),
        ("[lattice]\ncells = [2, 2, 1.5]\n", r"\[lattice\] cells: must be three integers >= 1"),
        ("[lattice]\nkind = 'bcc'\n", r"\[lattice\] kind.*'bcc' is not one of fcc, sc"),
        ("[lattice]\ncells = [1000, 1000, 1000]\n", r"\[lattice\]: cells 1000 × 1000 × 1000 × 4 atoms is 4e\+09"),
        ("[lattice]\ndensity = 0.0\n", r"\[lattice\] density: must be > 0"),
    ):  # fmt: skip
        with pytest.raises(SceneError, match=message):
            scene_from_text("[simulation]\nsteps = 1\n" + text, "l.toml", Path("."))
