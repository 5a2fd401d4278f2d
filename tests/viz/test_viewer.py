"""``potentia view`` in a real browser: the scene renders, the frame count shows, the slider moves time."""

from __future__ import annotations

import re
import signal
import socket
import subprocess
import sys
import time

import numpy as np
import pytest
from browser import chromium_driver
from PIL import Image
from trajectories import LiveWriter, frame_positions, trajectory

from potentia.io import TrajectoryFile
from potentia.viz.viewer import STRAND_COLOR, TrajectoryViewer

pytest.importorskip("viser", reason="the viewer needs viser (pip install 'potentia[view]'; make test installs it)")
pytest.importorskip("selenium", reason="the browser test needs selenium (make test installs it)")
from selenium.webdriver.common.by import By  # noqa: E402
from selenium.webdriver.common.keys import Keys  # noqa: E402


def _wait_for(driver, pattern: str, timeout: float = 60.0) -> re.Match:
    deadline = time.monotonic() + timeout
    text = ""
    while time.monotonic() < deadline:
        text = driver.find_element(By.TAG_NAME, "body").text
        match = re.search(pattern, text)
        if match:
            return match
        time.sleep(0.25)
    raise AssertionError(f"the page never showed {pattern!r}; it shows: {text[:600]!r}")


def _strand_pixels(png: bytes, tmp_path) -> int:
    (tmp_path / "shot.png").write_bytes(png)
    rgb = np.asarray(Image.open(tmp_path / "shot.png").convert("RGB")).astype(int)
    scene = rgb[:, : int(rgb.shape[1] * 0.7)]  # left of the control panel
    return int((np.abs(scene - np.array(STRAND_COLOR)).max(axis=2) < 60).sum())


@pytest.fixture(scope="module")
def hair_file(tmp_path_factory):
    return trajectory(tmp_path_factory.mktemp("view"), "hair")


def test_view_renders_and_the_slider_moves_time(hair_file, tmp_path):
    with TrajectoryFile(hair_file) as f:
        n, times = f.n_frames, f.times.copy()
    proc = subprocess.Popen([sys.executable, "-m", "potentia", "view", str(hair_file)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)  # fmt: skip
    driver = None
    try:
        line = proc.stdout.readline()
        match = re.search(r"\((\d+) frames\) at (http://127\.0\.0\.1:(\d+))", line)
        assert match, f"potentia view printed {line!r}; stderr: {proc.stderr.read() if proc.poll() is not None else ''}"
        assert int(match.group(1)) == n
        url, port = match.group(2), int(match.group(3))
        driver = chromium_driver()
        driver.get(url)
        shown = _wait_for(driver, r"frame (\d+) of (\d+) · t = ([0-9.]+) s")
        assert (int(shown.group(1)), int(shown.group(2))) == (1, n)
        assert float(shown.group(3)) == pytest.approx(times[0], abs=1e-4)
        # the strands are drawn: many pixels of their colour in the 3D view (a blank canvas has none)
        deadline = time.monotonic() + 30
        while (count := _strand_pixels(driver.get_screenshot_as_png(), tmp_path)) < 500 and time.monotonic() < deadline:
            time.sleep(0.5)
        assert count >= 500, f"only {count} strand-coloured pixels: the scene did not render"
        # move the slider to the end with the keyboard, and the time follows
        thumb = driver.find_element(By.CSS_SELECTOR, "[role=slider]")
        thumb.click()
        thumb.send_keys(Keys.END)
        last = _wait_for(driver, rf"frame {n} of {n} · t = ([0-9.]+) s")
        assert float(last.group(1)) == pytest.approx(times[-1], abs=1e-4)
        thumb.send_keys(Keys.HOME)
        _wait_for(driver, rf"frame 1 of {n} · t = {times[0]:.4f} s")
        # play: the frame advances on its own
        driver.find_element(By.XPATH, "//button[normalize-space()='Play']").click()
        _wait_for(driver, rf"frame [2-{n}] of {n}")
    finally:
        if driver is not None:
            driver.quit()
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    assert "stopped" in out
    with pytest.raises(OSError):  # the server is gone
        socket.create_connection(("127.0.0.1", port), timeout=1).close()


def _listening(port: int) -> list[str]:
    """Local addresses (hex, as the kernel lists them) of the sockets listening on ``port``."""
    found = []
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        with open(table) as fh:
            for row in fh.readlines()[1:]:
                local, state = row.split()[1], row.split()[3]
                address, hex_port = local.split(":")
                if int(hex_port, 16) == port and state == "0A":  # 0A: LISTEN
                    found.append(address)
    return found


def test_viewer_listens_on_localhost_only(hair_file):
    with TrajectoryViewer(hair_file) as viewer:
        port = viewer.server.get_port()
        assert viewer.url == f"http://127.0.0.1:{port}"
        assert _listening(port) == ["0100007F"]  # 127.0.0.1, and nothing on another address or on IPv6
        socket.create_connection(("127.0.0.1", port), timeout=2).close()


def test_viewer_streams_frames_and_caps_what_it_draws(hair_file):
    with TrajectoryViewer(hair_file, max_segments=10) as viewer:
        assert viewer.strands_every == 5  # 10 strands of 5 segments: every 5th strand keeps 10 segments
        assert len(viewer._seg_a) == 10
        viewer.show(3)
        assert viewer.frame == 3
        with TrajectoryFile(hair_file) as f:
            x, _ = f.frame(3)
        np.testing.assert_allclose(viewer._lines.points[:, 0], x[viewer._seg_a].astype(np.float32))


def test_viewer_draws_cloth_as_a_surface_and_loose_particles_as_points(tmp_path):
    cloth, orbit = trajectory(tmp_path, "cloth"), trajectory(tmp_path, "orbit")
    with TrajectoryViewer(cloth) as viewer, TrajectoryFile(cloth) as f:
        assert viewer._lines is None and viewer._points is None
        viewer.show(f.n_frames - 1)
        np.testing.assert_allclose(viewer._mesh.vertices, f.frame(f.n_frames - 1)[0].astype(np.float32))
        np.testing.assert_allclose(viewer._pins.points, f.frame(f.n_frames - 1)[0][f.fixed].astype(np.float32))
    with TrajectoryViewer(orbit) as viewer, TrajectoryFile(orbit) as f:
        assert viewer._lines is None and viewer._mesh is None
        viewer.show(2)
        np.testing.assert_allclose(viewer._points.points, f.frame(2)[0].astype(np.float32))


def test_viewer_follows_a_running_simulation(tmp_path):
    """Frames that a writer in another process flushes reach the page within about a second."""
    path = tmp_path / "live.h5"
    writer = LiveWriter(path, 6, frames=5, pause_at=2, connectivity={"strands": np.arange(6).reshape(2, 3)})
    try:
        with TrajectoryViewer(path) as viewer:
            assert viewer.n_frames == 2 and viewer._slider.max == 1
            writer.resume()
            deadline = time.monotonic() + 10
            # the follower thread counts the frames, then moves the slider: wait for both (a loaded machine
            # showed the count at 5 with the slider not yet moved)
            while (viewer.n_frames < 5 or viewer._slider.max < 4) and time.monotonic() < deadline:
                time.sleep(0.1)
            assert viewer.n_frames == 5 and viewer._slider.max == 4
            assert "frame 1 of 5" in viewer._status.content
            viewer.show(4)
            np.testing.assert_allclose(viewer._lines.points[0, 0], frame_positions(4, 6)[0], rtol=1e-6)
    finally:
        assert writer.finish() == 0
