"""The fluid's surface as a triangle mesh per frame, reconstructed with pysplashsurf.

splashsurf (Löschner et al. 2023, "Weighted Laplacian Smoothing for Surface Reconstruction of
Particle-based Fluids") runs marching cubes over the SPH-interpolated particle density and
extracts the iso-surface at ``iso`` times the rest density; the weighted Laplacian smoothing
then removes the bumps of single particles without shrinking the volume. The kernel support
is ``2 * smoothing_length`` particle radii: the default 2.0 is kapka's own h = 4 r.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..files import atomic_output
from ..recording import Recording
from . import SURFACE_FORMATS
from .frames import (
    ExportError,
    OnFrame,
    check_file,
    particle_diameter,
    prepare_folder,
    read_particles,
    sequence_names,
)
from .obj import write_obj
from .options import SurfaceOptions
from .ply import mesh_properties, particle_properties, write_ply
from .usd import UsdStage, add_mesh, add_particles, check_suffix


@dataclass
class Mesh:
    """A triangle mesh: counter-clockwise triangles seen from outside, unit vertex normals."""

    vertices: np.ndarray  # (m, 3) float32
    triangles: np.ndarray  # (k, 3) int32
    normals: np.ndarray  # (m, 3) float32

    @property
    def volume(self) -> float:
        """Enclosed volume by the divergence theorem (positive for outward orientation)."""
        a, b, c = (self.vertices[self.triangles[:, i]].astype(np.float64) for i in range(3))
        return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def reconstruct(
    position: np.ndarray, particle_radius: float, options: SurfaceOptions | None = None
) -> Mesh:
    """The surface around the particles at ``position`` (n, 3)."""
    import pysplashsurf

    options = options or SurfaceOptions()
    position = np.ascontiguousarray(position, np.float32)
    if len(position) == 0:
        return Mesh(
            np.zeros((0, 3), np.float32), np.zeros((0, 3), np.int32), np.zeros((0, 3), np.float32)
        )
    result, _ = pysplashsurf.reconstruction_pipeline(
        position,
        particle_radius=particle_radius,
        smoothing_length=options.smoothing_length,
        cube_size=options.cube_size,
        iso_surface_threshold=options.iso,
        mesh_smoothing_iters=options.smoothing_iterations or None,
        mesh_smoothing_weights=True,
        compute_normals=True,
        normals_smoothing_iters=options.normal_smoothing_iterations or None,
        mesh_cleanup=options.decimate,
        decimate_barnacles=options.decimate,
    )
    mesh = result.mesh
    return Mesh(
        np.asarray(mesh.vertices, np.float32),
        np.asarray(mesh.triangles).astype(np.int32),
        np.asarray(result.point_attributes["normals"], np.float32),
    )


def frame_surface(recording: Recording, index: int, options: SurfaceOptions) -> Mesh:
    """The reconstructed surface of recording frame ``index``."""
    if recording.dimension != 3:
        raise ExportError(f"{recording.path}: surface meshes need a 3D recording")
    return reconstruct(
        read_particles(recording, index).position, particle_diameter(recording) / 2, options
    )


def export_surface(
    recording: Recording,
    out: Path,
    frames: range,
    *,
    format: str,
    stem: str,
    options: SurfaceOptions,
    with_particles: bool = False,
    force: bool = False,
    on_frame: OnFrame | None = None,
) -> Path:
    """Surface meshes of the selected frames: one USD stage (``/kapka/surface``, and
    ``/kapka/fluid`` with ``with_particles``) or a PLY/OBJ sequence in the folder ``out``
    (with ``stem_particles_NNNN.ply`` beside it with ``with_particles``)."""
    if format not in SURFACE_FORMATS:
        raise ExportError(f"surface format {format!r}: choose one of {', '.join(SURFACE_FORMATS)}")
    if recording.dimension != 3:
        raise ExportError(f"{recording.path}: surface meshes need a 3D recording")
    options.check()
    meshes = _surfaces(recording, frames, options)
    if format == "usd":
        return _surface_usd(recording, out, frames, meshes, with_particles, force, on_frame)
    return _surface_sequence(
        recording, out, frames, meshes, format, stem, with_particles, force, on_frame
    )


def _surfaces(recording: Recording, frames: range, options: SurfaceOptions):
    """(index, particles, mesh) per selected frame, reconstructed as they are asked for."""
    radius = particle_diameter(recording) / 2
    for index in frames:
        particles = read_particles(recording, index)
        yield index, particles, reconstruct(particles.position, radius, options)


def _surface_usd(recording, path, frames, meshes, with_particles, force, on_frame) -> Path:
    check_suffix(path)
    check_file(path, force)
    diameter = particle_diameter(recording)
    with atomic_output(path) as temp:
        stage = UsdStage(temp, recording.scene.simulation.output_rate, frames[0], frames[-1])
        surface = stage.mesh()
        points = stage.points() if with_particles else None
        for done, (index, particles, mesh) in enumerate(meshes, 1):
            add_mesh(surface, index, mesh.vertices, mesh.triangles, mesh.normals)
            if points is not None:
                add_particles(points, index, particles, diameter)
            if on_frame:
                on_frame(done, len(frames))
        stage.save()
    return path


def _surface_sequence(
    recording, folder, frames, meshes, format, stem, with_particles, force, on_frame
) -> Path:
    suffix = f".{format}"
    prepare_folder(folder, stem, (suffix, ".ply"), force)
    names = sequence_names(stem, frames, suffix)
    particle_names = sequence_names(f"{stem}_particles", frames, ".ply")
    for done, (index, particles, mesh) in enumerate(meshes, 1):
        path = folder / names[index]
        if format == "obj":
            write_obj(path, mesh.vertices, mesh.triangles, mesh.normals)
        else:
            write_ply(path, mesh_properties(mesh.vertices, mesh.normals), mesh.triangles)
        if with_particles:
            write_ply(folder / particle_names[index], particle_properties(particles))
        if on_frame:
            on_frame(done, len(frames))
    return folder
