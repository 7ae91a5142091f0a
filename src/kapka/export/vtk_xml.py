"""ParaView time series: a ``.pvd`` collection and one VTK XML PolyData (``.vtp``) per frame.

Each ``.vtp`` holds the particles as points with a vertex cell each (so every representation
draws them) and the point data ``velocity``, ``speed``, every scalar field of the recording
(``density``, ``pressure``, ...) and ``id``, compressed.
The ``.pvd`` lists the files with their simulated times: ParaView opens it in one step
(File > Open, the ``.pvd``, Apply) and its time controls step through the frames.
"""

from __future__ import annotations

from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np
from vtkmodules.util.numpy_support import numpy_to_vtk
from vtkmodules.vtkCommonCore import vtkPoints
from vtkmodules.vtkCommonDataModel import vtkCellArray, vtkPolyData
from vtkmodules.vtkIOXML import vtkXMLPolyDataWriter

from ..files import atomic_output
from ..recording import Recording
from .frames import (
    OnFrame,
    Particles,
    prepare_folder,
    read_particles,
    sequence_names,
)


def _polydata(points: np.ndarray) -> vtkPolyData:
    poly = vtkPolyData()
    vtk_points = vtkPoints()
    vtk_points.SetData(numpy_to_vtk(np.ascontiguousarray(points), deep=True))
    poly.SetPoints(vtk_points)
    return poly


def _cells(offsets: np.ndarray, connectivity: np.ndarray) -> vtkCellArray:
    """Cell k joins the points ``connectivity[offsets[k]:offsets[k + 1]]``."""
    cells = vtkCellArray()
    cells.SetData(
        numpy_to_vtk(np.asarray(offsets, np.int64), deep=True),
        numpy_to_vtk(np.asarray(connectivity, np.int64), deep=True),
    )
    return cells


def mesh_polydata(vertices: np.ndarray, triangles: np.ndarray, normals: np.ndarray) -> vtkPolyData:
    """A triangle mesh as VTK polygons with its vertex normals."""
    poly = _polydata(vertices)
    offsets = np.arange(0, 3 * len(triangles) + 1, 3)
    poly.SetPolys(_cells(offsets, np.asarray(triangles).ravel()))
    vtk_normals = numpy_to_vtk(np.ascontiguousarray(normals), deep=True)
    vtk_normals.SetName("Normals")
    poly.GetPointData().SetNormals(vtk_normals)
    return poly


def particle_polydata(particles: Particles) -> vtkPolyData:
    """The particles as VTK points with one vertex cell each and their point data."""
    n = len(particles.ids)
    poly = _polydata(particles.position)
    poly.SetVerts(_cells(np.arange(n + 1), np.arange(n)))
    data = poly.GetPointData()
    arrays = {"velocity": particles.velocity, "speed": particles.speed}
    for name, values in (arrays | particles.scalars | {"id": particles.ids}).items():
        array = numpy_to_vtk(np.ascontiguousarray(values), deep=True)
        array.SetName(name)
        data.AddArray(array)
    data.SetActiveScalars("speed")
    data.SetActiveVectors("velocity")
    return poly


def write_vtp(path: Path, poly: vtkPolyData) -> None:
    with atomic_output(path) as temp:
        writer = vtkXMLPolyDataWriter()
        writer.SetFileName(str(temp))
        writer.SetInputData(poly)
        writer.SetDataModeToAppended()
        writer.EncodeAppendedDataOff()  # raw binary, not base64
        writer.SetCompressorTypeToZLib()
        if not writer.Write():
            raise OSError(f"{path}: VTK could not write the file")


def write_pvd(path: Path, entries: list[tuple[float, str]]) -> None:
    """The collection file: (time, file name relative to it) per frame."""
    lines = [
        '<?xml version="1.0"?>',
        '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">',
        "  <Collection>",
        *(
            f'    <DataSet timestep="{t:.9g}" group="" part="0" file={quoteattr(name)}/>'
            for t, name in entries
        ),
        "  </Collection>",
        "</VTKFile>",
    ]
    with atomic_output(path) as temp:
        temp.write_text("\n".join(lines) + "\n")


def export_vtk(
    recording: Recording,
    folder: Path,
    frames: range,
    *,
    stem: str | None = None,
    force: bool = False,
    on_frame: OnFrame | None = None,
) -> Path:
    """``folder/stem.pvd`` and ``folder/stem_NNNN.vtp`` (stem: the recording's name by
    default); returns the ``.pvd``."""
    stem = stem or recording.path.stem
    prepare_folder(folder, stem, (".pvd", ".vtp"), force)
    names = sequence_names(stem, frames, ".vtp")
    pvd = folder / f"{stem}.pvd"
    entries = []
    for done, index in enumerate(frames, 1):
        particles = read_particles(recording, index)
        write_vtp(folder / names[index], particle_polydata(particles))
        entries.append((particles.time, names[index]))
        write_pvd(pvd, entries)  # after every frame: an interrupted export still opens
        if on_frame:
            on_frame(done, len(frames))
    return pvd
