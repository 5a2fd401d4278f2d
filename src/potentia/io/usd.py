"""USD export (``usd-core``): strands as linear BasisCurves, cloth as a Mesh, other particles as Points.

The stage is Z-up with one metre per unit. Its ``timeCodesPerSecond`` and
``framesPerSecond`` are the trajectory's frame rate (1 / the time between
recorded frames) or the ``fps`` asked for, and the frame at time t has time
code t · fps, so that time codes map to seconds as the simulation ran. Points,
widths and velocities carry one time sample per exported frame.

Prims, under the default prim ``/potentia``: ``strands`` (BasisCurves; for a
trajectory with springs but no strands or grid, ``springs``, two points each),
``cloth`` (Mesh of the grid's quads), ``particles`` (Points), each with a
vertex primvar ``fixed``.
"""

from __future__ import annotations

import errno
import os

import numpy as np
from pxr import Sdf, Tf, Usd, UsdGeom, Vt

from .atomic import temporary_sibling
from .export_job import ExportJob
from .topology import grid_quads


def frame_rate(times: np.ndarray) -> float:
    """Frames per second of recorded times (1 s⁻¹ for a single frame)."""
    if len(times) < 2:
        return 1.0
    step = float(np.median(np.diff(times)))
    return 1.0 / step if step > 0 else 1.0


def write_usd(job: ExportJob) -> None:
    """Write ``job.out`` (.usd, .usda or .usdc) with one time sample per chosen frame."""
    f = job.file
    fps = job.fps or frame_rate(f.times)
    codes = np.round(f.times[job.frames] * fps, 6)  # the frame at time t sits at time code t · fps
    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    stage.SetTimeCodesPerSecond(fps)
    stage.SetFramesPerSecond(fps)
    stage.SetStartTimeCode(float(codes.min()))
    stage.SetEndTimeCode(float(codes.max()))
    root = UsdGeom.Xform.Define(stage, "/potentia")
    stage.SetDefaultPrim(root.GetPrim())
    root.GetPrim().SetDocumentation(f"potentia trajectory {f.path.name}: {f.n_particles} particles")

    prims = []  # (geometry, particle indices in its point order)
    drawn = job.layout
    lines = drawn.lines
    if lines:
        curves = UsdGeom.BasisCurves.Define(stage, f"/potentia/{drawn.kind}")
        curves.CreateTypeAttr(UsdGeom.Tokens.linear)
        curves.CreateCurveVertexCountsAttr(Vt.IntArray([len(s) for s in lines]))
        curves.SetWidthsInterpolation(UsdGeom.Tokens.vertex)
        prims.append((curves, np.concatenate(lines)))
    if drawn.grid is not None:
        mesh = UsdGeom.Mesh.Define(stage, "/potentia/cloth")
        grid = drawn.grid
        order = grid.ravel()
        local = np.empty(f.n_particles, dtype=np.int64)
        local[order] = np.arange(len(order))
        quads = local[grid_quads(grid)]
        mesh.CreateFaceVertexCountsAttr(Vt.IntArray(np.full(len(quads), 4).tolist()))
        mesh.CreateFaceVertexIndicesAttr(Vt.IntArray(quads.ravel().tolist()))
        mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
        mesh.CreateDoubleSidedAttr(True)
        prims.append((mesh, order))
    if len(drawn.loose):
        points = UsdGeom.Points.Define(stage, "/potentia/particles")
        prims.append((points, drawn.loose))

    for geom, idx in prims:
        fixed = UsdGeom.PrimvarsAPI(geom.GetPrim()).CreatePrimvar(
            "fixed", Sdf.ValueTypeNames.BoolArray, UsdGeom.Tokens.vertex
        )
        fixed.Set(Vt.BoolArray(f.fixed[idx].tolist()))
        geom.CreatePointsAttr()
        geom.CreateVelocitiesAttr()
        geom.CreateExtentAttr()
        if not isinstance(geom, UsdGeom.Mesh):
            geom.CreateWidthsAttr()
    for code, (_, _, x, v) in zip(codes, job.frames_read(), strict=True):
        t = Usd.TimeCode(float(code))
        for geom, idx in prims:
            p = x[idx].astype(np.float32)
            geom.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(p), t)
            geom.GetVelocitiesAttr().Set(Vt.Vec3fArray.FromNumpy(v[idx].astype(np.float32)), t)
            geom.GetExtentAttr().Set(Vt.Vec3fArray.FromNumpy(np.stack([p.min(axis=0), p.max(axis=0)])), t)
            if not isinstance(geom, UsdGeom.Mesh):
                geom.GetWidthsAttr().Set(Vt.FloatArray.FromNumpy(np.full(len(idx), job.width, np.float32)), t)
    tmp = temporary_sibling(job.out)
    try:
        try:
            written = stage.GetRootLayer().Export(str(tmp))
        except Tf.ErrorException as exc:  # a full disk, say: USD raises its own error
            message = " ".join(str(exc).split())
            raise OSError(errno.EIO, f"USD could not write {job.out} ({message[:300]})") from None
        if not written:
            raise OSError(errno.EIO, f"USD could not write {job.out}")
        os.replace(tmp, job.out)
    finally:
        tmp.unlink(missing_ok=True)
