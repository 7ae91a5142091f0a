"""Rigid bodies two-way coupled to the fluid (Akinci, Ihmsen, Akinci, Solenthaler and
Teschner 2012, "Versatile rigid-fluid coupling for incompressible SPH", Sec. 4-5).

A body (``[[bodies]]``: a box, a sphere or a closed mesh, with a density or a mass) is sampled
by boundary particles on the particles' lattice in ``walls.layers`` rows behind its surface,
fixed in its frame; their Akinci volumes V_b = gamma / sum_k W_bk over the body's own
particles stay as they are. The fluid sees them as it sees a wall of boundary particles
(kapka.sph.boundary.akinci2012, the mirrored pressure p_b = p_i + rho_i g . (x_b - x_i));
each pair's force on the fluid particle acts back on the body at x_b (Eq. 13):

    F = -sum_i sum_b m_i a_ib,   tau = -sum_i sum_b (x_b - c) x m_i a_ib,

with a_ib the pair's pressure push and friction, from the fluid's state at the start of the
step (WCSPH: the very pressure of its own forces, so fluid and bodies trade momentum exactly;
DFSPH and IISPH: the pressure their solves end with). The body then moves by symplectic Euler:
v += dt (F / M + g), c += dt v, the angular momentum L = I omega += dt tau with the inertia
I = R I_body R^T, and the orientation quaternion q += dt / 2 (0, omega) q, renormalised.
Bodies collide with the container's box inelastically: a body whose particle passes a face
is put back and loses its velocity into the face. Left out: the bodies' velocity in the fluid's
equations (the fluid meets a body as a wall at rest that has moved since the last step),
collisions between bodies and with obstacles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from .meshes import CLEARANCE
from .sph.boundary.akinci2012 import Akinci2012, boundary_volumes, wall_scale
from .sph.grid import GridGeometry, NeighbourSearch
from .sph.kernels import kernel_grad_factor
from .sph.viscosity import morris_pair


@dataclass
class RigidBody:
    """One body: its particles in its own frame (about its centre of mass) and its motion."""

    mass: float
    inertia: np.ndarray  # (3, 3) about the centre of mass, in the body's frame
    local: np.ndarray  # (n, 3) its boundary particles, body frame
    centre: np.ndarray  # (3,) centre of mass, world
    orientation: np.ndarray  # (4,) unit quaternion w, x, y, z: body frame to world
    velocity: np.ndarray  # (3,)
    spin: np.ndarray  # (3,) angular velocity omega, world

    @property
    def rotation(self) -> np.ndarray:
        return rotation_matrix(self.orientation)

    def world_points(self) -> np.ndarray:
        return (self.centre + self.local @ self.rotation.T).astype(np.float32)

    def push(self, force: np.ndarray, torque: np.ndarray, gravity: np.ndarray, dt: float) -> None:
        """One symplectic Euler step under the fluid's ``force`` and ``torque`` and gravity."""
        self.velocity = self.velocity + dt * (force / self.mass + gravity)
        self.centre = self.centre + dt * self.velocity
        rotation = self.rotation
        world_inertia = rotation @ self.inertia @ rotation.T
        momentum = world_inertia @ self.spin + dt * torque
        self.spin = np.linalg.solve(world_inertia, momentum)
        w, x, y, z = self.orientation
        ox, oy, oz = self.spin
        change = 0.5 * dt * np.array(
            [-ox * x - oy * y - oz * z, ox * w + oy * z - oz * y,
             -ox * z + oy * w + oz * x, ox * y - oy * x + oz * w]
        )  # fmt: skip
        q = self.orientation + change
        self.orientation = q / np.linalg.norm(q)

    def keep_in(self, lower: np.ndarray, upper: np.ndarray, margin: float, dimension: int):
        """Put the body back inside [lower + margin, upper - margin] where a particle passed
        a face, and stop its motion into that face."""
        points = self.world_points()
        for a in range(dimension):
            low = lower[a] + margin - points[:, a].min()
            high = points[:, a].max() - (upper[a] - margin)
            if low > 0.0:
                self.centre[a] += low
                self.velocity[a] = max(self.velocity[a], 0.0)
            elif high > 0.0:
                self.centre[a] -= high
                self.velocity[a] = min(self.velocity[a], 0.0)


