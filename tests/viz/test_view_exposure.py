"""``potentia view`` serves the page and the trajectory's frames, and nothing else, on loopback unless told."""

from __future__ import annotations

import http.client
import re
import signal
import subprocess
import sys

import pytest
from trajectories import trajectory

pytest.importorskip("viser", reason="the viewer needs viser (pip install 'potentia[view]'; make test installs it)")
from potentia.viz.viewer import TrajectoryViewer  # noqa: E402


@pytest.fixture(scope="module")
def hair_file(tmp_path_factory):
    return trajectory(tmp_path_factory.mktemp("exposure"), "hair")


def _get(port: int, target: str) -> tuple[int, bytes]:
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
    try:
        conn.putrequest("GET", target, skip_accept_encoding=True)  # the target exactly as written
        conn.endheaders()
        response = conn.getresponse()
        return response.status, response.read()
    finally:
        conn.close()


def test_the_server_serves_the_page_and_no_other_file(hair_file, tmp_path):
    secret = tmp_path / "secret.txt"
    secret.write_text("not for the network")
    with TrajectoryViewer(hair_file) as viewer:
        port = viewer.server.get_port()
        status, body = _get(port, "/")
        assert status == 200 and b"<html" in body.lower()
        targets = [
            "/../../../../../../etc/passwd",
            "/%2e%2e/%2e%2e/%2e%2e/%2e%2e/%2e%2e/etc/passwd",
            "/..%2f..%2f..%2f..%2f..%2fetc%2fpasswd",
            "/..\\..\\..\\..\\..\\etc\\passwd",
            "//etc/passwd",
            f"/{hair_file}",
            f"/%2f{str(secret).lstrip('/')}",
            f"/../../../../../../..{secret}",
        ]
        for target in targets:
            status, body = _get(port, target)
            assert status == 404, (target, status)
            assert b"root:" not in body and b"not for the network" not in body and b"HDF" not in body, target


def _view_and_stop(*args) -> tuple[str, int, str]:
    """Start ``potentia view ARGS``, read its address line, stop it with Ctrl-C: (line, exit code, stderr)."""
    proc = subprocess.Popen([sys.executable, "-m", "potentia", "view", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)  # fmt: skip
    try:
        line = proc.stdout.readline()
    finally:
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    return line, proc.returncode, err


def test_view_warns_in_one_line_when_listening_beyond_loopback(hair_file):
    line, code, err = _view_and_stop(str(hair_file), "--host", "0.0.0.0")
    assert re.search(r"at http://0\.0\.0\.0:\d+", line), line
    assert code == 0
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "warning: listening on 0.0.0.0" in lines[0] and "from the network" in lines[0], err


def test_view_on_loopback_says_nothing_and_refuses_a_foreign_address(hair_file):
    line, code, err = _view_and_stop(str(hair_file))
    assert re.search(r"at http://127\.0\.0\.1:\d+", line), line
    assert code == 0 and err == ""
    bad = subprocess.run([sys.executable, "-m", "potentia", "view", str(hair_file), "--host", "192.0.2.1"],
                         capture_output=True, text=True, timeout=60)  # fmt: skip
    assert bad.returncode == 2
    lines = bad.stderr.strip().splitlines()
    assert len(lines) == 1 and "cannot listen on 192.0.2.1:0" in lines[0], bad.stderr
