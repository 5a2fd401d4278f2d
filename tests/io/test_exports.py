"""Exports read back with the libraries that other tools use: pxr for USD, vtk for VTK, ours for .hair."""

from __future__ import annotations

import sys
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from trajectories import trajectory

import potentia as pt
from potentia.cli import main
from potentia.io import TrajectoryFile, TrajectoryWriter, read_hair
from potentia.io.exports import ExportError, parse_frames
from potentia.io.topology import grid_quads, strands

pxr = pytest.importorskip("pxr", reason="USD tests need usd-core (pip install 'potentia[usd]'; make test installs it)")
vtk = pytest.importorskip("vtk", reason="VTK tests need vtk (pip install 'potentia[vtk]'; make test installs it)")
from pxr import Usd, UsdGeom  # noqa: E402
from vtkmodules.util.numpy_support import vtk_to_numpy  # noqa: E402
from vtkmodules.vtkIOXML import vtkXMLPolyDataReader  # noqa: E402


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("runs")
    return {name: trajectory(folder, name) for name in ("hair", "cloth", "orbit", "springs")}


def _frames(path):
    with TrajectoryFile(path) as f:
        return f.times.copy(), [f.frame(i) for i in range(f.n_frames)], f.connectivity, f.masses, f.fixed


def test_usd_strands_are_linear_curves_with_time_samples(files, tmp_path):
    out = pt.export(files["hair"], "usd", tmp_path / "hair.usda", width=0.001)
    times, frames, conn, _, fixed = _frames(files["hair"])
    stage = Usd.Stage.Open(str(out))
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    fps = 1.0 / np.diff(times).mean()
    assert stage.GetTimeCodesPerSecond() == pytest.approx(fps, rel=1e-9)
    assert stage.GetStartTimeCode() == pytest.approx(times[0] * fps, abs=1e-6)
    assert stage.GetEndTimeCode() == pytest.approx(times[-1] * fps, abs=1e-6)
    curves = UsdGeom.BasisCurves(stage.GetPrimAtPath("/potentia/strands"))
    assert curves.GetTypeAttr().Get() == UsdGeom.Tokens.linear
    lines = strands(conn)
    assert list(curves.GetCurveVertexCountsAttr().Get()) == [len(s) for s in lines]
    order = np.concatenate(lines)
    codes = curves.GetPointsAttr().GetTimeSamples()
    assert len(codes) == len(frames)
    for code, t, (x, v) in zip(codes, times, frames, strict=True):
        assert code / stage.GetTimeCodesPerSecond() == pytest.approx(t, abs=1e-9)
        np.testing.assert_allclose(np.array(curves.GetPointsAttr().Get(code)), x[order], rtol=1e-6, atol=1e-7)
        np.testing.assert_allclose(np.array(curves.GetVelocitiesAttr().Get(code)), v[order], rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(np.array(curves.GetWidthsAttr().Get(code)), 0.001, rtol=1e-6)
    primvar = UsdGeom.PrimvarsAPI(curves.GetPrim()).GetPrimvar("fixed")
    assert list(primvar.Get()) == fixed[order].tolist()


def test_usd_cloth_is_a_mesh_of_the_grid(files, tmp_path):
    out = pt.export(files["cloth"], "usd", tmp_path / "cloth.usdc", frames="1:")
    times, frames, conn, _, _ = _frames(files["cloth"])
    stage = Usd.Stage.Open(str(out))
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/potentia/cloth"))
    grid = conn["grid"]
    quads = grid_quads(grid)
    counts, indices = np.array(mesh.GetFaceVertexCountsAttr().Get()), np.array(mesh.GetFaceVertexIndicesAttr().Get())
    assert counts.tolist() == [4] * (grid.shape[0] - 1) * (grid.shape[1] - 1)
    codes = mesh.GetPointsAttr().GetTimeSamples()
    assert len(codes) == len(frames) - 1  # frames 1:
    for code, (x, _) in zip(codes, frames[1:], strict=True):
        points = np.array(mesh.GetPointsAttr().Get(code))
        np.testing.assert_allclose(points[indices].reshape(-1, 4, 3), x[quads], rtol=1e-6, atol=1e-7)
    assert not stage.GetPrimAtPath("/potentia/strands")


def test_usd_loose_particles_are_points(files, tmp_path):
    out = pt.export(files["orbit"], "usd", tmp_path / "orbit.usd")
    _, frames, _, _, _ = _frames(files["orbit"])
    stage = Usd.Stage.Open(str(out))
    points = UsdGeom.Points(stage.GetPrimAtPath("/potentia/particles"))
    code = points.GetPointsAttr().GetTimeSamples()[-1]
    np.testing.assert_allclose(np.array(points.GetPointsAttr().Get(code)), frames[-1][0], rtol=1e-6, atol=1e-7)


def _read_vtp(path):
    reader = vtkXMLPolyDataReader()
    reader.SetFileName(str(path))
    reader.Update()
    return reader.GetOutput()


def _cells(cell_array):
    offsets = vtk_to_numpy(cell_array.GetOffsetsArray())
    conn = vtk_to_numpy(cell_array.GetConnectivityArray())
    return [conn[a:b] for a, b in zip(offsets[:-1], offsets[1:], strict=True)]


@pytest.mark.parametrize("name", ["hair", "cloth", "orbit"])
def test_vtk_frames_and_collection(files, tmp_path, name):
    out = pt.export(files[name], "vtk", tmp_path / f"{name}.pvd", frames="::2")
    times, frames, conn, masses, fixed = _frames(files[name])
    chosen = list(range(0, len(frames), 2))
    datasets = ET.parse(out).getroot().find("Collection").findall("DataSet")
    assert [float(d.get("timestep")) for d in datasets] == pytest.approx(times[chosen], abs=0)
    for d, i in zip(datasets, chosen, strict=True):
        poly = _read_vtp(out.parent / d.get("file"))
        x, v = frames[i]
        np.testing.assert_array_equal(vtk_to_numpy(poly.GetPoints().GetData()), x)
        data = poly.GetPointData()
        np.testing.assert_array_equal(vtk_to_numpy(data.GetArray("velocity")), v)
        ke = vtk_to_numpy(data.GetArray("kinetic_energy"))
        np.testing.assert_allclose(ke, 0.5 * masses * np.sum(v * v, axis=1), rtol=1e-14)
        assert ke.sum() == pytest.approx(TrajectoryFile(files[name]).kinetic_energy[i], rel=1e-9)
        np.testing.assert_array_equal(vtk_to_numpy(data.GetArray("fixed")), fixed)
        lines, polys, verts = _cells(poly.GetLines()), _cells(poly.GetPolys()), _cells(poly.GetVerts())
        assert [s.tolist() for s in lines] == [s.tolist() for s in strands(conn)]
        assert len(polys) == (len(grid_quads(conn["grid"])) if "grid" in conn else 0)
        assert len(verts) == (3 if name == "orbit" else 0)


def test_hair_frames_read_back_as_the_strands(files, tmp_path):
    out = pt.export(files["hair"], "hair", tmp_path / "frames", frames="-2:")
    _, frames, conn, _, _ = _frames(files["hair"])
    written = sorted(out.iterdir())
    assert [p.name for p in written] == [f"hair_{i:06d}.hair" for i in (len(frames) - 2, len(frames) - 1)]
    for path, (x, _) in zip(written, frames[-2:], strict=True):
        model = read_hair(path)
        for got, idx in zip(model.strands(), strands(conn), strict=True):
            np.testing.assert_array_equal(got, x[idx].astype(np.float32))


def test_existing_exports_are_kept_unless_forced(files, tmp_path):
    out = pt.export(files["hair"], "usd", tmp_path / "h.usdc")
    before = out.read_bytes()
    with pytest.raises(ExportError, match="h.usdc exists; pass --force"):
        pt.export(files["hair"], "usd", out, frames="0")
    assert out.read_bytes() == before
    pt.export(files["hair"], "usd", out, frames="0", force=True)
    assert out.read_bytes() != before


def test_a_failed_export_leaves_the_old_one_and_no_partial_file(files, tmp_path, monkeypatch):
    from potentia.io import exports

    out = pt.export(files["hair"], "hair", tmp_path / "frames")
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    calls = []

    def failing(path, *args, **kwargs):
        calls.append(path)
        if len(calls) == 2:
            raise OSError("disk full")
        return pt.io.write_hair(path, *args, **kwargs)

    monkeypatch.setattr(exports, "write_hair", failing)
    with pytest.raises(OSError, match="disk full"):
        pt.export(files["hair"], "hair", out, force=True)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["frames"]  # no temporary left


def test_frame_selection():
    assert parse_frames("1:4", 10).tolist() == [1, 2, 3]
    assert parse_frames("::3", 7).tolist() == [0, 3, 6]
    assert parse_frames("-3::", 5).tolist() == [2, 3, 4]
    assert parse_frames(slice(None, None, -1), 3).tolist() == [2, 1, 0]
    for bad, message in [("x", "integers"), ("1:2:0", "STEP != 0"), ("5:9", "selects no frame"), ("7", "frames 0 … 4"),
                         ("1:2:3:4", "A:B:STEP")]:  # fmt: skip
        with pytest.raises(ExportError, match=message):
            parse_frames(bad, 5)


def test_missing_extra_is_a_clear_error(files, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "pxr", None)  # as if usd-core were not installed
    monkeypatch.delitem(sys.modules, "potentia.io.usd", raising=False)
    with pytest.raises(ExportError, match=r"USD export needs usd-core: pip install 'potentia\[usd\]'"):
        pt.export(files["hair"], "usd", tmp_path / "h.usdc")


def test_springs_without_strands_export_as_two_point_lines(files, tmp_path):
    usd = pt.export(files["springs"], "usd", tmp_path / "s.usda")
    pvd = pt.export(files["springs"], "vtk", tmp_path / "s.pvd")
    _, frames, _, _, _ = _frames(files["springs"])
    stage = Usd.Stage.Open(str(usd))
    curves = UsdGeom.BasisCurves(stage.GetPrimAtPath("/potentia/springs"))
    assert list(curves.GetCurveVertexCountsAttr().Get()) == [2, 2]
    code = curves.GetPointsAttr().GetTimeSamples()[-1]
    np.testing.assert_allclose(np.array(curves.GetPointsAttr().Get(code)), frames[-1][0][[0, 1, 1, 2]], rtol=1e-6)
    points = UsdGeom.Points(stage.GetPrimAtPath("/potentia/particles"))
    assert len(points.GetPointsAttr().Get(code)) == 1  # particle 3 is on no spring
    last = ET.parse(pvd).getroot().find("Collection").findall("DataSet")[-1]
    poly = _read_vtp(pvd.parent / last.get("file"))
    assert [c.tolist() for c in _cells(poly.GetLines())] == [[0, 1], [1, 2]]
    assert [c.tolist() for c in _cells(poly.GetVerts())] == [[3]]


def test_usd_at_another_frame_rate_interpolates_between_recorded_frames(files, tmp_path):
    """fps=24: time code k is t = k/24 s; USD interpolates the points linearly between recorded frames."""
    out = pt.export(files["hair"], "usd", tmp_path / "h24.usdc", fps=24)
    times, frames, conn, _, _ = _frames(files["hair"])
    stage = Usd.Stage.Open(str(out))
    assert stage.GetTimeCodesPerSecond() == 24 and stage.GetFramesPerSecond() == 24
    assert stage.GetEndTimeCode() == pytest.approx(times[-1] * 24, abs=1e-6)
    curves = UsdGeom.BasisCurves(stage.GetPrimAtPath("/potentia/strands"))
    order = np.concatenate(strands(conn))
    t = 1 / 24  # between recorded frames 3 (0.036 s) and 4 (0.048 s)
    j = int(np.searchsorted(times, t)) - 1
    w = (t - times[j]) / (times[j + 1] - times[j])
    expected = (1 - w) * frames[j][0][order] + w * frames[j + 1][0][order]
    np.testing.assert_allclose(np.array(curves.GetPointsAttr().Get(1.0)), expected, rtol=1e-6, atol=1e-7)
    with pytest.raises(ExportError, match="fps applies to the USD export only"):
        pt.export(files["hair"], "vtk", tmp_path / "h.pvd", fps=24)


def _periodic_strands(path):
    """Two springy strands drifting through the faces of a periodic box, written with their image counts."""
    from potentia.io.h5md import acquire_lock
    from potentia.runs import append

    t = np.linspace(0.0, 1.0, 8)[:, None]
    curves = [np.hstack([0.9 + 0.3 * t, 0.5 + 0.0 * t, 0.1 + 0.1 * t]), np.hstack([0.2 + 0.0 * t, 0.95 + 0.2 * t,
                                                                                 0.5 + 0.1 * t])]  # fmt: skip
    structure = pt.strands(curves, pt.StrandMaterial(), fixed_root_points=0)
    structure.box = np.array([1.0, 1.0, 1.0])
    s = structure.system()
    s.v = np.tile([0.7, -0.4, 0.2], (s.n, 1))
    sim = pt.Simulator(s, 1e-3, "implicit_euler")
    conn = {"strands": np.array([np.arange(8), np.arange(8, 16)])}
    with TrajectoryWriter(path, s.masses, s.fixed, {"scene": "x"}, conn, box=s.box, lock=acquire_lock(path)) as w:
        for _ in range(4):
            append(w, sim)
            sim.step(100)
    return path


def test_a_periodic_trajectory_exports_its_strands_whole_when_unwrapped(tmp_path):
    path = _periodic_strands(tmp_path / "box.h5")
    wrapped = pt.export(path, "hair", tmp_path / "wrapped")
    whole = pt.export(path, "hair", tmp_path / "whole", unwrap=True)
    with TrajectoryFile(path) as f:
        assert (f.images(0) != 0).any() and (f.images(-1) != f.images(0)).any()  # cut at the start, moving on
        idx = strands(f.connectivity)
        for i, (a, b) in enumerate(zip(sorted(wrapped.iterdir()), sorted(whole.iterdir()), strict=True)):
            x, u = f.frame(i)[0], f.unwrapped(i)
            jumps = []
            for got, k in zip(read_hair(a).strands(), idx, strict=True):
                np.testing.assert_array_equal(got, x[k].astype(np.float32))  # as stored: in the box
                jumps.append(np.linalg.norm(np.diff(got, axis=0), axis=1).max())
            assert max(jumps) > 0.5  # a strand cut by a face
            for got, k in zip(read_hair(b).strands(), idx, strict=True):
                np.testing.assert_array_equal(got, u[k].astype(np.float32))
                segment = np.linalg.norm(np.diff(got, axis=0), axis=1)
                assert segment.max() < 0.1  # whole: no segment jumps across the box
    with pytest.raises(ExportError, match=r"unwrap applies to a periodic box, and the trajectory is in open space"):
        pt.export(trajectory(tmp_path, "springs"), "vtk", tmp_path / "s.pvd", unwrap=True)
    assert main(["export", str(path), "--format", "vtk", "--unwrap", "-o", str(tmp_path / "box.pvd")]) == 0