def rotation_matrix(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def quaternion_from_degrees(angles) -> np.ndarray:
    """The unit quaternion of the rotation about x, then y, then z by ``angles`` (degrees)."""
    q = np.array([1.0, 0.0, 0.0, 0.0])
    for axis, angle in enumerate(np.radians(angles)):
        turn = np.zeros(4)
        turn[0], turn[1 + axis] = math.cos(angle / 2), math.sin(angle / 2)
        q = _product(turn, q)
    return q / np.linalg.norm(q)


def _product(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array(
        [w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
         w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2]
    )  # fmt: skip


def initial_pose(body) -> tuple[np.ndarray, np.ndarray]:
    """Where a ``[[bodies]]`` entry starts: its centre of mass (3,) and its orientation
    quaternion (w, x, y, z); a mesh is placed already, so it starts unturned."""
    if body.mesh is not None:
        from . import meshes

        return np.asarray(meshes.placed(body, True).center_mass, float), np.array([1.0, 0, 0, 0])
    return np.array([*body.centre, 0.0, 0.0][:3], float), quaternion_from_degrees(body.rotate)


def make_body(body, dimension: int, spacing: float, layers: int) -> RigidBody:
    """A scene's ``[[bodies]]`` entry as a RigidBody: its particles (module docstring), mass
    and inertia (of the exact shape: a box, a sphere or disc, or the mesh by trimesh)."""
    from . import meshes

    d = dimension
    centre, orientation = initial_pose(body)
    if body.mesh is not None:
        mesh = meshes.placed(body, True)
        volume = float(mesh.volume)
        density = body.density if body.mass is None else body.mass / volume
        mesh.apply_translation(-centre)
        inertia = np.asarray(mesh.moment_inertia, float) * density  # per unit density
        mass = density * volume
        local = meshes.wall_particles(mesh, spacing, layers, outward=False).astype(float)
    else:
        if body.shape == "box":
            sides = np.array([*body.size, 1.0, 1.0][:3], float)
            volume = float(np.prod(sides[:d]))
            local = _box_rows(sides, d, spacing, layers)
        else:
            radius = body.size[0] / 2
            volume = math.pi * radius**2 if d == 2 else 4 / 3 * math.pi * radius**3
            local = _ball_rows(radius, d, spacing, layers)
        density = body.density if body.mass is None else body.mass / volume
        mass = density * volume
        if body.shape == "box":
            a, b, c = sides if d == 3 else (*sides[:2], 0.0)
            inertia = mass / 12 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])
        else:
            share = 0.5 if d == 2 else 0.4
            inertia = share * mass * radius**2 * np.eye(3)
    if d == 2:  # only the turn about z exists; keep the others finite
        inertia[0, 0] = inertia[1, 1] = inertia[2, 2]
    velocity = np.array([*(body.velocity or [0.0] * d), 0.0, 0.0][:3], float)
    return RigidBody(mass, inertia, local, centre, orientation, velocity, np.zeros(3))


def _box_rows(sides: np.ndarray, d: int, spacing: float, layers: int) -> np.ndarray:
    """Lattice cell centres of the box (about its centre) within ``layers`` rows of a face."""
    counts = np.maximum(np.round(sides[:d] / spacing).astype(int), 1)
    axes = [(np.arange(n) - (n - 1) / 2) * spacing for n in counts]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, d)
    depth = np.min(sides[:d] / 2 - np.abs(grid), axis=1)
    points = grid[depth < layers * spacing]
    return np.pad(points, ((0, 0), (0, 3 - d)))


def _ball_rows(radius: float, d: int, spacing: float, layers: int) -> np.ndarray:
    """Lattice points (about the centre) CLEARANCE to layers + CLEARANCE spacings inside the
    sphere, as a mesh's wall (kapka.meshes)."""
    n = int(math.ceil(radius / spacing)) + 1
    axis = (np.arange(-n, n + 1)) * spacing
    grid = np.stack(np.meshgrid(*[axis] * d, indexing="ij"), -1).reshape(-1, d)
    depth = radius - np.linalg.norm(grid, axis=1)
    points = grid[(depth >= CLEARANCE * spacing) & (depth <= (layers + CLEARANCE) * spacing)]
    return np.pad(points, ((0, 0), (0, 3 - d)))


def body_shape(item, dimension: int, spacing: float):
    """A trimesh of the body in its own frame (about its centre of mass), for drawing; a 2D
    body as a slab one spacing thick."""
    import trimesh

    from . import meshes

    if item.mesh is not None:
        mesh = meshes.placed(item, True)
        mesh.apply_translation(-np.asarray(mesh.center_mass))
        return mesh
    if item.shape == "box":
        sides = [*item.size, spacing][:3]
        return trimesh.creation.box(extents=sides)
    radius = item.size[0] / 2
    if dimension == 2:
        return trimesh.creation.cylinder(radius=radius, height=spacing, sections=32)
    return trimesh.creation.icosphere(subdivisions=2, radius=radius)


def posed_shapes(scene, poses) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Each body's drawing mesh at its pose (k, 7): (vertices, triangles, normals), world."""
    from .meshes import vertex_normals

    out = []
    for item, pose in zip(scene.bodies, poses, strict=True):
        shape = body_shape(item, scene.dimension, scene.spacing)
        rotation = rotation_matrix(pose[3:])
        vertices = pose[:3] + shape.vertices @ rotation.T
        out.append((vertices, np.asarray(shape.faces), vertex_normals(shape) @ rotation.T))
    return out


