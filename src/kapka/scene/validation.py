"""Scene checks beyond each field's own range: shapes, placements, enough memory."""

from __future__ import annotations

import os

import numpy as np

from ..sph.solvers import SOLVERS
from ..sph.surface_tension import SURFACE_TENSIONS
from .schema import Scene, SceneError

# Rough memory one fluid particle needs while simulating: state, sort buffers and its neighbour
# list (measured: 0.47 kB per particle at 1M particles in 3D with the density-map walls;
# boundary particles add their own lists), with room to spare.
BYTES_PER_PARTICLE = 800


def check_scene(scene: Scene, label: str) -> None:
    """Raise :class:`SceneError` for the first thing of ``scene`` that cannot be simulated."""
    d = scene.dimension
    if isinstance(scene.gravity, list):
        _check_length(scene.gravity, d, label, "gravity")
    elif scene.gravity < 0:
        raise SceneError(
            f"{label}: gravity: must be at least 0, got {scene.gravity:g} (a number is the "
            "size along -y; give a vector for another direction)"
        )
    _check_meshes(scene, label)
    for name, box in [("container", scene.container)] + [
        (f"obstacles.{i}", b) for i, b in enumerate(scene.obstacles) if b.mesh is None
    ]:
        if box.min is None or box.max is None:
            raise SceneError(f"{label}: {name}: give min and max (a box) or a mesh")
        _check_box(box.min, box.max, d, label, name)
    for i, probe in enumerate(scene.probes):
        _check_length(probe.at, d, label, f"probes.{i}.at")
    _check_periodic(scene, label)
    _check_adhesion(scene, label)
    if not scene.blocks and not scene.inlets:
        raise SceneError(
            f"{label}: blocks: the scene has no fluid (add a [[blocks]] or an [[inlets]] table)"
        )
    c = scene.container
    for i, box in enumerate(scene.outlets):
        _check_box(box.min, box.max, d, label, f"outlets.{i}")
    for i in range(len(scene.inlets)):
        _check_inlet(scene, i, label)
    for i, body in enumerate(scene.bodies):
        _check_body(scene, body, label, f"bodies.{i}")
    _check_overlaps(scene, label)
    for i, block in enumerate(scene.blocks):
        where = f"blocks.{i}"
        if block.mesh is not None:
            if block.max is not None or block.count is not None or block.shape != "box":
                raise SceneError(f"{label}: {where}: a mesh block takes no max, count or shape")
            if block.velocity is not None:
                _check_length(block.velocity, d, label, where + ".velocity")
            continue
        if (block.max is None) == (block.count is None):
            raise SceneError(
                f"{label}: {where}: give either max or count, not "
                f"{'both' if block.max is not None else 'neither'}"
            )
        if block.count is not None:
            _check_length(block.count, d, label, where + ".count")
            if any(n < 1 for n in block.count):
                raise SceneError(f"{label}: {where}.count: every count must be at least 1")
        if block.velocity is not None:
            _check_length(block.velocity, d, label, where + ".velocity")
        lower, upper = scene.block_corners(block)
        _check_box(lower, upper, d, label, where)
        for axis in range(d):
            if lower[axis] < c.min[axis] - 1e-9 or upper[axis] > c.max[axis] + 1e-9:
                raise SceneError(
                    f"{label}: {where}: block [{_fmt(lower)}]..[{_fmt(upper)}] lies outside the "
                    f"container [{_fmt(c.min)}]..[{_fmt(c.max)}] along {'xyz'[axis]}"
                )
    needed = scene.fluid_particle_estimate() * BYTES_PER_PARTICLE
    available = _available_memory()
    if needed > available:
        raise SceneError(
            f"{label}: blocks: about {scene.fluid_particle_estimate():.3g} particles need about "
            f"{needed / 1e9:.3g} GB of memory, but only {available / 1e9:.3g} GB are available "
            f"(increase fluid.particle_radius or shrink the blocks)"
        )


