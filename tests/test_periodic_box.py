"""Periodic boxes: particles wrapped back in, image counts kept, and the box in the trajectory."""

from __future__ import annotations

import numpy as np
import pytest

import potentia as pt
from potentia.io import TrajectoryFile
from potentia.io.h5md import TrajectoryWriter


def test_particles_leaving_the_box_are_wrapped_and_their_images_rebuild_the_open_space_run():
    rng = np.random.default_rng(0)
    x0, v0 = rng.uniform(0, 1, (20, 3)), rng.normal(size=(20, 3)) * 3.0
    box = pt.ParticleSystem(x0, v0, box=(1.0, 2.0, 0.5))
    free = pt.ParticleSystem(x0, v0)
    for s in (box, free):
        s.add(pt.Drag(0.3))
        pt.Simulator(s, 0.01, "verlet").step(100)
    assert np.all((box.x >= 0) & (box.x < box.box))
    assert np.abs(box.images).max() >= 2  # some went round more than once
    assert np.abs(box.unwrapped() - free.x).max() <= 1e-12 * np.abs(free.x).max()


def test_bad_boxes_are_refused_in_one_line():
    for box, message in (((1.0, 0.0, 1.0), r"box\[1\] = 0 must be > 0"), ((1.0, np.inf, 1.0), r"box\[1\] = inf"),
                         ((1.0, 1.0), r"box must have shape \(3,\)")):  # fmt: skip
        with pytest.raises(ValueError, match=message):
            pt.ParticleSystem(np.zeros((1, 3)), box=box)


def test_the_box_is_written_as_h5md_periodic_edges(tmp_path):
    for box, boundary in (((1.0, 2.0, 3.0), b"periodic"), (None, b"none")):
        path = tmp_path / f"{boundary.decode()}.h5"
        with TrajectoryWriter(path, np.ones(2), np.zeros(2, bool), {"scene": "box"}, box=box) as w:
            w.append(0, 0.0, np.zeros((2, 3)), np.zeros((2, 3)), 0.0, 0.0)
        with TrajectoryFile(path) as f:
            assert (f.box is None) if box is None else np.array_equal(f.box, box)
        import h5py

        with h5py.File(path) as f:
            assert list(f["particles/all/box"].attrs["boundary"]) == [boundary] * 3
