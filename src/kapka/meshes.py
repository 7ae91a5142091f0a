"""Geometry from mesh files: OBJ, STL or PLY, read with trimesh (3D scenes).

A scene places a mesh (``mesh``, with ``scale``, then ``rotate`` in degrees about x, y and z,
then ``translate``) as an obstacle, as the container's wall or as a block of fluid. Its
walls are boundary particles (Akinci et al. 2012, kapka.sph.boundary.akinci2012) sampled on
the surface at the fluid's spacing D, in ``walls.layers`` layers D apart: behind the surface
of an obstacle (inside it; the mesh must be closed), in front of it for the container's
wall (outside it, so the fluid rests on the mesh's own surface; the mesh may be open, as a
bowl, its faces' normals pointing away from the fluid). A block fills the lattice points
inside a closed mesh. The built-in meshes (``cylinder``, ``ramp``, ``blob``) are made by
scripts/make_meshes.py.
"""

from __future__ import annotations

import functools
import math
from importlib import resources
from pathlib import Path

import numpy as np
from numba import njit, prange

BUILTIN_FOLDER = resources.files("kapka.data").joinpath("meshes")
SUFFIXES = (".obj", ".stl", ".ply")
CLEARANCE = 0.45  # of the spacing: the least distance of fluid and wall particles from a mesh


class MeshError(ValueError):
    """A mesh file that is missing, unreadable or unfit for its use (one line)."""


def builtin_meshes() -> list[str]:
    return sorted(p.name[:-4] for p in BUILTIN_FOLDER.iterdir() if p.name.endswith(".obj"))


def resolve(name: str, folder: Path | None) -> str:
    """A built-in mesh's name as it is, a file's path made absolute (relative to ``folder``,
    the scene file's, so that a recording's scene still finds it)."""
    if name in builtin_meshes():
        return name
    path = Path(name).expanduser()
    if not path.is_absolute() and folder is not None:
        path = folder / path
    return str(path.resolve())


@functools.lru_cache(maxsize=16)
def _read(name: str):
    import trimesh

    path = BUILTIN_FOLDER.joinpath(f"{name}.obj") if name in builtin_meshes() else Path(name)
    if Path(str(path)).suffix.lower() not in SUFFIXES:
        raise MeshError(f"{name}: a mesh must be an OBJ, STL or PLY file")
    if not Path(str(path)).exists():
        raise MeshError(
            f"{name}: no such mesh file (built-in meshes: {', '.join(builtin_meshes())})"
        )
    try:
        mesh = trimesh.load_mesh(str(path), process=True)
    except Exception as exc:  # trimesh raises many kinds for a bad file
        raise MeshError(f"{name}: cannot read the mesh: {str(exc).splitlines()[0][:200]}") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise MeshError(f"{name}: the file holds no triangle mesh")
    return mesh


def placed(item, closed: bool):
    """The trimesh of a scene item with a ``mesh`` field, scaled, rotated and moved; with
    ``closed`` it must be watertight."""
    from trimesh.transformations import euler_matrix

    mesh = _read(item.mesh).copy()
    if closed and not mesh.is_watertight:
        raise MeshError(
            f"{item.mesh}: the mesh is not closed (watertight), which a solid or a block of "
            "fluid needs; close its holes or use it as the container's wall"
        )
    mesh.apply_scale(item.scale)
    mesh.apply_transform(euler_matrix(*np.radians(item.rotate), axes="sxyz"))
    mesh.apply_translation(item.translate)
    return mesh


def walls(scene) -> list[tuple]:
    """The meshes that stand in a scene, placed, each with whether its wall lies in front of
    its surface (``outward``: the container's) or behind it (an obstacle's)."""
    out = [(placed(o, True), False) for o in scene.solid_meshes]
    if scene.container.mesh is not None:
        out.append((placed(scene.container, False), True))
    return out


def solids(scene) -> list:
    """The meshes of :func:`walls` alone (for the GUI, the renderer and the USD export)."""
    return [mesh for mesh, _ in walls(scene)]