def _check_meshes(scene: Scene, label: str) -> None:
    """Meshes in a 3D scene only, each file readable, closed where it must be, placed with
    3 components."""
    from ..meshes import MeshError, placed  # here: kapka.meshes needs trimesh

    for where, item, closed in scene.mesh_items():
        if scene.dimension != 3:
            raise SceneError(f"{label}: {where}.mesh: meshes need a 3D scene")
        _check_length(item.rotate, 3, label, where + ".rotate")
        _check_length(item.translate, 3, label, where + ".translate")
        try:
            placed(item, closed)
        except MeshError as exc:
            raise SceneError(f"{label}: {where}.mesh: {exc}") from None


def _check_body(scene: Scene, body, label: str, where: str) -> None:
    """A body has a density or a mass, its shape's sizes, a place inside the container, and
    the solver that couples it (kapka.bodies)."""
    d = scene.dimension
    if (body.density is None) == (body.mass is None):
        raise SceneError(f"{label}: {where}: give either density or mass")
    if not SOLVERS[scene.simulation.solver].couples_bodies:
        coupling = " or ".join(name for name, s in SOLVERS.items() if s.couples_bodies)
        raise SceneError(
            f"{label}: {where}: rigid bodies need simulation.solver = {coupling} (DFSPH and "
            "IISPH meet a moving body as a wall at rest, and at their long steps a light body "
            "is thrown out of the water)"
        )
    if body.velocity is not None:
        _check_length(body.velocity, d, label, where + ".velocity")
    if body.mesh is not None:
        return
    _check_length(body.centre, d, label, where + ".centre")
    _check_length(body.size, d if body.shape == "box" else 1, label, where + ".size")
    if any(s <= 0 for s in body.size):
        raise SceneError(f"{label}: {where}.size: every size must be positive")
    c = scene.container
    for axis in range(d):
        half = (body.size[axis] if body.shape == "box" else body.size[0]) / 2
        if body.centre[axis] - half < c.min[axis] or body.centre[axis] + half > c.max[axis]:
            raise SceneError(
                f"{label}: {where}: the body at [{_fmt(body.centre)}] reaches outside the "
                f"container [{_fmt(c.min)}]..[{_fmt(c.max)}] along {'xyz'[axis]}"
            )


def _solid(item, d: int) -> tuple[np.ndarray, np.ndarray, float | None]:
    """A box body or obstacle as (lower, upper, None), a sphere body as (centre, centre, r)."""
    if getattr(item, "shape", "box") == "sphere":
        centre = np.asarray(item.centre[:d], float)
        return centre, centre, item.size[0] / 2
    if hasattr(item, "centre"):
        centre, half = np.asarray(item.centre[:d], float), np.asarray(item.size[:d], float) / 2
        return centre - half, centre + half, None
    return np.asarray(item.min[:d], float), np.asarray(item.max[:d], float), None


def _overlap(a, b) -> bool:
    """Whether two solids of _solid share a volume (touching is no overlap)."""
    (lo_a, hi_a, r_a), (lo_b, hi_b, r_b) = a, b
    if r_a is not None and r_b is not None:
        return float(np.linalg.norm(lo_a - lo_b)) < r_a + r_b
    if r_a is not None or r_b is not None:  # a sphere and a box: the box's point nearest
        (centre, _, r), (lo, hi, _) = (a, b) if r_a is not None else (b, a)
        return float(np.linalg.norm(np.clip(centre, lo, hi) - centre)) < r
    return bool(np.all(np.minimum(hi_a, hi_b) > np.maximum(lo_a, lo_b)))


def _check_overlaps(scene: Scene, label: str) -> None:
    """Bodies start clear of the box obstacles and of each other (no solid meets a body but
    through the fluid)."""
    d = scene.dimension
    bodies = [(f"bodies.{i}", b) for i, b in enumerate(scene.bodies) if b.mesh is None]
    boxes = [(f"obstacles.{i}", o) for i, o in enumerate(scene.obstacles) if o.mesh is None]
    for k, (where, body) in enumerate(bodies):
        for other, solid in boxes + bodies[k + 1 :]:
            if _overlap(_solid(body, d), _solid(solid, d)):
                raise SceneError(
                    f"{label}: {where}: the body at [{_fmt(body.centre)}] overlaps {other}; "
                    "a body must start clear of the obstacles and the other bodies"
                )


