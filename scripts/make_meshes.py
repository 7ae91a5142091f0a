"""Writes the meshes kapka ships (src/kapka/data/meshes), made here from trimesh's primitives:

- cylinder: a closed cylinder 0.2 m across and 0.3 m tall, standing on y = 0 (a container);
- ramp: a wedge 0.3 m long, 0.15 m wide, rising to 0.1 m (an obstacle to pour onto);
- blob: a lumpy ball about 0.1 m across, an icosphere pushed out by two low harmonics (a fluid
  block or an obstacle that is no box).

Run from the repository root: python scripts/make_meshes.py
"""

from pathlib import Path

import numpy as np
import trimesh

OUT = Path(__file__).parent.parent / "src" / "kapka" / "data" / "meshes"


def cylinder() -> trimesh.Trimesh:
    mesh = trimesh.creation.cylinder(radius=0.1, height=0.3, sections=48)
    mesh.apply_transform(trimesh.transformations.rotation_matrix(-np.pi / 2, [1, 0, 0]))
    mesh.apply_translation([0.0, 0.15, 0.0])  # y up, standing on y = 0
    return mesh


def ramp() -> trimesh.Trimesh:
    length, width, height = 0.3, 0.15, 0.1
    profile = np.array([[0.0, 0.0], [length, 0.0], [length, height]])  # in x-y
    vertices = np.array([[x, y, z] for z in (0.0, width) for x, y in profile])
    # counter-clockwise seen from outside: ends, floor, back wall, slope
    faces = [[0, 2, 1], [3, 4, 5], [0, 1, 4], [0, 4, 3], [1, 2, 5], [1, 5, 4], [0, 3, 5], [0, 5, 2]]
    return trimesh.Trimesh(vertices, faces)


def blob() -> trimesh.Trimesh:
    mesh = trimesh.creation.icosphere(subdivisions=3, radius=0.05)
    x, y, z = mesh.vertices.T / 0.05
    bump = 1.0 + 0.15 * (x * y) + 0.1 * (3 * z**2 - 1)
    mesh.vertices *= bump[:, None]
    return mesh


if __name__ == "__main__":
    OUT.mkdir(parents=True, exist_ok=True)
    for name, make in (("cylinder", cylinder), ("ramp", ramp), ("blob", blob)):
        mesh = make()
        assert mesh.is_watertight and mesh.volume > 0, name
        mesh.export(OUT / f"{name}.obj")
        bounds = np.round(mesh.bounds, 4).tolist()
        print(f"{name}: {len(mesh.faces)} faces, volume {mesh.volume:.4g} m^3, bounds {bounds}")