def body_contains(body: RigidBody, item, x: np.ndarray, d: int) -> np.ndarray:
    """Which points (n, 3) lie inside the body (its shape as placed now)."""
    from . import meshes

    if item.mesh is not None:
        return meshes.inside(meshes.placed(item, True), x)
    local = (np.asarray(x, float) - body.centre) @ body.rotation  # into the body's frame
    if item.shape == "box":
        sides = np.array([*item.size, np.inf, np.inf][:3])
        return np.all(np.abs(local[:, :d]) < sides[:d] / 2, axis=1)
    return np.linalg.norm(local[:, :d], axis=1) < item.size[0] / 2


@njit(cache=True, fastmath=True)
def reactions(x, v, rho, p, xb, vb, owner, nbr, count, near, mat, centres, force, torque):
    """The module docstring's F and tau of every body (added into ``force``, ``torque``):
    minus each pair's force of kapka.sph.boundary.akinci2012.wall_forces, at x_b."""
    inv_h = 1.0 / mat.h
    h2 = mat.h * mat.h
    g0, g1, g2 = mat.gravity_x, mat.gravity_y, mat.gravity_z
    for m in range(near.shape[0]):
        i = near[m]
        inv_rho2 = 1.0 / (rho[i] * rho[i])
        pi_term = p[i] * inv_rho2
        for k in range(count[i]):
            b = nbr[i, k]
            d0, d1, d2 = x[i, 0] - xb[b, 0], x[i, 1] - xb[b, 1], x[i, 2] - xb[b, 2]
            r2 = d0 * d0 + d1 * d1 + d2 * d2
            g = kernel_grad_factor(np.sqrt(r2), inv_h, mat.sigma)
            p_wall = max(p[i] - (rho[i] * g0 * d0 + rho[i] * g1 * d1 + rho[i] * g2 * d2), 0.0)
            s = -mat.rest_density * vb[b] * (pi_term + p_wall * inv_rho2) * g
            drag = mat.wall_viscosity * morris_pair(r2, h2, vb[b], g)
            f0 = -mat.mass * (s * d0 + drag * v[i, 0])
            f1 = -mat.mass * (s * d1 + drag * v[i, 1])
            f2 = -mat.mass * (s * d2 + drag * v[i, 2])
            j = owner[b]
            force[j, 0] += f0
            force[j, 1] += f1
            force[j, 2] += f2
            r0, r1, rr2 = (
                xb[b, 0] - centres[j, 0],
                xb[b, 1] - centres[j, 1],
                xb[b, 2] - centres[j, 2],
            )
            torque[j, 0] += r1 * f2 - rr2 * f1
            torque[j, 1] += rr2 * f0 - r0 * f2
            torque[j, 2] += r0 * f1 - r1 * f0


class BodyWalls(Akinci2012):
    """The bodies' boundary particles as a boundary method (kapka.sph.boundary) that moves:
    ``move`` puts them where their bodies are now. Each body's volumes come from its own
    particles once, so they do not change as the bodies move or meet."""

    title, label = "rigid bodies' boundary particles, Akinci et al. 2012", "bodies"
    moves = True

    def __init__(self, bodies: list[RigidBody], geometry, material, diameter: float, layers: int):
        self.h, self.sigma = material.h, material.sigma
        self.bodies = bodies
        self.adhesion = 0.0  # no adhesion to the bodies: their reactions would miss it
        self.search = NeighbourSearch(geometry, material.h)
        gamma = wall_scale(
            material.dimension, diameter, material.h, layers, material.mass / material.rest_density
        )
        volumes = []
        for body in bodies:
            points = body.local.astype(np.float32)
            lower, upper = points.min(axis=0) - material.h, points.max(axis=0) + material.h
            own = NeighbourSearch(
                GridGeometry.covering(lower, upper, material.h / 2, 3), material.h
            )
            inside, order, start = own.sort(points)
            nbr, count = own.neighbours(points[order], points[order], start)
            volume = np.empty(len(points), np.float32)
            volume[order] = boundary_volumes(points[order], nbr, count, 1.0 / self.h, self.sigma)
            volumes.append(gamma * volume)
        self._volumes = np.concatenate(volumes)
        self._owners = np.concatenate([np.full(len(b.local), k) for k, b in enumerate(bodies)])
        self.move()

    def move(self) -> None:
        """Sort the bodies' particles where the bodies are now."""
        points = np.concatenate([body.world_points() for body in self.bodies])
        taken = self.place(points, self._volumes)
        self.owner = np.ascontiguousarray(self._owners[taken])

    def reactions(self, x, v, rho, p, mat) -> tuple[np.ndarray, np.ndarray]:
        """(force, torque) (k, 3) of the fluid on each body (module docstring)."""
        k = len(self.bodies)
        force, torque = np.zeros((k, 3)), np.zeros((k, 3))
        centres = np.array([body.centre for body in self.bodies])
        args = (self.x, self.volume, self.owner, self.nbr, self.count, self.near, mat)
        reactions(x, v, rho, p, *args, centres, force, torque)
        return force, torque
