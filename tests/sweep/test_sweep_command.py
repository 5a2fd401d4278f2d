"""potentia sweep on the command line: exit codes 0, 1 and 2, one-line errors, --plot."""

from __future__ import annotations

import importlib.util
import socket
import time

import pytest

from potentia.cli import main
from potentia.sweep import cluster

pytest.importorskip("distributed")
pd = pytest.importorskip("pandas")


def one_error_line(err: str) -> str:
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("potentia: error: ") and "Traceback" not in err, err
    return lines[0]


@pytest.fixture(scope="module")
def done_sweep(dask_client, tmp_path_factory):
    out = tmp_path_factory.mktemp("cli")
    code = main(["sweep", "rope", "--vary", "rope.stiffness=500.0,2000.0", "--vary", "rope.points=10,20", "--steps",
                 "40", "--out", str(out), "--scheduler", dask_client.scheduler.address, "--no-preview"])  # fmt: skip
    return code, out


def test_a_sweep_on_a_scheduler_exits_0(done_sweep, capsys):
    code, out = done_sweep
    assert code == 0
    df = pd.read_parquet(out / "summary.parquet")
    assert len(df) == 4 and (df["status"] == "done").all() and df["steps"].tolist() == [40] * 4
    assert (out / "rope.stiffness=2000.0_rope.points=20_seed=0" / "rope.h5").is_file()


def test_plot_draws_a_metric_against_a_varied_key(done_sweep, capsys):
    _, out = done_sweep
    assert main(["sweep", "--plot", str(out), "rope.stiffness", "max_stretch"]) == 0
    png = out / "plot_rope.stiffness_max_stretch.png"
    assert f"wrote {png}" in capsys.readouterr().out
    from PIL import Image

    with Image.open(png) as image:
        assert image.size[0] >= 600
    assert main(["sweep", "--plot", str(out), "rope.points"]) == 0  # total energy by default
    assert (out / "plot_rope.points_total_energy.png").is_file()


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["rope.stifness"], "'rope.stifness' is not a varied key of the sweep in"),
        (["rope.stiffness", "max_strech"], "did you mean 'max_stretch'"),
        (["rope.stiffness", "worker"], "is not a metric"),
        ([], "--plot takes DIR KEY [METRIC]"),
    ],
)
def test_plot_refuses_an_unknown_key_or_metric(done_sweep, capsys, args, words):
    _, out = done_sweep
    assert main(["sweep", "--plot", str(out), *args]) == 2
    assert words in one_error_line(capsys.readouterr().err)


def test_plot_of_a_folder_without_a_sweep(tmp_path, capsys):
    assert main(["sweep", "--plot", str(tmp_path), "rope.stiffness"]) == 2
    assert "holds no sweep summary" in one_error_line(capsys.readouterr().err)


def test_a_failed_member_exits_1_in_one_line(dask_client, tmp_path, capsys):
    code = main(["sweep", "rope", "--vary", "rope.points=-3,5", "--steps", "10", "--out", str(tmp_path),
                 "--scheduler", dask_client.scheduler.address, "--no-preview"])  # fmt: skip
    assert code == 1
    out, err = capsys.readouterr()
    line = one_error_line(err)
    assert "1 of 2 members did not complete" in line and "[rope] points: must be >= 2, got -3" in line
    assert "failed: rope.points=-3_seed=0: built-in scene rope: [rope] points: must be >= 2" in out
    assert pd.read_csv(tmp_path / "summary.csv")["status"].tolist() == ["failed", "done"]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--vary", "rope.stiffness"], "expected KEY=V1,V2,..."),
        (["--vary", "rope.stiffness=1,,2"], "an empty value"),
        (["--vary", "rope.fixed=start"], "is not a TOML literal"),
        (["--vary", "rope.stifness=1"], "did you mean 'rope.stiffness'"),
        (["--vary", "rope.stiffness=1", "--vary", "rope.stiffness=2"], "is given twice"),
        (["--vary", "rope.stiffness=1,2", "--vary", "rope.points=3,4,5", "--zip"], "rope.stiffness has 2"),
        (["--vary", "rope.stiffness=1", "--seeds", "0"], "--seeds must be an integer >= 1"),
        (["--vary", "rope.stiffness=1", "--workers", "2", "--scheduler", "tcp://127.0.0.1:1"], "not allowed with"),
        (["--vary", "rope.stiffness=1", "--workers", "0"], "--workers must be an integer >= 1"),
        (["--vary", "rope.stiffness=1", "--steps", "3", "--duration", "1"], "not allowed with"),
        (["--vary", "simulation.steps=3", "--steps", "3"], "give one of them"),
        (["--vary", "rope.stiffness=1", "--steps", "-1"], "[simulation] steps: must be >= 0"),
        (["--vary", "simulation.seed=1,2"], "--seeds N"),
    ],
)
def test_bad_input_exits_2_in_one_line_and_writes_nothing(tmp_path, capsys, args, words):
    out = tmp_path / "sweep"
    assert main(["sweep", "rope", *args, "--out", str(out)]) == 2
    assert words in one_error_line(capsys.readouterr().err)
    assert not out.exists()


def test_a_scene_and_an_out_folder_are_required(tmp_path, capsys):
    assert main(["sweep", "--vary", "rope.stiffness=1", "--out", str(tmp_path)]) == 2
    assert "name a scene" in one_error_line(capsys.readouterr().err)
    assert main(["sweep", "rope", "--vary", "rope.stiffness=1"]) == 2
    assert "--out DIR is required" in one_error_line(capsys.readouterr().err)
    assert main(["sweep", "no_such_scene", "--vary", "rope.stiffness=1", "--out", str(tmp_path)]) == 2
    assert "no built-in scene 'no_such_scene'" in one_error_line(capsys.readouterr().err)


def test_an_out_folder_that_cannot_be_written_exits_2(tmp_path, capsys):
    (tmp_path / "file").write_text("")
    assert main(["sweep", "rope", "--vary", "rope.stiffness=1", "--out", str(tmp_path / "file" / "sweep")]) == 2
    line = one_error_line(capsys.readouterr().err)
    assert "cannot write there" in line and "every worker" in line


def test_an_unreachable_scheduler_exits_2_after_the_timeout(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT", 1.0)
    address = f"tcp://127.0.0.1:{free_port()}"
    t0 = time.monotonic()
    assert main(["sweep", "rope", "--vary", "rope.stiffness=1", "--steps", "2", "--out", str(tmp_path),
                 "--scheduler", address]) == 2  # fmt: skip
    assert time.monotonic() - t0 < 30
    line = one_error_line(capsys.readouterr().err)
    assert f"cannot reach the Dask scheduler at {address} within 1 s" in line
    assert not (tmp_path / "summary.csv").exists()


def test_without_the_extra_the_command_says_what_to_install(tmp_path, capsys, monkeypatch):
    real = importlib.util.find_spec
    monkeypatch.setattr(cluster.importlib.util, "find_spec", lambda name, *a: None if name == "distributed" else
                        real(name, *a))  # fmt: skip
    assert main(["sweep", "rope", "--vary", "rope.stiffness=1", "--out", str(tmp_path / "s")]) == 2
    line = one_error_line(capsys.readouterr().err)
    assert "pip install 'potentia[sweep]'" in line and "distributed" in line
