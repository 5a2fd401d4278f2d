"""Small trajectories for the export and viewer tests, written by ``potentia run``."""

from __future__ import annotations

from pathlib import Path

from potentia.cli import main

SCENES = {
    # 10 strands of 6 points, 5 frames
    "hair": """[simulation]\ndt = 0.004\nsteps = 12\nrecord_every = 3\n
[hair]\nstrands = 10\npoints = 6\ncurl = 0.004\n""",
    # a 6 × 5 sheet, 4 frames
    "cloth": """[simulation]\ndt = 0.005\nsteps = 9\nrecord_every = 3\n
[cloth]\nnx = 6\nny = 5\n""",
    # three bodies: particles on no strand and no grid
    "orbit": """[simulation]\ndt = 0.01\nsteps = 6\nrecord_every = 2\nintegrator = "verlet"\ngravity = [0.0, 0.0, 0.0]\n
[orbit]\nG = 1.0\n[[orbit.bodies]]\nmass = 1.0\nposition = [0.0, 0.0, 0.0]\n
[[orbit.bodies]]\nmass = 0.01\nposition = [1.0, 0.0, 0.0]\nvelocity = [0.0, 1.0, 0.0]\n
[[orbit.bodies]]\nmass = 0.01\nposition = [0.0, 2.0, 0.0]\nvelocity = [-0.7, 0.0, 0.0]\n""",
    # two springs between three particles, and a fourth particle on none: lines are springs
    "springs": """[simulation]\ndt = 0.01\nsteps = 4\nrecord_every = 2\ngravity = [0.0, 0.0, 0.0]\n
[particles]\npositions = [[0.0, 0.0, 0.0], [1.2, 0.0, 0.0], [1.0, 1.0, 0.0], [3.0, 0.0, 0.0]]\n
[[terms]]\ntype = "Spring"\npairs = [[0, 1], [1, 2]]\nstiffness = 10.0\nrest_length = 1.0\n""",
}


def trajectory(folder: Path, name: str, text: str | None = None) -> Path:
    """Run the scene ``name`` of SCENES (or ``text``) into ``folder`` and return the .h5 path."""
    scene = folder / f"{name}.toml"
    scene.write_text(text or SCENES[name])
    assert main(["run", str(scene), "--out", str(folder), "--no-preview", "--quiet"]) == 0
    return folder / f"{name}.h5"