def vertex_normals(mesh) -> np.ndarray:
    """Unit normals at the vertices, the area-weighted mean of their faces' (n, 3)."""
    summed = np.zeros_like(mesh.vertices)
    weighted = mesh.face_normals * mesh.area_faces[:, None]
    for corner in range(3):
        np.add.at(summed, mesh.faces[:, corner], weighted)
    return summed / np.maximum(np.linalg.norm(summed, axis=1, keepdims=True), 1e-12)


def surface_points(mesh, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Points on every face at most ``spacing`` apart (a triangular grid on it), and each
    one's face normal: (n, 3), (n, 3)."""
    points, normals = [], []
    for (a, b, c), normal in zip(mesh.triangles, mesh.face_normals, strict=True):
        steps = max(1, math.ceil(max(np.linalg.norm(b - a), np.linalg.norm(c - a)) / spacing))
        i, j = np.meshgrid(np.arange(steps + 1), np.arange(steps + 1), indexing="ij")
        keep = (i + j) <= steps
        u, w = i[keep] / steps, j[keep] / steps
        points.append(a + np.outer(u, b - a) + np.outer(w, c - a))
        normals.append(np.broadcast_to(normal, (len(u), 3)))
    return np.concatenate(points), np.concatenate(normals)


def wall_particles(mesh, spacing: float, layers: int, outward: bool) -> np.ndarray:
    """Boundary particles of a mesh wall (module docstring): the points of the lattice of
    ``spacing`` D that lie behind the surface (inside) or in front of it (``outward``) by
    (0.45 to ``layers`` + 0.45) D, as a box's wall rows lie D/2, 3D/2, ... behind its face:
    the distance to the nearest of the surface's samples (a third of a spacing apart), the
    side from the inside test of a closed mesh or the nearest face's normal of an open one.
    Unlike copies of the surface pushed along its normals, the lattice leaves no gap at an
    edge. (n, 3)."""
    from .sph.grid import GridGeometry, NeighbourSearch

    samples, normals = surface_points(mesh, spacing / 3.0)
    band = (layers + CLEARANCE) * spacing
    reach = layers + 1
    cells = np.floor(samples / spacing).astype(np.int64)
    corner = cells.min(axis=0) - reach
    occupied = np.zeros(cells.max(axis=0) - corner + reach + 1, bool)
    occupied[tuple((cells - corner).T)] = True
    for axis in range(3):  # grown by ``reach`` cells along every axis: the band's cells
        grown = occupied.copy()
        for shift in range(1, reach + 1):
            grown |= np.roll(occupied, shift, axis) | np.roll(occupied, -shift, axis)
        occupied = grown
    candidates = (np.argwhere(occupied) + corner + 0.5) * spacing
    radius = band + spacing
    lower, upper = candidates.min(axis=0) - radius, candidates.max(axis=0) + radius
    search = NeighbourSearch(GridGeometry.covering(lower, upper, radius / 2, 3), radius)
    inside_grid, order, start = search.sort(samples.astype(np.float32))
    sorted_samples = np.ascontiguousarray(samples[inside_grid][order], np.float32)
    sorted_normals = normals[inside_grid][order]
    nbr, count = search.neighbours(candidates.astype(np.float32), sorted_samples, start)
    distance, depth = _nearest(candidates, sorted_samples, sorted_normals, nbr, count)
    if mesh.is_watertight:  # the side from the inside test: exact at edges and corners
        front = ~inside(mesh, candidates)
    else:  # an open mesh: the side its nearest face's normal faces
        front = depth > 0.0
    keep = (front == outward) & (distance >= CLEARANCE * spacing) & (distance <= band)
    return candidates[keep].astype(np.float32)


@njit(cache=True, parallel=True)
def _nearest(points, samples, normals, nbr, count):
    """Per point, the distance to its nearest listed sample and its offset along that
    sample's normal (inf and 0 without one)."""
    n = points.shape[0]
    distance = np.full(n, np.inf)
    depth = np.zeros(n)
    for i in prange(n):
        for k in range(count[i]):
            j = nbr[i, k]
            d0 = points[i, 0] - samples[j, 0]
            d1 = points[i, 1] - samples[j, 1]
            d2 = points[i, 2] - samples[j, 2]
            r = (d0 * d0 + d1 * d1 + d2 * d2) ** 0.5
            if r < distance[i]:
                distance[i] = r
                depth[i] = d0 * normals[j, 0] + d1 * normals[j, 1] + d2 * normals[j, 2]
    return distance, depth


def near_surface(mesh, points: np.ndarray, distance: float) -> np.ndarray:
    """Which points lie closer than ``distance`` to the surface (to its samples a sixth of
    that apart)."""
    from .sph.grid import near_points

    if len(points) == 0:
        return np.zeros(0, bool)
    samples, _ = surface_points(mesh, distance / 6.0)
    return near_points(points, samples, distance)


@njit(cache=True, parallel=True, fastmath=True)
def winding_numbers(points, triangles):
    """The winding number of the closed surface ``triangles`` (m, 3, 3) about each point: the
    solid angles of its triangles summed over 4 pi (Van Oosterom & Strackee 1983,
    "The solid angle of a plane triangle", Eq. 8; Jacobson et al. 2013, "Robust inside-outside
    segmentation using generalized winding numbers"): +-1 inside, 0 outside."""
    out = np.empty(points.shape[0])
    for i in prange(points.shape[0]):
        total = 0.0
        for t in range(triangles.shape[0]):
            a0 = triangles[t, 0, 0] - points[i, 0]
            a1 = triangles[t, 0, 1] - points[i, 1]
            a2 = triangles[t, 0, 2] - points[i, 2]
            b0 = triangles[t, 1, 0] - points[i, 0]
            b1 = triangles[t, 1, 1] - points[i, 1]
            b2 = triangles[t, 1, 2] - points[i, 2]
            c0 = triangles[t, 2, 0] - points[i, 0]
            c1 = triangles[t, 2, 1] - points[i, 1]
            c2 = triangles[t, 2, 2] - points[i, 2]
            la = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
            lb = math.sqrt(b0 * b0 + b1 * b1 + b2 * b2)
            lc = math.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
            volume = a0 * (b1 * c2 - b2 * c1) + a1 * (b2 * c0 - b0 * c2) + a2 * (b0 * c1 - b1 * c0)
            ab = a0 * b0 + a1 * b1 + a2 * b2
            bc = b0 * c0 + b1 * c1 + b2 * c2
            ca = c0 * a0 + c1 * a1 + c2 * a2
            total += 2.0 * math.atan2(volume, la * lb * lc + ab * lc + bc * la + ca * lb)
        out[i] = total / (4.0 * math.pi)
    return out


def inside(mesh, points: np.ndarray) -> np.ndarray:
    """Which points lie inside the closed mesh: winding number above one half in magnitude
    (:func:`winding_numbers`; either orientation of the faces). trimesh's ray test, used
    before, held every candidate pair of a ray and a triangle at once: a 20,480-triangle
    ellipsoid filled at 1 mm exhausted the memory, at 1.5 mm it took 37 s and 12.6 GB."""
    points = np.asarray(points, np.float64)
    if len(points) == 0:
        return np.zeros(0, bool)
    lower, upper = mesh.bounds
    candidates = np.flatnonzero(((points >= lower) & (points <= upper)).all(axis=1))
    result = np.zeros(len(points), bool)
    triangles = np.ascontiguousarray(mesh.triangles, np.float64)
    result[candidates] = np.abs(winding_numbers(points[candidates], triangles)) > 0.5
    return result


def fill(mesh, spacing: float) -> np.ndarray:
    """The points of the lattice of ``spacing`` (cell centres from the mesh's lower corner)
    inside the closed mesh (n, 3)."""
    lower, upper = mesh.bounds
    counts = np.maximum(np.floor((upper - lower) / spacing + 1e-6).astype(int), 1)
    axes = [lower[a] + (np.arange(counts[a]) + 0.5) * spacing for a in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    return grid[inside(mesh, grid)].astype(np.float32)
