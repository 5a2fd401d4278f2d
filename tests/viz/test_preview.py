"""The preview of a large trajectory draws an evenly spread subsample of its strands, and says so."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.axes import Axes
from mpl_toolkits.mplot3d import Axes3D
from mpl_toolkits.mplot3d.art3d import Line3D
from PIL import Image

from potentia.io import TrajectoryWriter
from potentia.io.topology import subsample
from potentia.viz import preview

STRANDS, POINTS = 2000, 8  # 14,000 segments


@pytest.fixture(scope="module")
def large(tmp_path_factory):
    """Straight strands along x at y = strand index, two frames; the first 2 points of each fixed."""
    path = tmp_path_factory.mktemp("large") / "large.h5"
    index = np.arange(STRANDS * POINTS).reshape(STRANDS, POINTS)
    x = np.zeros((STRANDS * POINTS, 3))
    x[:, 0] = np.tile(np.arange(POINTS), STRANDS)
    x[:, 1] = np.repeat(np.arange(STRANDS), POINTS)
    fixed = np.zeros(len(x), bool)
    fixed[index[:, :2].ravel()] = True
    with TrajectoryWriter(path, np.ones(len(x)), fixed, {"scene": "", "scene_name": "large"},
                          {"strands": index}) as w:  # fmt: skip
        for i in range(2):
            w.append(i, 0.1 * i, x + [0, 0, i], np.zeros_like(x), 0.0, 0.0)
    return path


@pytest.fixture
def drawn(monkeypatch):
    """What render_animation hands matplotlib: the segments of each frame, the fixed points, the titles."""
    seen = {"segments": [], "titles": [], "strands": []}
    real_segments = preview.Line3DCollection.set_segments
    real_add = Axes3D.add_collection3d
    real_title = Axes.set_title

    def add_collection3d(self, collection, *args, **kwargs):
        seen["strands"].append(collection)  # the preview adds one collection: its lines
        return real_add(self, collection, *args, **kwargs)

    def set_segments(self, segments):
        if any(self is c for c in seen["strands"]):  # not the axes' own grid lines
            seen["segments"].append([np.asarray(s).copy() for s in segments])
        return real_segments(self, segments)

    def set_title(self, label, *args, **kwargs):
        seen["titles"].append(label)
        return real_title(self, label, *args, **kwargs)

    monkeypatch.setattr(preview.Line3DCollection, "set_segments", set_segments)
    monkeypatch.setattr(Axes3D, "add_collection3d", add_collection3d)
    monkeypatch.setattr(Axes, "set_title", set_title)
    return seen


def test_a_large_preview_draws_at_most_max_segments_of_evenly_spread_strands(large, tmp_path, drawn):
    out = preview.render_animation(large, tmp_path / "large.gif", max_segments=1000, max_points=100)
    with Image.open(out) as gif:
        assert gif.n_frames == 2
    frames = drawn["segments"]
    assert len(frames) == 2
    k = 15  # every 14th strand would keep 143 strands, 1,001 segments
    for lines in frames:
        assert sum(len(line) - 1 for line in lines) <= 1000
        ids = [int(line[0, 1]) for line in lines]  # y is the strand's index
        assert ids == list(range(0, STRANDS, k))  # the first, the 16th, …, to the end: not the first 134
        assert ids[-1] >= STRANDS - k
    assert any(title == f"large: {STRANDS * POINTS} particles (1 in {k} strands drawn)" for title in drawn["titles"])


def test_a_small_preview_draws_every_strand_and_says_nothing(large, tmp_path, drawn):
    preview.render_animation(large, tmp_path / "all.gif")  # 14,000 segments: under the default bound
    assert preview.MAX_SEGMENTS >= 14_000
    assert [len(lines) for lines in drawn["segments"]] == [STRANDS, STRANDS]
    assert f"large: {STRANDS * POINTS} particles" in drawn["titles"]


def test_the_fixed_particles_drawn_are_those_of_the_strands_drawn_and_bounded(large, tmp_path, monkeypatch):
    pinned = []
    real = Line3D.set_data_3d

    def record(self, *args):
        if self.get_label() == "fixed":
            pinned.append(np.asarray(args[1]).copy())  # y: the strand index
        return real(self, *args)

    monkeypatch.setattr(Line3D, "set_data_3d", record)
    preview.render_animation(large, tmp_path / "pins.gif", max_segments=1000, max_points=100)
    for y in pinned[-2:]:
        assert 0 < len(y) <= 100
        assert set(np.unique(y).astype(int)) <= set(range(0, STRANDS, 15))
        assert y.max() > STRANDS / 2  # spread over the strands, not the first few


def test_subsample_keeps_the_bound_for_strands_of_different_lengths():
    lines = [np.arange(2 + (i % 7)) for i in range(1000)]  # 1 to 7 segments
    for bound in (1, 10, 100, 999, 4000, 10**6):
        kept, k = subsample(lines, bound)
        assert kept == lines[::k] and (sum(len(line) - 1 for line in kept) <= bound or len(kept) == 1)
    assert subsample(lines, 10**6)[1] == 1
    with pytest.raises(ValueError, match="max_segments must be >= 1"):
        subsample(lines, 0)


def test_drawing_a_preview_leaves_the_users_backend_and_figures_alone(tmp_path):
    """Importing the preview module and drawing with it changes neither pyplot's backend nor its figures."""
    import subprocess
    import sys
    import textwrap

    code = textwrap.dedent(f"""
        import matplotlib
        matplotlib.use("svg")  # the user's choice, not Agg
        import matplotlib.pyplot as plt
        import numpy as np
        mine = plt.figure()
        from potentia.io import TrajectoryWriter
        from potentia.viz import preview
        x = np.zeros((4, 3)); x[:, 0] = np.arange(4)
        path = {str(tmp_path / "t.h5")!r}
        with TrajectoryWriter(path, np.ones(4), np.zeros(4, bool), {{"scene": "", "scene_name": "t"}},
                              {{"strands": np.arange(4)[None]}}) as w:
            for i in range(3):
                w.append(i, 0.1 * i, x + [0, 0, i], np.zeros_like(x), 1.0 * i, -1.0 * i)
        preview.render_animation(path, {str(tmp_path / "t.gif")!r})
        preview.plot_energy(path, {str(tmp_path / "t.png")!r})
        print(matplotlib.get_backend(), plt.get_fignums(), plt.gcf() is mine)
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["svg", "[1]", "True"], out
    assert Image.open(tmp_path / "t.gif").n_frames == 3
    assert Image.open(tmp_path / "t.png").size == (700, 400)
