"""Animated USD stages (usd-core): the particles as ``UsdGeom.Points``, surfaces as
``UsdGeom.Mesh``, time-sampled once per recording frame.

The stage is in metres (``metersPerUnit = 1``), y up, with one time code per recording frame
(``timeCodesPerSecond`` = the recording's frame rate, time code = frame index), so Blender,
Houdini (Solaris) and Omniverse play it at the simulated speed. ``.usdc`` is binary (crate),
``.usda`` text.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, Vt

from ..bodies import body_shape
from ..files import atomic_output
from ..meshes import solids, vertex_normals
from ..recording import Recording
from .frames import (
    ExportError,
    OnFrame,
    Particles,
    check_file,
    particle_diameter,
    read_particles,
)

SUFFIXES = (".usdc", ".usda", ".usd")
ROOT = "/kapka"


class UsdStage:
    """A new stage under ``/kapka`` with time codes ``first`` to ``last`` at ``fps``."""

    def __init__(self, path: Path, fps: float, first: int, last: int):
        self.stage = stage = Usd.Stage.CreateNew(str(path))
        UsdGeom.SetStageMetersPerUnit(stage, 1.0)
        UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
        stage.SetTimeCodesPerSecond(fps)
        stage.SetFramesPerSecond(fps)
        stage.SetStartTimeCode(first)
        stage.SetEndTimeCode(last)
        root = UsdGeom.Xform.Define(stage, ROOT)
        stage.SetDefaultPrim(root.GetPrim())

    def points(self, name: str = "fluid") -> UsdGeom.Points:
        points = UsdGeom.Points.Define(self.stage, f"{ROOT}/{name}")
        return points

    def mesh(self, name: str = "surface") -> UsdGeom.Mesh:
        mesh = UsdGeom.Mesh.Define(self.stage, f"{ROOT}/{name}")
        mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)  # triangles as they are
        mesh.CreateOrientationAttr(UsdGeom.Tokens.rightHanded)  # counter-clockwise = outside
        mesh.CreateNormalsAttr()
        mesh.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
        return mesh

    def save(self) -> None:
        self.stage.GetRootLayer().Save()


def add_particles(
    points: UsdGeom.Points, code: float, particles: Particles, diameter: float
) -> None:
    """Positions, velocities, widths, ids, extent and a vertex primvar per scalar field
    (density, pressure, ...) of one frame at time ``code``."""
    n = len(particles.ids)
    points.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(particles.position), code)
    points.GetVelocitiesAttr().Set(Vt.Vec3fArray.FromNumpy(particles.velocity), code)
    points.GetWidthsAttr().Set(Vt.FloatArray.FromNumpy(np.full(n, diameter, np.float32)), code)
    points.GetIdsAttr().Set(Vt.Int64Array.FromNumpy(particles.ids.astype(np.int64)), code)
    primvars = UsdGeom.PrimvarsAPI(points)
    for name, values in particles.scalars.items():
        primvar = primvars.CreatePrimvar(name, Sdf.ValueTypeNames.FloatArray, UsdGeom.Tokens.vertex)
        primvar.Set(Vt.FloatArray.FromNumpy(values), code)
    points.GetExtentAttr().Set(_extent(particles.position, diameter / 2), code)


def add_mesh(mesh: UsdGeom.Mesh, code: float, vertices, triangles, normals) -> None:
    """One frame of a time-varying triangle mesh (its topology may change every frame)."""
    mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(np.asarray(vertices, np.float32)), code)
    mesh.GetFaceVertexCountsAttr().Set(
        Vt.IntArray.FromNumpy(np.full(len(triangles), 3, np.int32)), code
    )
    mesh.GetFaceVertexIndicesAttr().Set(
        Vt.IntArray.FromNumpy(np.asarray(triangles, np.int32).ravel()), code
    )
    mesh.GetNormalsAttr().Set(Vt.Vec3fArray.FromNumpy(np.asarray(normals, np.float32)), code)
    mesh.GetExtentAttr().Set(_extent(vertices, 0.0), code)


def _extent(points: np.ndarray, pad: float) -> Vt.Vec3fArray:
    if len(points) == 0:
        return Vt.Vec3fArray.FromNumpy(np.zeros((2, 3), np.float32))
    return Vt.Vec3fArray.FromNumpy(
        np.array([points.min(axis=0) - pad, points.max(axis=0) + pad], np.float32)
    )


def export_usd(
    recording: Recording,
    path: Path,
    frames: range,
    *,
    force: bool = False,
    on_frame: OnFrame | None = None,
) -> Path:
    """The selected frames as an animated point cloud ``/kapka/fluid`` in one stage."""
    check_suffix(path)
    check_file(path, force)
    diameter = particle_diameter(recording)
    fps = recording.scene.simulation.output_rate
    with atomic_output(path) as temp:
        stage = UsdStage(temp, fps, frames[0], frames[-1])
        for k, solid in enumerate(solids(recording.scene)):  # static, at the default time
            add_mesh(stage.mesh(f"mesh_{k}"), Usd.TimeCode.Default(), solid.vertices, solid.faces,
                     vertex_normals(solid))  # fmt: skip
        scene = recording.scene
        bodies = []  # each body's mesh under an Xform moved every frame
        for k, item in enumerate(scene.bodies):
            shape = body_shape(item, scene.dimension, scene.spacing)
            xform = UsdGeom.Xform.Define(stage.stage, f"{ROOT}/body_{k}")
            add_mesh(stage.mesh(f"body_{k}/shape"), Usd.TimeCode.Default(), shape.vertices,
                     shape.faces, vertex_normals(shape))  # fmt: skip
            bodies.append((xform.AddTranslateOp(), xform.AddOrientOp()))
        points = stage.points()
        for done, index in enumerate(frames, 1):
            add_particles(points, index, read_particles(recording, index), diameter)
            poses = recording.body_poses(index) if bodies else None
            for (move, turn), pose in zip(bodies, poses if poses is not None else [], strict=False):
                move.Set(Gf.Vec3d(*pose[:3]), index)
                turn.Set(Gf.Quatf(*pose[3:]), index)
            if on_frame:
                on_frame(done, len(frames))
        stage.save()
    return path


def check_suffix(path: Path) -> None:
    if path.suffix not in SUFFIXES:
        raise ExportError(f"{path}: a USD file name ends in .usdc (binary) or .usda (text)")
