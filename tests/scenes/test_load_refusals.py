"""Inputs that can never work are refused when the scene is loaded, naming the file and the key or index."""

from __future__ import annotations

import numpy as np
import pytest

from potentia.io import write_hair
from potentia.scenes import SceneError, load_scene

ROPE = "[simulation]\ndt = 0.01\nsteps = 3\n\n[rope]\npoints = 5\n"
PARTICLES = """[simulation]
steps = 2
gravity = [0.0, 0.0, 0.0]

[particles]
positions = POSITIONS

[[terms]]
type = "Spring"
pairs = [[0, 1]]
stiffness = STIFFNESS
"""


def scene_file(tmp_path, text):
    path = tmp_path / "s.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    "text, where",
    [
        (ROPE.replace("points = 5", "stiffness = inf"), r"s\.toml: \[rope\] stiffness: must be finite, got inf"),
        (ROPE.replace("dt = 0.01", "dt = nan"), r"\[simulation\] dt: must be finite, got nan"),
        (ROPE.replace("[rope]", "[rope]\nstart = [0.0, -inf, 0.0]"), r"\[rope\] start\[1\]: must be finite, got -inf"),
        (ROPE + "\n[simulation.x]\n", r"unknown key 'x'"),  # not a number: the ordinary key check
        (PARTICLES.replace("POSITIONS", "[[0.0, 0.0, 0.0], [1.0, nan, 0.0]]").replace("STIFFNESS", "1.0"),
         r"\[particles\] positions\[1\]\[1\]: must be finite, got nan"),
        (PARTICLES.replace("POSITIONS", "[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]").replace("STIFFNESS", "inf"),
         r"\[\[terms\]\] #1 \(Spring\) stiffness: must be finite, got inf"),
        ("[simulation]\ngravity = [0.0, 0.0, 0.0]\n[orbit]\n[[orbit.bodies]]\nmass = 1.0\nposition = [0.0, 0.0, 0.0]\n"
         "[[orbit.bodies]]\nmass = -inf\nposition = [1.0, 0.0, 0.0]\n",
         r"\[\[orbit\.bodies\]\] #2 mass: must be finite, got -inf"),
    ],
)  # fmt: skip
def test_non_finite_numbers_anywhere_in_a_scene_are_refused(tmp_path, text, where):
    with pytest.raises(SceneError, match=where):
        load_scene(scene_file(tmp_path, text))


@pytest.mark.parametrize("kind", ["npy", "npz"])
def test_non_finite_numbers_in_array_files_are_refused_with_the_index(tmp_path, kind):
    x = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, np.inf]])
    if kind == "npy":
        np.save(tmp_path / "x.npy", x)
        ref, named = '"x.npy"', r"'x\.npy'"
    else:
        np.savez(tmp_path / "x.npz", positions=x)
        ref, named = '{ file = "x.npz", key = "positions" }', r"'x\.npz'\['positions'\]"
    text = PARTICLES.replace("POSITIONS", ref).replace("STIFFNESS", "1.0")
    with pytest.raises(SceneError, match=rf"\[particles\] positions: {named} holds a non-finite number at \[1, 2\]"):
        load_scene(scene_file(tmp_path, text))


def test_array_files_of_other_types_are_refused(tmp_path):
    np.save(tmp_path / "x.npy", np.array(["a", "b"]))
    text = PARTICLES.replace("POSITIONS", '"x.npy"').replace("STIFFNESS", "1.0")
    with pytest.raises(SceneError, match=r"'x\.npy' must hold numbers, got dtype <U1"):
        load_scene(scene_file(tmp_path, text))
    (tmp_path / "y.npy").write_bytes(b"\x93NUMPY garbage")
    with pytest.raises(SceneError, match=r"cannot read 'y\.npy' as \.npy/\.npz"):
        load_scene(scene_file(tmp_path, text.replace("x.npy", "y.npy")))


def test_nan_points_in_a_hair_file_are_refused_naming_the_file_and_point(tmp_path):
    strands = [np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.1], [0.0, 0.0, 0.2]])] * 2
    write_hair(tmp_path / "model.hair", strands)
    data = bytearray((tmp_path / "model.hair").read_bytes())
    data[-4:] = np.float32(np.nan).tobytes()  # z of the last point
    (tmp_path / "model.hair").write_bytes(bytes(data))
    text = '[simulation]\nsteps = 1\n\n[hair]\nfile = "model.hair"\n'
    with pytest.raises(SceneError, match=r"s\.toml: \[hair\] file: .*model\.hair: not a valid \.hair file: point 5 is "
                                         r"not finite"):  # fmt: skip
        load_scene(scene_file(tmp_path, text))


def test_a_dt_larger_than_the_duration_is_refused(tmp_path):
    text = "[simulation]\ndt = 2.0\nduration = 1.0\n\n[rope]\npoints = 5\n"
    with pytest.raises(SceneError, match=r"\[simulation\] dt: dt = 2 s is larger than the duration 1 s"):
        load_scene(scene_file(tmp_path, text))
    with pytest.raises(SceneError, match=r"dt = 10 s is larger than the duration 3 s"):
        load_scene("rope", {"dt": 10.0})  # the command line's --dt, against the built-in scene's duration
    assert load_scene(scene_file(tmp_path, text.replace("duration = 1.0", "steps = 1"))).steps == 1  # steps rule


def test_a_step_count_past_any_run_is_refused(tmp_path):
    text = "[simulation]\ndt = 1e-300\nduration = 1e300\n\n[rope]\npoints = 5\n"
    with pytest.raises(SceneError, match=r"\[simulation\] duration: duration / dt = inf steps is more than"):
        load_scene(scene_file(tmp_path, text))


def test_absurd_generator_sizes_are_refused_before_anything_is_allocated(tmp_path, monkeypatch):
    with pytest.raises(SceneError, match=r"\[rope\]: points 9223372036854775807 is 9\.22e\+18 particles, more than"):
        load_scene(scene_file(tmp_path, ROPE.replace("points = 5", "points = 9223372036854775807")))
    import potentia.scenes.scene as scene_module

    monkeypatch.setattr(scene_module, "_memory_available", lambda: 64 * 2**20)  # a 64 MiB machine
    text = "[simulation]\nsteps = 1\n\n[cloth]\nnx = 300\nny = 300\n"
    with pytest.raises(SceneError, match=r"\[cloth\]: nx 300 × ny 300 is 9e\+04 particles, which need at least "
                                         r"0\.0858 GiB of memory; this machine has 0\.0625 GiB available"):  # fmt: skip
        load_scene(scene_file(tmp_path, text))
    assert load_scene(scene_file(tmp_path, text.replace("300", "30"))).system.n == 900
