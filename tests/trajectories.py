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


class LiveWriter:
    """A TrajectoryWriter in another process, as a running simulation: it writes ``pause_at`` frames,
    waits for :meth:`resume`, writes the rest and waits for :meth:`finish` to close the file.

    Frame i has positions ``frame_positions(i, n)``, time 0.5 i, kinetic energy i.
    """

    def __init__(self, path: Path, n: int, frames: int, pause_at: int, connectivity: dict | None = None) -> None:
        import subprocess
        import sys
        import textwrap

        conn = {k: v.tolist() for k, v in (connectivity or {}).items()}
        script = textwrap.dedent(f"""
            import sys, numpy as np
            from potentia.io import TrajectoryWriter
            conn = {{k: np.array(v) for k, v in {conn!r}.items()}}
            w = TrajectoryWriter({str(path)!r}, np.ones({n}), np.zeros({n}, bool), {{"scene": "x"}}, conn)
            for i in range({frames}):
                if i == {pause_at}:
                    print("paused", flush=True)
                    sys.stdin.readline()
                x = np.random.default_rng(i).normal(size=({n}, 3))
                w.append(i, 0.5 * i, x, np.zeros(({n}, 3)), float(i), 0.0)
            print("written", flush=True)
            sys.stdin.readline()
            w.close()
        """)
        self.proc = subprocess.Popen([sys.executable, "-c", script], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     text=True)  # fmt: skip
        self._expect("paused")

    def _expect(self, word: str) -> None:
        line = self.proc.stdout.readline().strip()
        assert line == word, f"the writer said {line!r}, not {word!r}"

    def resume(self) -> None:
        """Let the writer write its remaining frames, and wait until they are flushed."""
        self.proc.stdin.write("go\n")
        self.proc.stdin.flush()
        self._expect("written")

    def finish(self) -> int:
        """Close the file and wait for the writer; returns its exit code."""
        self.proc.communicate("done\n", timeout=30)
        return self.proc.returncode


def frame_positions(i: int, n: int):
    """The positions LiveWriter writes as frame i."""
    import numpy as np

    return np.random.default_rng(i).normal(size=(n, 3))
