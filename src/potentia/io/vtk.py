"""VTK export (``vtk``): one XML PolyData file per frame and a ParaView ``.pvd`` collection.

Each ``.vtp`` holds every particle as a point, strands and chains as poly-lines
(springs as two-point lines when there are neither strands nor grid),
the cloth grid as quad polygons, and other particles as vertices. Point data:
``velocity`` (m/s), ``kinetic_energy`` ½ m |v|² (J), ``mass`` (kg) and
``fixed`` (0/1). The ``.pvd`` lists the files with their simulated times, so
ParaView opens the animation at once with the right time axis.
"""

from __future__ import annotations

import errno
import os
import shutil
from xml.sax.saxutils import quoteattr

import numpy as np
from vtkmodules.util.numpy_support import numpy_to_vtk, numpy_to_vtkIdTypeArray
from vtkmodules.vtkCommonCore import vtkObject, vtkPoints
from vtkmodules.vtkCommonDataModel import vtkCellArray, vtkPolyData
from vtkmodules.vtkIOXML import vtkXMLPolyDataWriter

from .atomic import fresh_sibling, replace_folder, temporary_sibling
from .export_job import ExportJob
from .topology import grid_quads


def _cells(groups: list[np.ndarray]) -> vtkCellArray:
    """A cell array of the given point-index lists (offsets + connectivity, VTK ≥ 9)."""
    cells = vtkCellArray()
    if groups:
        offsets = np.concatenate([[0], np.cumsum([len(g) for g in groups])]).astype(np.int64)
        connectivity = np.concatenate(groups).astype(np.int64)
        cells.SetData(numpy_to_vtkIdTypeArray(offsets, deep=True), numpy_to_vtkIdTypeArray(connectivity, deep=True))
    return cells


def _point_array(values: np.ndarray, name: str):
    arr = numpy_to_vtk(np.ascontiguousarray(values), deep=True)
    arr.SetName(name)
    return arr


def write_vtk(job: ExportJob) -> None:
    """Write ``job.out`` (.pvd) and the folder beside it with NAME_000123.vtp per chosen frame."""
    f = job.file
    folder = job.out.with_suffix("")
    drawn = job.layout
    lines = drawn.lines
    polys = list(grid_quads(drawn.grid)) if drawn.grid is not None else []
    verts = [np.array([i]) for i in drawn.loose]
    tmp = temporary_sibling(folder, "")
    tmp.mkdir()
    entries = []
    warnings = vtkObject.GetGlobalWarningDisplay()
    vtkObject.GlobalWarningDisplayOff()  # VTK prints its errors itself; a failed Write() is reported below
    try:
        writer = vtkXMLPolyDataWriter()
        writer.SetDataModeToAppended()
        writer.SetCompressorTypeToZLib()
        for i, t, x, v in job.frames_read():
            poly = vtkPolyData()
            points = vtkPoints()
            points.SetData(numpy_to_vtk(np.ascontiguousarray(x), deep=True))
            poly.SetPoints(points)
            poly.SetLines(_cells(lines))
            poly.SetPolys(_cells(polys))
            poly.SetVerts(_cells(verts))
            data = poly.GetPointData()
            data.AddArray(_point_array(v, "velocity"))
            data.SetActiveVectors("velocity")
            data.AddArray(_point_array(0.5 * f.masses * np.sum(v * v, axis=1), "kinetic_energy"))
            data.AddArray(_point_array(f.masses, "mass"))
            data.AddArray(_point_array(f.fixed.astype(np.uint8), "fixed"))
            name = f"{job.name}_{i:06d}.vtp"
            writer.SetFileName(str(tmp / name))
            writer.SetInputData(poly)
            if writer.Write() != 1:
                raise OSError(errno.EIO, f"VTK could not write {folder / name}")
            entries.append((t, f"{folder.name}/{name}"))
        body = "\n".join(
            f'    <DataSet timestep="{t!r}" group="" part="0" file={quoteattr(name)}/>' for t, name in entries
        )
        text = (
            '<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">\n'
            f"  <Collection>\n{body}\n  </Collection>\n</VTKFile>\n"
        )
        pvd = fresh_sibling(job.out)
        try:
            pvd.write_text(text)
            # The .pvd is what opens the export: it is taken away first and put back last, so
            # that an export stopped in between has no .pvd, rather than an old one naming new frames.
            old = temporary_sibling(job.out, ".old") if job.out.exists() else None
            if old is not None:
                os.replace(job.out, old)
            replace_folder(tmp, folder)
            os.replace(pvd, job.out)
            if old is not None:
                old.unlink()
        finally:
            pvd.unlink(missing_ok=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    finally:
        vtkObject.SetGlobalWarningDisplay(warnings)
