"""Image counts in trajectory files: H5MD's /particles/all/image, written with every frame of a periodic run."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap

import h5py
import numpy as np
import pytest
from kill_campaign import LINE_KILL_DRIVER, append_line_runs, function_lines

import potentia as pt
from potentia.cli import main
from potentia.io import TrajectoryFile, TrajectoryFileError, TrajectoryWriter
from potentia.io.h5md import IMAGE
from potentia.runs import append

BOX = np.array([1.0, 2.0, 0.5])
N = 12
DT, STEPS, EVERY = 0.01, 60, 5


def start():
    """Particles fast enough to cross the box several times in STEPS steps (|v| ~ 3 box lengths per 0.6 s)."""
    rng = np.random.default_rng(1)
    return rng.uniform(0, 1, (N, 3)) * BOX, rng.normal(size=(N, 3)) * 4.0


def periodic_run(path, precision="float64"):
    """Run the box with the CLI's own frame writer; returns the images the system had at each frame."""
    x0, v0 = start()
    s = pt.ParticleSystem(x0, v0, box=BOX)
    s.add(pt.Drag(0.3))
    sim = pt.Simulator(s, DT, "verlet")
    images = []
    with TrajectoryWriter(path, s.masses, s.fixed, {"scene": "box"}, precision=precision, box=s.box) as w:
        append(w, sim)
        images.append(s.images.copy())
        while sim.step_count < STEPS:
            sim.step(EVERY)
            append(w, sim)
            images.append(s.images.copy())
    return np.array(images)


def open_space_run():
    """The same particles in open space: their positions at every frame."""
    x0, v0 = start()
    s = pt.ParticleSystem(x0, v0)
    s.add(pt.Drag(0.3))
    sim = pt.Simulator(s, DT, "verlet")
    frames = [s.x.copy()]
    while sim.step_count < STEPS:
        sim.step(EVERY)
        frames.append(s.x.copy())
    return np.array(frames)