def _check_inlet(scene: Scene, index: int, label: str) -> None:
    """An inlet has a velocity and its opening lies inside the container."""
    from ..inlets import openings  # here: kapka.inlets imports the scene package

    d, inlet, where = scene.dimension, scene.inlets[index], f"inlets.{index}"
    _check_length(inlet.centre, d, label, where + ".centre")
    _check_length(inlet.velocity, d, label, where + ".velocity")
    if not any(inlet.velocity):
        raise SceneError(f"{label}: {where}.velocity: an inlet needs a velocity, got zero")
    if d == 2 and inlet.shape == "disc":
        raise SceneError(f"{label}: {where}.shape: a 2D inlet is a segment (rectangle), not a disc")
    if inlet.stop is not None and inlet.stop <= inlet.start:
        raise SceneError(
            f"{label}: {where}.stop: {inlet.stop:g} s must come after start = {inlet.start:g} s"
        )
    c = scene.container
    opening = openings(scene)[index]
    behind = opening.points - scene.support_radius * opening.normal  # where its layers start
    points = np.concatenate([opening.points, behind])[:, :d]
    for axis in range(d):
        if points[:, axis].min() < c.min[axis] or points[:, axis].max() > c.max[axis]:
            raise SceneError(
                f"{label}: {where}: the opening (centre [{_fmt(inlet.centre)}], width "
                f"{inlet.width:g} m) or the support radius behind it, where its layers start, "
                f"reaches outside the container [{_fmt(c.min)}]..[{_fmt(c.max)}] along "
                f"{'xyz'[axis]}"
            )


def _check_periodic(scene: Scene, label: str) -> None:
    """A periodic axis exists in the scene, spans at least 3 support radii (so a pair has
    one nearest image and the wrapped neighbour cells do not repeat), and needs the density
    map's walls, whose container simply has no faces along it."""
    c, where = scene.container, "container.periodic"
    for axis in c.periodic:
        a = "xyz".index(axis)
        if a >= scene.dimension:
            raise SceneError(f"{label}: {where}: a {scene.dimension}D scene has no {axis} axis")
        length, least = c.max[a] - c.min[a], 3.0 * scene.support_radius
        if length < least * (1 - 1e-9):
            raise SceneError(
                f"{label}: {where}: the container spans {length:g} m along {axis}, less than "
                f"the {least:g} m (3 support radii) a periodic axis needs"
            )
    if c.periodic and scene.walls.method != "koschier2017":
        raise SceneError(
            f"{label}: {where}: periodic axes need walls.method = koschier2017 "
            f"(got {scene.walls.method})"
        )
    if len(set(c.periodic)) != len(c.periodic):
        raise SceneError(f"{label}: {where}: an axis is named twice")


def _check_adhesion(scene: Scene, label: str) -> None:
    """Adhesion to the walls (kapka.sph.boundary.adhesion) goes with a surface tension that
    holds a drop pulled to a wall together (``ADHESION`` in kapka.sph.surface_tension)."""
    f = scene.fluid
    if scene.walls.adhesion == 0.0:
        return
    fits = " or ".join(n for n, m in SURFACE_TENSIONS.items() if m.ADHESION)
    if f.surface_tension == 0.0:
        raise SceneError(
            f"{label}: walls.adhesion: needs a surface tension to hold the fluid together "
            f"(fluid.surface_tension > 0, fluid.surface_tension_model = {fits})"
        )
    if not SURFACE_TENSIONS[f.surface_tension_model].ADHESION:
        raise SceneError(
            f"{label}: walls.adhesion: needs fluid.surface_tension_model = {fits} (with "
            f"{f.surface_tension_model} a drop pulled to a wall sheds particles along it)"
        )


def _check_length(vector, d: int, label: str, where: str) -> None:
    if len(vector) != d:
        raise SceneError(
            f"{label}: {where}: expected {d} components for a {d}D scene, got {len(vector)}"
        )


def _check_box(lower, upper, d: int, label: str, where: str) -> None:
    _check_length(lower, d, label, where + ".min")
    _check_length(upper, d, label, where + ".max")
    for axis in range(d):
        if upper[axis] <= lower[axis]:
            raise SceneError(
                f"{label}: {where}: max must exceed min along {'xyz'[axis]} "
                f"({upper[axis]:g} <= {lower[axis]:g})"
            )


def _fmt(vector) -> str:
    return ", ".join(f"{v:g}" for v in vector)


def _available_memory() -> int:
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
