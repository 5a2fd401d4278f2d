"""potentia.sweep.sweep on a LocalCluster: the summary, the physics in it, reruns, failures, seeds and --zip."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from potentia.sweep import SweepError, sweep
from potentia.sweep.summary import BOX, COLUMNS

pd = pytest.importorskip("pandas")

STIFF = [100.0, 1000.0, 10000.0]
#: The sag of an inextensible catenary of length 1.2 m hung between points 1 m apart: a (cosh(0.5 / a) − 1)
#: with 2 a sinh(0.5 / a) = 1.2.
CATENARY_SAG = 0.29571


@pytest.fixture(scope="module")
def stiffness_sweep(dask_client, tmp_path_factory):
    out = tmp_path_factory.mktemp("stiffness")
    vary = {"rope.stiffness": STIFF, "simulation.drag": [0.02]}
    df = sweep("rope", vary, out=out, client=dask_client, steps=400, preview=False)
    return out, vary, df


def test_the_summary_has_a_row_per_member_and_every_column(stiffness_sweep, dask_client):
    out, _, df = stiffness_sweep
    assert list(df.columns) == ["rope.stiffness", "simulation.drag", "seed", *COLUMNS]
    assert df["rope.stiffness"].tolist() == STIFF and df["seed"].tolist() == [0, 0, 0]
    assert df["status"].tolist() == ["done"] * 3 and df["reason"].tolist() == [""] * 3
    assert df["steps"].tolist() == [400] * 3 and np.allclose(df["time"], 2.0)
    assert set(df["worker"]) <= set(dask_client.scheduler_info(n_workers=-1)["workers"])
    assert (df["wall_time"] > 0).all()
    assert np.allclose(df["total_energy"], df["kinetic_energy"] + df["potential_energy"], rtol=0, atol=0)
    assert df["member"].tolist() == [f"rope.stiffness={k}_simulation.drag=0.02_seed=0" for k in STIFF]
    for name in df["member"]:
        assert (out / name / "rope.h5").is_file()
    parquet = pd.read_parquet(out / "summary.parquet")
    pd.testing.assert_frame_equal(parquet, df)
    csv = pd.read_csv(out / "summary.csv", keep_default_na=False)
    assert csv["member"].tolist() == df["member"].tolist()
    assert np.allclose(csv[list(BOX)].to_numpy(float), df[list(BOX)].to_numpy(float), rtol=1e-15)


def test_a_stiffer_rope_sags_and_stretches_less_and_tends_to_the_catenary(stiffness_sweep):
    _, _, df = stiffness_sweep
    sag = -df["bbox_min_z"].to_numpy()
    assert sag[0] > sag[1] > sag[2]
    assert np.all(np.diff(df["max_stretch"].to_numpy()) < 0)
    assert sag[2] == pytest.approx(CATENARY_SAG, rel=0.01)  # 10 kN/m: nearly inextensible, and at rest
    assert df["kinetic_energy"].max() < 1e-3  # drag has let it settle
    assert np.allclose(df["bbox_min_x"], 0.0, atol=1e-12) and np.allclose(df["bbox_max_x"], 1.0)  # fixed ends


def test_running_the_same_sweep_again_skips_the_complete_members(stiffness_sweep, dask_client):
    out, vary, df = stiffness_sweep
    stamps = {name: (out / name / "rope.h5").stat().st_mtime_ns for name in df["member"]}
    again = sweep("rope", vary, out=out, client=dask_client, steps=400, preview=False)
    pd.testing.assert_frame_equal(again, df)  # the rows of the first run, wall time and worker included
    assert {name: (out / name / "rope.h5").stat().st_mtime_ns for name in df["member"]} == stamps
    more = sweep("rope", {"rope.stiffness": [*STIFF, 3000.0], "simulation.drag": [0.02]}, out=out,
                 client=dask_client, steps=400, preview=False)  # fmt: skip
    assert more["status"].tolist() == ["done"] * 4
    pd.testing.assert_frame_equal(more.iloc[:3], df)
    assert dask_client.submit(sum, [1, 2]).result() == 3  # the caller's client is left open


def test_a_failing_member_is_recorded_and_the_others_go_on(dask_client, tmp_path):
    df = sweep("rope", {"rope.points": [-3, 10]}, out=tmp_path, client=dask_client, steps=20, preview=False)
    assert df["status"].tolist() == ["failed", "done"]
    assert df["reason"][0] == "built-in scene rope: [rope] points: must be >= 2, got -3"
    assert np.isnan(df["total_energy"][0]) and np.isfinite(df["total_energy"][1])


def test_zip_and_seeds(dask_client, tmp_path):
    vary = {"rope.points": [8, 16], "simulation.dt": [0.01, 0.005]}
    df = sweep("rope", vary, seeds=2, out=tmp_path, client=dask_client, zip=True, duration=0.1, preview=False)
    assert list(zip(df["rope.points"], df["simulation.dt"], df["seed"], strict=True)) == [
        (8, 0.01, 0), (8, 0.01, 1), (16, 0.005, 0), (16, 0.005, 1)]  # fmt: skip
    assert df["steps"].tolist() == [10, 10, 20, 20] and (df["status"] == "done").all()


def test_bad_input_is_refused_before_anything_runs(tmp_path):
    cases = [
        ({"vary": {"rope.stifness": [1.0]}}, "did you mean 'rope.stiffness'"),
        ({"vary": {"rope.stiffness": [1.0], "rope.points": [3, 4]}, "zip": True}, "--zip"),
        ({"seeds": 0}, "--seeds must be an integer >= 1"),
        ({"vary": {"simulation.steps": [3]}, "steps": 4}, "give one of them"),
        ({"workers": 2, "scheduler": "tcp://127.0.0.1:1"}, "not both"),
        ({"workers": 0}, "--workers must be an integer >= 1"),
        ({"steps": 3, "duration": 1.0}, "not both"),
    ]
    for kwargs, words in cases:
        with pytest.raises(SweepError, match=words):
            sweep("rope", **{"vary": {"rope.stiffness": [1.0]}, "out": tmp_path / "s", "preview": False, **kwargs})
    assert not (tmp_path / "s" / "summary.csv").exists()


def test_importing_potentia_does_not_import_dask():
    code = ("import sys, potentia, potentia.sweep, potentia.cli; "
            "print(sorted(m for m in ('distributed', 'dask', 'pandas', 'pyarrow') if m in sys.modules))")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120)
    assert out.stdout.strip() == "[]"


def test_the_progress_bar_counts_members_done_failed_and_running(dask_client, tmp_path, capsys):
    sweep("rope", {"rope.points": [-3, 6, 7]}, out=tmp_path, client=dask_client, steps=30, preview=False,
          progress=True)  # fmt: skip
    err = capsys.readouterr().err
    last = err.rstrip().split("\r")[-1]
    assert "3/3 members: 2 done, 1 failed, 0 running  ETA 0:00" in last and "[" + "#" * 24 + "]" in last