def test_the_images_of_a_periodic_run_rebuild_its_open_space_trajectory(tmp_path):
    path = tmp_path / "box.h5"
    recorded = periodic_run(path)
    free = open_space_run()
    with TrajectoryFile(path) as f:
        assert f.has_images and f.n_frames == len(free) == STEPS // EVERY + 1
        for i in range(f.n_frames):
            x, _ = f.frame(i)
            assert np.all((x >= 0) & (x < BOX))  # the frames themselves are wrapped
            assert np.array_equal(f.images(i), recorded[i]) and f.images(i).dtype == np.int64
            assert np.abs(f.unwrapped(i) - free[i]).max() <= 1e-12 * np.abs(free).max()
        assert np.abs(f.images(-1)).max() >= 2  # some particles went round more than once
        assert np.abs(f.frame(-1)[0] - free[-1]).max() > 1.0  # so the wrapped positions alone are far off
    with h5py.File(path) as h:  # H5MD's layout: an integer value, and position's step and time as hard links
        assert h[f"{IMAGE}/value"].shape == (STEPS // EVERY + 1, N, 3) and h[f"{IMAGE}/value"].dtype == np.int64
        assert h[f"{IMAGE}/step"] == h["particles/all/position/step"]
        assert h[f"{IMAGE}/time"] == h["particles/all/position/time"]


def test_a_float32_file_keeps_its_image_counts_exact(tmp_path):
    path = tmp_path / "box32.h5"
    recorded = periodic_run(path, precision="float32")
    free = open_space_run()
    with TrajectoryFile(path) as f:
        assert f.precision == "float32"
        assert np.array_equal(f.images(-1), recorded[-1])
        step, x, _ = f.last_state()  # what resume continues from: the exact positions and the frame's images
        assert step == STEPS
        assert np.abs(x + f.images(-1) * BOX - free[-1]).max() <= 1e-12 * np.abs(free).max()
        assert np.abs(f.unwrapped(-1) - free[-1]).max() <= 1e-6 * np.abs(free).max()  # float32 positions


def test_open_space_files_have_no_image_element_and_zero_images(tmp_path):
    path = tmp_path / "open.h5"
    x = np.random.default_rng(2).normal(size=(N, 3))
    with TrajectoryWriter(path, np.ones(N), np.zeros(N, bool), {"scene": "x"}) as w:
        assert not w.keeps_images
        w.append(0, 0.0, x, np.zeros((N, 3)), 0.0, 0.0, images=np.ones((N, 3), int))  # ignored: no box
    with TrajectoryFile(path) as f:
        assert not f.has_images and f.box is None
        assert np.array_equal(f.images(0), np.zeros((N, 3))) and np.array_equal(f.unwrapped(0), x)
    with h5py.File(path) as h:
        assert IMAGE not in h


def writer(path):
    return TrajectoryWriter(path, np.ones(N), np.zeros(N, bool), {"scene": "x"}, box=BOX)


def frame(i):
    """Frame i: positions in the box and image counts i − 3, distinct for every frame."""
    x = np.random.default_rng(i).uniform(0, 1, (N, 3)) * BOX
    return x, np.full((N, 3), i - 3, dtype=np.int64)


def write(path, frames):
    with writer(path) as w:
        for i in range(frames):
            x, images = frame(i)
            w.append(i, 0.1 * i, x, np.zeros((N, 3)), 0.0, 0.0, images=images)


EVERY_BUT_IMAGE = [
    "particles/all/position/value",
    "particles/all/velocity/value",
    "observables/kinetic_energy/value",
    "observables/potential_energy/value",
    "particles/all/position/time",
    "particles/all/position/step",
]


@pytest.mark.parametrize(
    "ahead",
    [EVERY_BUT_IMAGE[:2], [*EVERY_BUT_IMAGE[:2], f"{IMAGE}/value"], EVERY_BUT_IMAGE],
    ids=["positions", "positions-and-images", "all-but-images"],
)
def test_a_half_written_frame_with_or_without_its_images_is_not_counted_and_is_dropped_on_reopen(tmp_path, ahead):
    """The writer died with some of the next frame's datasets extended: a frame counts only with its images."""
    path = tmp_path / "t.h5"
    write(path, 3)
    with h5py.File(path, "a") as h:
        for name in ahead:  # step and time are shared: extending position's extends every element's
            ds = h[name]
            ds.resize(4, axis=0)
            ds[3] = 99
    with TrajectoryFile(path) as f:
        assert f.n_frames == 3
        assert np.array_equal(f.images(-1), frame(2)[1])
    w = TrajectoryWriter.reopen(path)
    assert w.frames == 3 and w.keeps_images
    x, images = frame(3)
    w.append(3, 0.3, x, np.zeros((N, 3)), 0.0, 0.0, images=images)
    w.close()
    with TrajectoryFile(path) as f:
        assert f.n_frames == 4
        for i in range(4):
            assert np.array_equal(f.images(i), frame(i)[1]), i
            assert np.array_equal(f.unwrapped(i), frame(i)[0] + frame(i)[1] * BOX), i


def test_reopen_after_a_killed_writer_keeps_the_images_and_their_links(tmp_path):
    path = tmp_path / "killed.h5"
    script = textwrap.dedent(f"""
        import os, numpy as np
        from potentia.io import TrajectoryWriter
        w = TrajectoryWriter({str(path)!r}, np.ones({N}), np.zeros({N}, bool), {{"scene": "x"}}, box={BOX.tolist()})
        for i in range(5):
            w.append(i, 0.1 * i, np.full(({N}, 3), 0.25), np.zeros(({N}, 3)), 0.0, 0.0,
                     images=np.full(({N}, 3), i - 3))
        os._exit(0)  # dies without closing, like SIGKILL
    """)
    subprocess.run([sys.executable, "-c", script], check=True)
    with pytest.raises(OSError, match="already open for write"):
        h5py.File(path, "r")
    w = TrajectoryWriter.reopen(path)  # rewrites the file into a fresh one
    w.append(5, 0.5, np.full((N, 3), 0.25), np.zeros((N, 3)), 0.0, 0.0, images=np.full((N, 3), 2))
    w.close()
    with TrajectoryFile(path) as f:
        assert f.n_frames == 6
        assert [int(f.images(i)[0, 0]) for i in range(6)] == [-3, -2, -1, 0, 1, 2]
    with h5py.File(path) as h:
        assert h[f"{IMAGE}/step"] == h["particles/all/position/step"]
        assert h[f"{IMAGE}/time"] == h["particles/all/position/time"]


def test_images_of_the_wrong_shape_are_refused_before_anything_is_written(tmp_path):
    path = tmp_path / "t.h5"
    with writer(path) as w:
        w.append(0, 0.0, *frame(0)[:1], np.zeros((N, 3)), 0.0, 0.0, images=frame(0)[1])
        for bad in (np.zeros((N - 1, 3), int), np.zeros((N, 3)), np.zeros((N, 2), int)):
            with pytest.raises(ValueError, match=rf"images must be an \({N}, 3\) integer array"):
                w.append(1, 0.1, frame(1)[0], np.zeros((N, 3)), 0.0, 0.0, images=bad)
        assert w.frames == 1
    with TrajectoryFile(path) as f, h5py.File(path) as h:
        assert f.n_frames == 1 and h["particles/all/position/value"].shape[0] == 1
        assert h[f"{IMAGE}/value"].shape[0] == 1


def _replace(h, name, data):
    del h[name]
    h[name] = data


@pytest.mark.parametrize(
    "damage, message",
    [
        (lambda h: _replace(h, f"{IMAGE}/value", np.zeros((3, N, 2), np.int64)),
         rf"/particles/all/image/value is int64 \(3, {N}, 2\), not the \(frames, {N}, 3\) integer image counts"),
        (lambda h: _replace(h, f"{IMAGE}/value", np.zeros((3, N, 3))),
         r"/particles/all/image/value is float64 .* integer image counts"),
        (lambda h: _replace(h, f"{IMAGE}/step", np.arange(3)), r"/particles/all/image/step is not position's step"),
        (lambda h: h[IMAGE].pop("time"), r"/particles/all/image/time is not position's time"),
        (lambda h: h["particles/all/box"].pop("edges"), r"it has /particles/all/image but no periodic box"),
    ],
    ids=["shape", "float", "step-not-linked", "time-missing", "no-box"],
)  # fmt: skip
def test_inconsistent_image_counts_are_refused_in_one_line(tmp_path, capsys, damage, message):
    path = tmp_path / "t.h5"
    write(path, 3)
    with h5py.File(path, "a") as h:
        damage(h)
    with pytest.raises(TrajectoryFileError, match=message) as err:
        TrajectoryFile(path)
    assert "\n" not in str(err.value) and str(path) in str(err.value)
    for command in ("info", "resume"):
        assert main([command, str(path)]) == 2
        errors = capsys.readouterr().err
        assert errors.count("\n") == 1 and "Traceback" not in errors and "inconsistent file" in errors


def test_a_periodic_file_without_image_counts_says_it_cannot_be_unwrapped(tmp_path, capsys):
    """As a file written before potentia kept image counts: its frames read, its unwrapped positions do not."""
    path = tmp_path / "old.h5"
    write(path, 2)
    with h5py.File(path, "a") as h:
        del h[IMAGE]
    with TrajectoryFile(path) as f:
        assert not f.has_images and np.array_equal(f.box, BOX)
        assert np.array_equal(f.frame(1)[0], frame(1)[0])
        for read in (f.images, f.unwrapped):
            with pytest.raises(TrajectoryFileError, match=r"holds no image counts \(/particles/all/image;"):
                read(1)
    assert main(["info", str(path)]) == 0
    assert "box         a periodic box of 1 × 2 × 0.5, no image counts (cannot be unwrapped)" in capsys.readouterr().out
    w = TrajectoryWriter.reopen(path)  # it can still be continued, without images
    assert not w.keeps_images
    w.append(2, 0.2, frame(2)[0], np.zeros((N, 3)), 0.0, 0.0, images=frame(2)[1])
    w.close()
    with TrajectoryFile(path) as f:
        assert f.n_frames == 3 and not f.has_images


# -- SIGKILL inside a frame's write --------------------------------------------------------------
APPEND = "potentia.io.h5md.writer:TrajectoryWriter.append"
#: 27 atoms in a periodic box under drag, hot enough to wrap between frames (every frame's images change).
PERIODIC = """[simulation]\ndt = 0.005\nsteps = 24\nintegrator = "verlet"\nrecord_every = 4\ngravity = [0.0, 0.0, 0.0]
drag = 0.5\n[lattice]\nkind = "sc"\ncells = [3, 3, 3]\ndensity = 0.2\ntemperature = 2000.0\n"""
RUN = ["run", "box.toml", "--out", "out", "--quiet", "--no-preview"]


#: POTENTIA_KILL_LINES=all (``make kills``): every run of every line; by default (``make test``) each line's
#: first and last run in the frame: of the loop over the frame's datasets, before the first (the positions)
#: and before the last (the images).
ALL_RUNS = os.environ.get("POTENTIA_KILL_LINES", "").lower() == "all"


def _kill_points() -> list[tuple[int, int]]:
    """(line, hit) for runs of each line of append, from the checkpoint to the flush, and its return (0), in
    the third frame of a periodic file: a kill between two of the frame's writes, the images' among them."""
    runs, lines = append_line_runs(box=(1.0, 1.0, 1.0))

    def chosen(n):  # of a line's n runs in a frame
        return range(1, n + 1) if ALL_RUNS else sorted({1, n}) if n else []

    return [(line, 2 * runs[line] + k) for line in function_lines(APPEND) if line in lines or line == 0
            for k in chosen(runs[line])]  # fmt: skip


@pytest.fixture(scope="module")
def periodic_reference(tmp_path_factory):
    folder = tmp_path_factory.mktemp("periodic")
    (folder / "box.toml").write_text(PERIODIC)
    assert subprocess.run([sys.executable, "-m", "potentia", *RUN], cwd=folder).returncode == 0
    with TrajectoryFile(folder / "out" / "box.h5") as f:
        images = np.array([f.images(i) for i in range(f.n_frames)])
        assert all((images[i] != images[i - 1]).any() for i in range(1, f.n_frames))
        return f.to_trajectory(), images


@pytest.mark.parametrize("line, hit", _kill_points(), ids=lambda v: str(v))
def test_a_periodic_run_killed_in_a_frame_keeps_images_in_step_and_resumes_bit_for_bit(
    tmp_path, periodic_reference, line, hit
):
    reference, images = periodic_reference
    (tmp_path / "box.toml").write_text(PERIODIC)
    killed = subprocess.run([sys.executable, "-c", LINE_KILL_DRIVER, APPEND, str(line), str(hit), *RUN],
                            cwd=tmp_path, capture_output=True, text=True, timeout=300)  # fmt: skip
    assert killed.returncode == -signal.SIGKILL, killed.stderr
    path = tmp_path / "out" / "box.h5"
    with TrajectoryFile(path) as f:
        assert f.n_frames in (2, 3)
        for i in range(f.n_frames):  # every counted frame: its positions and its images
            assert np.array_equal(f.frame(i)[0], reference.positions[i]), i
            assert np.array_equal(f.images(i), images[i]), i
    resumed = subprocess.run([sys.executable, "-m", "potentia", "resume", "out/box.h5", "--quiet", "--no-preview"],
                             cwd=tmp_path, capture_output=True, text=True, timeout=300)  # fmt: skip
    assert resumed.returncode == 0, resumed.stderr
    with TrajectoryFile(path) as f:
        done = f.to_trajectory()
        assert f.n_frames == len(images)
        for i in range(f.n_frames):
            assert np.array_equal(f.images(i), images[i]), i
    for name in ("positions", "velocities", "steps", "times", "kinetic_energy", "potential_energy"):
        assert np.array_equal(getattr(done, name), getattr(reference, name)), name
