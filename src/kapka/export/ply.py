"""Binary PLY files (little endian, the layout of Turk's PLY format), one per frame.

Particles carry ``x y z`` (position), ``vx vy vz`` (velocity), every scalar field of the
recording (``density``, ``pressure``, a solver's own) and ``id``; meshes
carry ``x y z``, ``nx ny nz`` (normals) and triangles in ``vertex_indices``. Houdini's File
node reads ``name_$F4.ply``; Blender imports one file (File > Import > Stanford PLY) or the
sequence through a sequence add-on.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..bodies import posed_shapes
from ..files import atomic_output
from ..recording import Recording
from .frames import (
    OnFrame,
    Particles,
    prepare_folder,
    read_particles,
    sequence_names,
)

_TYPES = {np.dtype("<f4"): "float", np.dtype("<i4"): "int", np.dtype("u1"): "uchar"}


def write_ply(path: Path, vertex: dict[str, np.ndarray], triangles: np.ndarray | None = None):
    """Write one PLY file: ``vertex`` maps property names to (n,) arrays of float32 or int32."""
    n = len(next(iter(vertex.values())))
    record = np.empty(
        n, dtype=[(name, values.dtype.newbyteorder("<")) for name, values in vertex.items()]
    )
    for name, values in vertex.items():
        record[name] = values
    header = ["ply", "format binary_little_endian 1.0", "comment written by kapka"]
    header.append(f"element vertex {n}")
    header += [f"property {_TYPES[record.dtype[name]]} {name}" for name in vertex]
    faces = None
    if triangles is not None:
        faces = np.empty(len(triangles), dtype=[("n", "u1"), ("i", "<i4", (3,))])
        faces["n"] = 3
        faces["i"] = triangles
        header += [f"element face {len(faces)}", "property list uchar int vertex_indices"]
    header.append("end_header")
    with atomic_output(path) as temp, open(temp, "wb") as out:
        out.write(("\n".join(header) + "\n").encode("ascii"))
        out.write(record.tobytes())
        if faces is not None:
            out.write(faces.tobytes())


def particle_properties(particles: Particles) -> dict[str, np.ndarray]:
    """x y z, vx vy vz, every scalar field (density, pressure, ...) and id."""
    p, v = particles.position, particles.velocity
    return {
        "x": p[:, 0],
        "y": p[:, 1],
        "z": p[:, 2],
        "vx": v[:, 0],
        "vy": v[:, 1],
        "vz": v[:, 2],
        **particles.scalars,
        "id": particles.ids,
    }


def mesh_properties(vertices: np.ndarray, normals: np.ndarray) -> dict[str, np.ndarray]:
    v, n = np.asarray(vertices, np.float32), np.asarray(normals, np.float32)
    return {"x": v[:, 0], "y": v[:, 1], "z": v[:, 2], "nx": n[:, 0], "ny": n[:, 1], "nz": n[:, 2]}


def export_ply(
    recording: Recording,
    folder: Path,
    frames: range,
    *,
    stem: str | None = None,
    force: bool = False,
    on_frame: OnFrame | None = None,
) -> Path:
    """One ``stem_NNNN.ply`` of particles per selected frame in ``folder`` (stem: the
    recording's name by default), and for every rigid body k a ``stem_bodyK_NNNN.ply`` of
    its mesh where the frame has it; returns the folder."""
    stem = stem or recording.path.stem
    prepare_folder(folder, stem, (".ply",), force)
    names = sequence_names(stem, frames, ".ply")
    scene = recording.scene
    for done, index in enumerate(frames, 1):
        write_ply(folder / names[index], particle_properties(read_particles(recording, index)))
        if scene.bodies:
            shapes = posed_shapes(scene, recording.body_poses(index))
            for k, (vertices, triangles, normals) in enumerate(shapes):
                path = folder / names[index].replace(stem, f"{stem}_body{k}", 1)
                write_ply(path, mesh_properties(vertices, normals), triangles)
        if on_frame:
            on_frame(done, len(frames))
    return folder
