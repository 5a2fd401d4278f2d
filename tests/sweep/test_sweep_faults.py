"""Real processes: a worker killed with SIGKILL mid-member, and Ctrl-C on the sweep, lose nothing.

A member whose worker is killed is given to another worker by Dask and continues from its file there; a
sweep stopped with Ctrl-C exits 130 and the same command continues it. Either way every member ends the
same, bit for bit, as a plain ``potentia run`` of its scene.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import potentia as pt
from potentia.cli import main
from potentia.io import TrajectoryFile, TrajectoryFileError
from potentia.scenes import load_scene
from potentia.sweep.members import expand

distributed = pytest.importorskip("distributed")
pd = pytest.importorskip("pandas")

FIELDS = ("times", "steps", "positions", "velocities", "kinetic_energy", "potential_energy")
DASK = str(Path(sys.executable).with_name("dask"))
#: Long enough that a member is still running when it is killed, on a loaded machine too.
STEPS = 1600


def frames(path: Path) -> int:
    try:
        with TrajectoryFile(path) as f:
            return f.n_frames
    except (TrajectoryFileError, OSError):
        return 0


def direct_runs(tmp_path: Path, stiffness: list[float]) -> dict[str, Path]:
    """Each member's scene run by ``potentia run``, without any kill: member name -> trajectory."""
    base = load_scene("rope")
    out = {}
    for member in expand(base.text, base.label, {"rope.stiffness": stiffness}):
        scene = tmp_path / "direct" / f"{member.name}.toml"
        scene.parent.mkdir(parents=True, exist_ok=True)
        scene.write_text(member.text)
        folder = tmp_path / "direct" / member.name
        assert main(["run", str(scene), "--steps", str(STEPS), "--out", str(folder), "--no-preview", "--quiet"]) == 0
        out[member.name] = folder / "rope.h5"
    return out


def assert_bit_identical(a: Path, b: Path) -> None:
    ta, tb = pt.load(a), pt.load(b)
    for field in FIELDS:
        assert np.array_equal(getattr(ta, field), getattr(tb, field)), (a, field)


def stop(processes: list[subprocess.Popen]) -> None:
    for p in processes:
        if p.poll() is None:
            p.kill()
    for p in processes:
        try:
            p.wait(timeout=30)
        except subprocess.TimeoutExpired:
            pass


def test_a_worker_killed_mid_member_has_its_member_resumed_elsewhere_bit_for_bit(tmp_path):
    deadline = time.monotonic() + 420
    logs = tmp_path / "logs"
    logs.mkdir()
    scheduler_file = tmp_path / "scheduler.json"
    processes = []

    def start(args, name):
        log = open(logs / name, "w")  # noqa: SIM115 -- closed with the process
        p = subprocess.Popen(args, stdout=log, stderr=subprocess.STDOUT, cwd=tmp_path)
        processes.append(p)
        return p

    client = None
    try:
        start([DASK, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard", "--scheduler-file",
               str(scheduler_file)], "scheduler")  # fmt: skip
        while not scheduler_file.exists():
            assert time.monotonic() < deadline and processes[0].poll() is None, (logs / "scheduler").read_text()
            time.sleep(0.1)
        address = json.loads(scheduler_file.read_text())["address"]
        workers = [start([DASK, "worker", address, "--nworkers", "1", "--nthreads", "1", "--no-nanny",
                          "--no-dashboard", "--host", "127.0.0.1"], f"worker{i}") for i in range(2)]  # fmt: skip
        client = distributed.Client(address, timeout=60, set_as_default=False)
        client.wait_for_workers(2, timeout=max(10.0, deadline - time.monotonic()))
        pids = client.run(os.getpid)
        assert sorted(pids.values()) == sorted(p.pid for p in workers)

        out = tmp_path / "sweep"
        stiffness = [500.0, 1000.0, 2000.0]
        sweep = start([sys.executable, "-m", "potentia", "sweep", "rope", "--vary",
                       "rope.stiffness=" + ",".join(map(str, stiffness)), "--steps", str(STEPS), "--out", str(out),
                       "--scheduler", address, "--no-preview"], "sweep")  # fmt: skip
        killed = None
        while killed is None:  # the worker of the first member that has written 40 frames
            assert time.monotonic() < deadline and sweep.poll() is None, (logs / "sweep").read_text()
            for name in (f"rope.stiffness={k}_seed=0" for k in stiffness):
                if frames(out / name / "rope.h5") >= 40:
                    holders = [a for a, keys in client.processing().items() if any(name in str(k) for k in keys)]
                    if holders:
                        killed = (name, holders[0])
                        os.kill(pids[holders[0]], signal.SIGKILL)
                        break
            time.sleep(0.02)
        name, address_killed = killed
        assert frames(out / name / "rope.h5") < STEPS // 4 + 1  # killed part-way
        try:
            sweep.wait(timeout=max(10.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            raise AssertionError((logs / "sweep").read_text()) from None
        assert sweep.returncode == 0, (logs / "sweep").read_text()
        df = pd.read_parquet(out / "summary.parquet").set_index("member")
        assert (df["status"] == "done").all()
        survivor = next(a for a in pids if a != address_killed)
        assert df.loc[name, "resumed_from"] > 0 and df.loc[name, "worker"] == survivor
        for member, path in direct_runs(tmp_path, stiffness).items():
            assert_bit_identical(out / member / "rope.h5", path)
    finally:
        if client is not None:
            client.close()
        stop(processes)


def test_ctrl_c_stops_the_sweep_with_130_and_the_same_command_continues_it(tmp_path, dask_client):
    out = tmp_path / "sweep"
    stiffness = [500.0, 1000.0]
    args = ["sweep", "rope", "--vary", "rope.stiffness=" + ",".join(map(str, stiffness)), "--steps", str(STEPS),
            "--out", str(out), "--no-preview"]  # fmt: skip
    # SIGINT as on a terminal: a suite started from a background job inherits it ignored, which a child keeps
    p = subprocess.Popen([sys.executable, "-m", "potentia", *args, "--workers", "1"], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, start_new_session=True,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))  # fmt: skip
    try:
        first = out / f"rope.stiffness={stiffness[0]}_seed=0" / "rope.h5"
        end = time.monotonic() + 240
        while frames(first) < 20:
            assert time.monotonic() < end and p.poll() is None, p.communicate()
            time.sleep(0.02)
        os.killpg(p.pid, signal.SIGINT)  # as Ctrl-C on a terminal: the sweep and its cluster's workers
        _, err = p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(timeout=30)
    assert p.returncode == 130, err
    assert "Traceback" not in err and "interrupted" in err
    stopped = pd.read_csv(out / "summary.csv")
    assert set(stopped["status"]) == {"pending"}
    assert 0 < frames(first) < STEPS // 4 + 1
    assert main([*args, "--scheduler", dask_client.scheduler.address]) == 0
    df = pd.read_csv(out / "summary.csv").set_index("member")
    assert df.loc[f"rope.stiffness={stiffness[0]}_seed=0", "resumed_from"] > 0
    for member, path in direct_runs(tmp_path, stiffness).items():
        assert_bit_identical(out / member / "rope.h5", path)
