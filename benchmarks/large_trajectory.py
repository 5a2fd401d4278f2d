"""Exports and the viewer on a synthetic 1,000,000-particle hair trajectory.

    .venv/bin/python benchmarks/large_trajectory.py [--browser SEGMENTS ...] [--folder DIR]

Writes 62,500 straight strands of 16 points (4 frames) with TrajectoryWriter,
then times: opening the viewer and showing frames (server side, and the bytes
of one frame's line segments), and the USD, VTK and .hair exports of all 4
frames; with ``--browser``, headless Chromium loading the page and moving the
slider, once per segment limit given. Peak memory is the process's VmHWM.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import potentia as pt
from potentia.io import TrajectoryWriter
from potentia.viz.viewer import TrajectoryViewer

STRANDS, POINTS, FRAMES = 62_500, 16, 4


def peak_mib() -> float:
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM"):
            return int(line.split()[1]) / 1024
    return float("nan")


def write(path: Path, strands: int = STRANDS, points: int = POINTS, frames: int = FRAMES, fixed_points: int = 0,
          precision: str = "float64") -> None:  # fmt: skip
    """Straight strands of 0.25 m from random roots on a sphere of radius 0.1 m; ``fixed_points`` of each fixed."""
    rng = np.random.default_rng(0)
    roots = rng.normal(size=(strands, 3))
    roots *= 0.1 / np.linalg.norm(roots, axis=1, keepdims=True)
    s = np.linspace(0.0, 0.25, points)
    x = (roots[:, None, :] * (1 + s[None, :, None] / 0.1)).reshape(-1, 3)
    n = len(x)
    index = np.arange(n).reshape(strands, points)
    fixed = np.zeros(n, bool)
    fixed[index[:, :fixed_points].ravel()] = True
    with TrajectoryWriter(path, np.full(n, 1e-4), fixed, {"scene": "", "scene_name": "large"},
                          {"strands": index}, precision=precision) as w:  # fmt: skip
        for i in range(frames):
            w.append(i, 0.01 * i, x + 0.001 * i, np.zeros_like(x), 0.0, 0.0)


def browser(path: Path, segments: int) -> None:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "viz"))
    from browser import chromium_driver
    from selenium.webdriver.common.by import By
    from selenium.webdriver.common.keys import Keys

    def wait(text: str) -> None:
        while text not in driver.find_element(By.TAG_NAME, "body").text:
            time.sleep(0.2)

    with TrajectoryViewer(path, max_segments=segments) as viewer:
        driver = chromium_driver()
        try:
            t0 = time.perf_counter()
            driver.get(viewer.url)
            wait(f"frame 1 of {FRAMES}")
            t1 = time.perf_counter()
            thumb = driver.find_element(By.CSS_SELECTOR, "[role=slider]")
            thumb.click()
            thumb.send_keys(Keys.END)
            wait(f"frame {FRAMES} of {FRAMES}")
            t2 = time.perf_counter()
        finally:
            driver.quit()
    print(f"browser, {len(viewer._seg_a):,} segments: first frame {t1 - t0:.1f} s, slider to the last {t2 - t1:.1f} s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--browser", type=int, nargs="*", default=[], metavar="SEGMENTS")
    parser.add_argument("--folder", type=Path, default=None)
    args = parser.parse_args()
    folder = args.folder or Path(tempfile.mkdtemp(prefix="potentia-large-"))
    path = folder / "large.h5"
    write(path)
    print(f"{STRANDS * POINTS:,} particles, {FRAMES} frames: {path} ({path.stat().st_size / 2**20:.0f} MiB)")
    t0 = time.perf_counter()
    with TrajectoryViewer(path) as viewer:
        t1 = time.perf_counter()
        shows = []
        for i in range(1, FRAMES):
            a = time.perf_counter()
            viewer.show(i)
            shows.append(time.perf_counter() - a)
        payload = len(viewer._seg_a) * 2 * 3 * 4
        print(f"viewer: open {t1 - t0:.2f} s, {len(viewer._seg_a):,} segments drawn (every {viewer.strands_every} "
              f"strand), show a frame {min(shows):.3f}–{max(shows):.3f} s, {payload / 1e6:.1f} MB of segments "
              f"per frame; peak {peak_mib():.0f} MiB")  # fmt: skip
    for fmt, out in (("usd", folder / "large.usdc"), ("vtk", folder / "large.pvd"), ("hair", folder / "large_hair")):
        a = time.perf_counter()
        pt.export(path, fmt, out, force=True)
        print(f"export {fmt}: {time.perf_counter() - a:.2f} s for {FRAMES} frames")
    print(f"peak memory after the exports: {peak_mib():.0f} MiB")
    for segments in args.browser:
        browser(path, segments)


if __name__ == "__main__":
    main()
