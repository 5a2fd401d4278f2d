"""Driven particles in scenes: a head that turns and nods, [[drives]], and resume."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

import potentia as pt
from potentia.cli import main
from potentia.io import load
from potentia.scenes import SceneError, scene_from_text

TURN = """
[scene]
name = "turn"
[simulation]
dt = 0.004166666666666667
steps = 60
record_every = 4
drag = 1e-6
[hair]
strands = 30
points = 10
head_motion = { times = [0.0, 0.1, 0.25], rotations = [[0.0, 0.0, 0.0], [0.0, 0.0, 0.8], [0.3, 0.0, 0.8]] }
"""


def test_a_turning_head_drives_the_roots_and_moves_the_collider():
    scene = scene_from_text(TURN, "turn.toml", Path("."))
    s = scene.system
    roots = np.flatnonzero(s.fixed)
    assert np.array_equal(roots, np.flatnonzero(s.driven)) and len(roots) == 60
    x0 = s.x[roots].copy()
    sim = pt.Simulator(s, scene.dt, scene.integrator)
    sim.step(60)
    motion = pt.RigidMotion([0.0, 0.1, 0.25], rotations=[[0.0, 0.0, 0.0], [0.0, 0.0, 0.8], [0.3, 0.0, 0.8]])
    x, v = motion.apply(x0, sim.time)
    assert np.abs(s.x[roots] - x).max() <= 1e-15 and np.abs(s.v[roots] - v).max() <= 1e-15
    free = ~s.fixed
    assert np.linalg.norm(s.x[free], axis=1).min() >= 0.1 * (1 - 1e-3)  # the hair stays outside the moving head


def test_a_resumed_run_of_a_turning_head_is_bit_identical(tmp_path, capsys):
    scene = tmp_path / "turn.toml"
    scene.write_text(TURN)
    one, two = tmp_path / "one", tmp_path / "two"
    common = ["--no-preview", "--quiet"]
    assert main(["run", str(scene), "--out", str(one), *common]) == 0
    assert main(["run", str(scene), "--out", str(two), "--pause-at", "30", *common]) == 0
    assert main(["resume", str(two / "turn.h5"), *common]) == 0
    a, b = load(one / "turn.h5"), load(two / "turn.h5")
    assert a.steps.tolist() == b.steps.tolist()
    for field in ("times", "positions", "velocities"):
        assert np.array_equal(getattr(a, field), getattr(b, field)), field
    roots = np.flatnonzero(scene_from_text(TURN, "turn.toml", Path(".")).system.fixed)
    assert np.abs(a.velocities[len(a.steps) // 2][roots]).max() > 0.01  # the trajectory records the driven state


def test_drives_tables_and_their_refusals():
    rope = "[simulation]\nsteps = 1\n[rope]\npoints = 6\nfixed = 'start'\n"
    shake = "[[drives]]\nparticles = [5]\ntimes = [0.0, 1.0]\ntranslations = [[0.0, 0.0, 0.0], [0.0, 0.0, 0.1]]\n"
    s = scene_from_text(rope + shake, "r.toml", Path(".")).system
    assert s.driven.tolist() == [False] * 5 + [True] and s.fixed[0]
    for text, message in (
        (rope + "[[drives]]\nparticles = [9]\ntimes = [0.0]\n", r"\[\[drives\]\] #1: indices.*9"),
        (rope + "[[drives]]\ntimes = [0.0]\n", r"\[\[drives\]\] #1: missing required key 'particles'"),
        (rope + "[[drives]]\nparticles = [5]\n", r"\[\[drives\]\] #1: a motion needs times"),
        (rope + "[[drives]]\nparticles = [5]\ntimes = [1.0, 0.5]\n", r"\[\[drives\]\] #1: times must be"),
        (rope + "[[drives]]\nparticles = [5]\ntimes = [0.0]\nrotation = [[0.0, 0.0, 1.0]]\n",
         r"\[\[drives\]\] #1.*rotation.*rotations"),
        (rope + shake + shake, r"\[\[drives\]\] #2: particle 5 is already driven"),
    ):  # fmt: skip
        with pytest.raises(SceneError, match=message):
            scene_from_text(text, "r.toml", Path("."))


def test_a_head_mesh_replaces_the_sphere_and_moves_with_the_head(tmp_path):
    import trimesh

    trimesh.creation.icosphere(subdivisions=4, radius=0.1).export(tmp_path / "head.obj")
    text = TURN.replace("[hair]\n", '[hair]\nhead_mesh = "head.obj"\n')
    s = scene_from_text(text, "turn.toml", tmp_path).system
    (mesh,) = [t for t in s.terms if isinstance(t, pt.MeshCollider)]
    assert not any(isinstance(t, pt.Sphere) for t in s.terms) and mesh.motion is not None
    pt.Simulator(s, 1 / 240).step(20)
    assert mesh.signed_distance(s.x[~s.fixed]).min() >= -1e-3  # outside the turning mesh, to its penetration
    with pytest.raises(SceneError, match=r"\[hair\] head_mesh: .*does not exist"):
        scene_from_text(text.replace("head.obj", "nohead.obj"), "turn.toml", tmp_path)
    spec = '[[terms]]\ntype = "MeshCollider"\nmesh = "head.obj"\nstiffness = 100.0\n'
    rope = scene_from_text("[simulation]\nsteps = 1\n[rope]\npoints = 6\n" + spec, "r.toml", tmp_path).system
    assert any(isinstance(t, pt.MeshCollider) for t in rope.terms)


def test_the_strand_solver_takes_a_moving_head_natively_and_agrees_with_the_general_path():
    out = {}
    for solver in ("strands", "general"):
        scene = scene_from_text(TURN, "turn.toml", Path("."))
        sim = pt.Simulator(scene.system, scene.dt, scene.integrator, solver=solver)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            sim.step(40)
        out[solver] = scene.system.x.copy()
        if solver == "strands":
            plan = sim.integrator._plan
            assert any(isinstance(t, pt.Sphere) for t in plan.native) and not any(
                isinstance(t, pt.Sphere) for t in plan.others
            )
    assert np.abs(out["strands"] - out["general"]).max() <= 1e-9
