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


BOX = np.array([1.27, 1.5, 0.73])  # edges L with L · (1/L) < 1: x / L and x · (1/L) round apart at x = L
#: (coordinate along x, where the wrap puts it, the image count it adds): the edges of [0, L).
EDGES = [
    (BOX[0], 0.0, 1),  # x = L exactly: the next image's 0, never L itself
    (-0.0, -0.0, 0),  # −0.0 is already inside, and stays as it is
    (-1e-20, 0.0, 0),  # a hair below 0: x + L rounds to L, so it is 0 and no image is counted
    (-1e-9, BOX[0] - 1e-9, -1),  # below 0 by more than rounding: the image below
    (2 * BOX[0], 0.0, 2),
]


@pytest.mark.parametrize(("x0", "wrapped", "image"), EDGES)
def test_a_coordinate_at_an_edge_of_the_box_wraps_the_same_in_the_system_and_in_the_neighbour_list(x0, wrapped, image):
    from potentia.terms import _neighbours as nb

    rng = np.random.default_rng(3)
    x = rng.uniform(0.0, 1.0, (40, 3)) * BOX
    x[7] = [x0, 0.5 * BOX[1], BOX[2]]  # and z = L too
    s = pt.ParticleSystem(x, box=BOX)
    assert s.x[7, 0] == wrapped and np.signbit(s.x[7, 0]) == np.signbit(wrapped)
    assert s.x[7, 2] == 0.0 and s.images[7, 2] == 1
    assert s.images[7, 0] == image and np.all((s.x >= 0.0) & (s.x < BOX))
    # the list's cells and build positions wrap x exactly as the system does, edge included
    lists = [nb.VerletList(0.2, 0.05, len(x), BOX, np.zeros((0, 2), dtype=np.int64)) for _ in range(2)]
    lists[0].build(x)
    lists[1].build(s.x)
    np.testing.assert_array_equal(lists[0].order, lists[1].order)
    np.testing.assert_array_equal(lists[0].xb, s.x[lists[0].order])
    np.testing.assert_array_equal(lists[0].xb, lists[1].xb)
    assert np.all((lists[0].xb >= 0.0) & (lists[0].xb < BOX))
    # so a Lennard-Jones liquid has the same forces, to the bit, at the edge and at its wrap
    lj = pt.ParticleSystem(x, box=BOX)
    lj.add(pt.LennardJones(epsilon=1.0, sigma=0.1, cutoff=0.25, skin=0.05))
    np.testing.assert_array_equal(lj.forces(x=x), lj.forces())
