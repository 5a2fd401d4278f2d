"""Import potentia's USD exports into Blender (the ``bpy`` wheel) and compare with the trajectory.

Not part of ``make test``: the ``bpy`` wheel is about 0.5 GB. Run by hand::

    python3.11 -m venv /tmp/bpyenv && /tmp/bpyenv/bin/pip install bpy==4.2.0
    .venv/bin/python tests/external/check_blender_import.py /tmp/bpyenv/bin/python

It writes a hair and a cloth trajectory, exports each to USD, imports the
stages in Blender with its own USD importer, and checks the scene's frame rate
and frame range and, at every frame, the imported points against the
trajectory (world coordinates, metres). Prints one line per check and exits 1
on a mismatch.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

IN_BLENDER = r"""
import json, sys
import bpy
import numpy as np
usd, prim_name, out = sys.argv[-3:]
bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.wm.usd_import(filepath=usd, set_frame_range=True)
scene = bpy.context.scene
obj = next(o for o in scene.objects if o.name.startswith(prim_name))
frames = {}
for frame in range(scene.frame_start, scene.frame_end + 1):
    scene.frame_set(frame)
    ev = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
    data = ev.data
    pts = data.points if obj.type == "CURVES" else data.vertices
    local = np.array([p.position if obj.type == "CURVES" else p.co for p in pts], dtype=float)
    world = local @ np.array(ev.matrix_world)[:3, :3].T + np.array(ev.matrix_world)[:3, 3]
    frames[frame] = world.tolist()
json.dump({"fps": scene.render.fps / scene.render.fps_base, "start": scene.frame_start, "end": scene.frame_end,
           "type": obj.type, "unit_scale": scene.unit_settings.scale_length, "frames": frames}, open(out, "w"))
"""


def main(blender_python: str) -> int:
    from trajectories import trajectory

    import potentia as pt
    from potentia.io import TrajectoryFile
    from potentia.io.topology import layout

    failures = 0
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        (tmp / "in_blender.py").write_text(IN_BLENDER)
        for name, prim, fps in (("hair", "strands", None), ("hair", "strands", 24.0), ("cloth", "cloth", None)):
            folder = tmp / f"{name}-{fps}"
            folder.mkdir()
            h5 = trajectory(folder, name)
            usd = pt.export(h5, "usd", folder / f"{name}.usdc", fps=fps)
            out = tmp / f"{name}.json"
            run = subprocess.run([blender_python, str(tmp / "in_blender.py"), str(usd), prim, str(out)],
                                 capture_output=True, text=True)  # fmt: skip
            if run.returncode != 0:
                print(f"{name}: Blender failed:\n{run.stderr[-2000:]}")
                return 1
            got = json.loads(out.read_text())
            with TrajectoryFile(h5) as f:
                rate = fps or 1.0 / float(np.median(np.diff(f.times)))
                drawn = layout(f.connectivity, f.n_particles)
                order = np.concatenate(drawn.lines) if name == "hair" else drawn.grid.ravel()
                times = f.times.copy()
                xs = np.array([f.frame(i)[0][order] for i in range(f.n_frames)])
            first, last = round(times[0] * rate), int(np.floor(times[-1] * rate + 1e-9))
            label = f"{name} (fps {'default' if fps is None else f'{fps:g}'})"
            print(f"{label}: Blender object {got['type']}, scene {got['fps']:g} fps, frames {got['start']}..{got['end']}; "
                  f"stage {rate:g} time codes/s, codes {first}..{last}")  # fmt: skip
            failures += (got["start"], got["end"]) != (first, last)
            worst = 0.0
            for frame in range(first, last + 1):
                t = frame / rate  # Blender frame k is time code k: the trajectory at t = k / rate, linearly
                j = min(int(np.searchsorted(times, t, side="right")) - 1, len(times) - 2)
                w = (t - times[j]) / (times[j + 1] - times[j])
                expected = (1 - w) * xs[j] + w * xs[j + 1]
                worst = max(worst, float(np.abs(np.array(got["frames"][str(frame)]) - expected).max()))
            print(f"{label}: largest difference of imported points over all frames: {worst:.2e} m")
            failures += worst > 1e-6
            if abs(got["fps"] - rate) > 1e-6 * rate:
                print(f"{label}: NOTE Blender's scene runs at {got['fps']:g} fps, not the stage's {rate:g}: "
                      "it plays at the simulated speed only after setting its frame rate")  # fmt: skip
    print("all checks pass" if not failures else f"{failures} checks FAIL")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
