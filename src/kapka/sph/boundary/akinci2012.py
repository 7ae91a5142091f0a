"""Solid walls as boundary particles (Akinci et al. 2012, "Versatile rigid-fluid coupling").

A wall is sampled by a few layers of particles on the fluid's lattice spacing. Each boundary
particle b gets the volume V_b = 1 / sum_k W_bk over its boundary neighbours k (Akinci 2012,
Eq. 4), so an irregular or thin sampling still weighs right. Boundary particles contribute
rho0 V_b W_ib to a fluid particle's density (Eq. 6) and push with a pressure force in which the
boundary mirrors the fluid particle's own pressure (Eq. 10 with p_b = p_i, rho_b = rho_i).

Under WCSPH a wall particle b takes the fluid particle's pressure plus the hydrostatic
difference between them, p_b = p_i + rho_i g . (x_b - x_i) (the gravity term of Adami et al.
2012, Eq. 27), so a fluid at rest on a floor feels the pressure of the fluid that would
continue below it. Friction is Monaghan's viscosity against a wall at rest (Akinci 2012,
Eq. 11), with V_b in place of m_j / rho_j.

Because the sum of Eq. 4 misses the fluid side of a wall, it over-weights a wall particle: a
fluid particle resting on its lattice next to a flat wall sees 3.0% (2D) or 2.6% (3D) more
than the rest density, a pressure of 0.03 k that kicks a fluid at rest away from the walls at
the first step (ten times the hydrostatic pressure of the 2D dam break). :func:`wall_scale`
solves once, from the kernel and the sampling alone, for the factor gamma on all V_b that
makes that flat-wall density exact, the boundary contribution scaling gamma of Gissler et al.
2019 / Band et al. 2018 computed rather than chosen.
"""

import math

import numpy as np
from numba import njit, prange

from ..grid import (
    GridGeometry,
    NeighbourSearch,
    cell_indices,
    cells_within_reach,
    gather_rows,
    gather_values,
)
from ..kernels import kernel_grad_factor, kernel_w
from ..material import Material
from ..targets import copy, cuda, empty, flatnonzero, on_device, two_targets
from ..viscosity import morris_pair
from .adhesion import lattice_strength, potential, shape
from .sampling import container_walls, half_lattice_sum, lattice_rows_sum, solid_box


class Akinci2012:
    """Boundary particles of the container and the obstacles, with their volumes; with
    ``boxes`` false those of the scene's meshes only (kapka.meshes; the density map's
    partner in kapka.sph.boundary.combined)."""

    title = "boundary particles, Akinci et al. 2012"
    label = "Akinci particles"  # in benchmark rows
    samples_meshes = True  # the scene's mesh walls are among its particles

    def __init__(
        self, scene, geometry: GridGeometry, material: Material, diameter: float, boxes=True
    ):
        layers = scene.walls.layers
        c = scene.container
        parts = [mesh_walls(scene, diameter, layers)]
        if boxes:
            parts.append(container_walls(c.min, c.max, diameter, layers))
            for obstacle in scene.boxes:
                parts.append(solid_box(obstacle.min, obstacle.max, diameter, layers))
        points = np.concatenate(parts)
        self.h, self.sigma = material.h, material.sigma
        self.search = NeighbourSearch(geometry, material.h)
        self.place(points, np.zeros(len(points), np.float32))  # sorted: their volumes next
        nbr, count = self.search.neighbours(self.x, self.x, self._start)
        gamma = wall_scale(
            material.dimension,
            diameter,
            material.h,
            layers,
            material.mass / material.rest_density,
        )
        volumes = gamma * boundary_volumes(self.x, nbr, count, 1.0 / self.h, self.sigma)
        self.volume = volumes.astype(np.float32)
        wall_rows, wall_volume = flat_wall(material.dimension, diameter, material.h, layers)
        self.adhesion = lattice_strength(
            scene.walls.adhesion, material.dimension, diameter, material.h, material.mass,
            wall_rows, gamma * wall_volume,
        )  # fmt: skip
        self.mass = material.mass

    def place(self, points: np.ndarray, volumes: np.ndarray) -> np.ndarray:
        """Take ``points`` (n, 3) with their ``volumes`` as the boundary particles, sorted
        into the grid (those outside it dropped); returns the order taken from them."""
        inside, order, self._start = self.search.sort(points)
        taken = np.flatnonzero(inside)[order]
        self.x = np.ascontiguousarray(points[taken], np.float32)
        self.volume = np.ascontiguousarray(volumes[taken], np.float32)
        self.nbr = np.empty((0, 1), np.int32)
        self.count = np.zeros(0, np.int32)
        self.near = np.zeros(0, np.int64)  # the fluid particles with a wall neighbour
        # the cells from which a query can reach a wall particle: only fluid particles in
        # them search the walls (a sixth of them in the 30k dam break of SPlisHSPlasH's box)
        self._reach = cells_within_reach(self.search.domain, self.x)
        self._cells = np.zeros(0, np.int64)
        return taken

    def find_neighbours(self, x: np.ndarray) -> None:
        """Wall neighbours of every fluid particle (call after each sort of the fluid)."""
        if on_device(x):
            return self._find_neighbours_on_device(x)
        g = self.search.domain
        if self._cells.shape[0] != x.shape[0]:
            self._cells = np.empty(x.shape[0], np.int64)
        cell_indices(x, g.origin, 1.0 / g.cell_size, g.dims, self._cells)
        queries = np.flatnonzero(self._reach[self._cells])
        self.nbr, self.count = self.search.neighbours(x, self.x, self._start, queries)
        self.near = np.flatnonzero(self.count)

    def _find_neighbours_on_device(self, x) -> None:
        """:meth:`find_neighbours` with the boundary's arrays on the GPU
        (kapka.gpu_simulation): the same cells, queries and lists."""
        from ..gpu_grid import GpuNeighbourSearch

        if getattr(self, "_gpu", None) is None:  # sorted again, on the GPU's whole grid
            self._gpu = GpuNeighbourSearch(self.search.domain, self.h)
            _, order, start = self._gpu.sort(self.x)
            x_sorted = empty(self.x.shape, np.float32, self.x)
            volume = empty(self.volume.shape, np.float32, self.volume)
            gather_rows(self.x, order, x_sorted)
            gather_values(self.volume, order, volume)
            self.x, self.volume, self._start = x_sorted, volume, copy(start)
        gpu, n = self._gpu, x.shape[0]
        cells, reach = cuda().device_array(n, np.int64), cuda().device_array(n, np.uint8)
        cell_indices(x, gpu.origin, gpu.inv_cell, gpu.dims, cells)
        gather_values(self._reach, cells, reach)
        queries = flatnonzero(reach)
        self.nbr, self.count = gpu.neighbours(x, self._start, queries, points=self.x)
        self.near = flatnonzero(self.count)

    def keep_inside(self, x: np.ndarray, v: np.ndarray) -> int:
        """Nothing to do: the boundary particles' pressure keeps the fluid out."""
        return 0

    def volume_sums(self, x: np.ndarray, out: np.ndarray) -> None:
        """out_i = sum_b V_b W_ib (float64), written where count_i > 0 only."""
        args = (self.x, self.volume, self.nbr, self.count, self.near)
        wall_volume_sums(x, *args, 1.0 / self.h, self.sigma, out)

    def volume_and_gradient_sums(self, x: np.ndarray, out: np.ndarray, grad: np.ndarray) -> None:
        """out_i = sum_b V_b W_ib and grad_i = sum_b V_b grad W_ib (float64), written where
        count_i > 0 only."""
        args = (self.x, self.volume, self.nbr, self.count, self.near)
        wall_volume_and_gradient_sums(x, *args, 1.0 / self.h, self.sigma, out, grad)

    def forces(self, x, v, rho, p, mat: Material, out) -> None:
        """out_i = the wall's pressure push, friction and adhesion (float64), written where
        count_i > 0 only."""
        args = (self.x, self.volume, self.nbr, self.count, self.near)
        wall_forces(x, v, rho, p, *args, self.adhesion, mat, out)

    def adhesion_energy(self, x: np.ndarray) -> float:
        """The adhesion's potential energy (J; kapka.sph.boundary.adhesion), 0 without."""
        if self.adhesion == 0.0 or self.near.shape[0] == 0:
            return 0.0
        args = (self.x, self.volume, self.nbr, self.count, self.near, 1.0 / self.h)
        return -self.adhesion * self.mass * self.h * adhesion_sums(x, *args)


def mesh_walls(scene, diameter: float, layers: int) -> np.ndarray:
    """The boundary particles of the scene's mesh obstacles (behind their surface) and of its
    container's mesh (in front of it), kapka.meshes; (n, 3)."""
    from ...meshes import wall_particles, walls

    parts = [np.zeros((0, 3), np.float32)]
    parts += [wall_particles(mesh, diameter, layers, out) for mesh, out in walls(scene)]
    return np.concatenate(parts)


@njit(cache=True, parallel=True, fastmath=True)
def boundary_volumes(xb, nbr, count, inv_h, sigma):
    """Akinci 2012, Eq. 4: V_b = 1 / sum_k W(x_b - x_k), the particle itself included."""
    n = xb.shape[0]
    volume = np.empty(n, np.float32)
    for b in prange(n):
        total = 0.0  # the neighbour list includes b itself
        for k in range(count[b]):
            j = nbr[b, k]
            dx = xb[b, 0] - xb[j, 0]
            dy = xb[b, 1] - xb[j, 1]
            dz = xb[b, 2] - xb[j, 2]
            total += kernel_w(np.sqrt(dx * dx + dy * dy + dz * dz), inv_h, sigma)
        volume[b] = 1.0 / total
    return volume


@njit(cache=True, fastmath=True, inline="always")
def wall_volume_sum_of(m, x, xb, vb, nbr, count, near, inv_h, sigma, out):
    """Akinci 2012, Eq. 6 over rho0: out_i = sum_b V_b W_ib of particle i = near[m]."""
    i = near[m]
    xi0, xi1, xi2 = x[i, 0], x[i, 1], x[i, 2]
    total = 0.0
    for k in range(count[i]):
        b = nbr[i, k]
        d0, d1, d2 = xi0 - xb[b, 0], xi1 - xb[b, 1], xi2 - xb[b, 2]
        total += vb[b] * kernel_w(math.sqrt(d0 * d0 + d1 * d1 + d2 * d2), inv_h, sigma)
    out[i] = total


@two_targets(wall_volume_sum_of, trips=lambda *args: args[5].shape[0])
@njit(cache=True, parallel=True, fastmath=True)
def wall_volume_sums(x, xb, vb, nbr, count, near, inv_h, sigma, out):
    """:func:`wall_volume_sum_of` of the particles ``near``."""
    for m in prange(near.shape[0]):
        wall_volume_sum_of(m, x, xb, vb, nbr, count, near, inv_h, sigma, out)


@njit(cache=True, fastmath=True, inline="always")
def wall_volume_and_gradient_sum_of(m, x, xb, vb, nbr, count, near, inv_h, sigma, out, grad):
    """out_i = sum_b V_b W_ib and grad_i = sum_b V_b grad W_ib of particle i = near[m]."""
    i = near[m]
    xi0, xi1, xi2 = x[i, 0], x[i, 1], x[i, 2]
    total = 0.0
    w0 = 0.0
    w1 = 0.0
    w2 = 0.0
    for k in range(count[i]):
        b = nbr[i, k]
        d0, d1, d2 = xi0 - xb[b, 0], xi1 - xb[b, 1], xi2 - xb[b, 2]
        r = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        total += vb[b] * kernel_w(r, inv_h, sigma)
        g = vb[b] * kernel_grad_factor(r, inv_h, sigma)
        w0 += g * d0
        w1 += g * d1
        w2 += g * d2
    out[i] = total
    grad[i, 0] = w0
    grad[i, 1] = w1
    grad[i, 2] = w2


@two_targets(wall_volume_and_gradient_sum_of, trips=lambda *args: args[5].shape[0])
@njit(cache=True, parallel=True, fastmath=True)
def wall_volume_and_gradient_sums(x, xb, vb, nbr, count, near, inv_h, sigma, out, grad):
    """:func:`wall_volume_and_gradient_sum_of` of the particles ``near``."""
    for m in prange(near.shape[0]):
        wall_volume_and_gradient_sum_of(m, x, xb, vb, nbr, count, near, inv_h, sigma, out, grad)


@njit(cache=True, fastmath=True, inline="always")
def wall_force_of(m, x, v, rho, p, xb, vb, nbr, count, near, adhesion, mat, out):
    """Akinci 2012, Eq. 10 with the mirrored pressure p_b = p_i + rho_i g . (x_b - x_i),
    Eq. 11 friction (Morris' Laplacian against a wall at rest, times walls.viscosity; the
    particles do not know the wall's surface, so their velocity is zero, not mirrored) and
    the adhesion of kapka.sph.boundary.adhesion (beta = ``adhesion``), of particle
    i = near[m]."""
    inv_h = 1.0 / mat.h
    h2 = mat.h * mat.h
    g0, g1, g2 = mat.gravity_x, mat.gravity_y, mat.gravity_z
    i = near[m]
    xi0, xi1, xi2 = x[i, 0], x[i, 1], x[i, 2]
    vi0, vi1, vi2 = v[i, 0], v[i, 1], v[i, 2]
    pi_term = p[i] / (rho[i] * rho[i])
    inv_rho2 = 1.0 / (rho[i] * rho[i])
    a0 = 0.0
    a1 = 0.0
    a2 = 0.0
    drag = 0.0
    for k in range(count[i]):
        b = nbr[i, k]
        d0, d1, d2 = xi0 - xb[b, 0], xi1 - xb[b, 1], xi2 - xb[b, 2]
        r2 = d0 * d0 + d1 * d1 + d2 * d2
        r = math.sqrt(r2)
        g = kernel_grad_factor(r, inv_h, mat.sigma)
        p_wall = max(p[i] - (rho[i] * g0 * d0 + rho[i] * g1 * d1 + rho[i] * g2 * d2), 0.0)
        s = -mat.rest_density * vb[b] * (pi_term + p_wall * inv_rho2) * g
        if adhesion > 0.0 and r > 0.0:
            s -= adhesion * vb[b] * shape(r * inv_h) / r
        drag += morris_pair(r2, h2, vb[b], g)
        a0 += s * d0
        a1 += s * d1
        a2 += s * d2
    drag *= mat.wall_viscosity
    out[i, 0] = a0 + drag * vi0
    out[i, 1] = a1 + drag * vi1
    out[i, 2] = a2 + drag * vi2


@two_targets(wall_force_of, trips=lambda *args: args[8].shape[0])
@njit(cache=True, parallel=True, fastmath=True)
def wall_forces(x, v, rho, p, xb, vb, nbr, count, near, adhesion, mat, out):
    """:func:`wall_force_of` of the particles ``near``."""
    for m in prange(near.shape[0]):
        wall_force_of(m, x, v, rho, p, xb, vb, nbr, count, near, adhesion, mat, out)


@njit(cache=True, fastmath=True, inline="always")
def adhesion_sum_of(m, x, xb, vb, nbr, count, near, inv_h):
    """sum_b V_b phi(r_ib / h) of particle i = near[m] (kapka.sph.boundary.adhesion)."""
    i = near[m]
    total = 0.0
    for k in range(count[i]):
        b = nbr[i, k]
        d0, d1, d2 = x[i, 0] - xb[b, 0], x[i, 1] - xb[b, 1], x[i, 2] - xb[b, 2]
        total += vb[b] * potential(math.sqrt(d0 * d0 + d1 * d1 + d2 * d2) * inv_h)
    return total


@two_targets(adhesion_sum_of, trips=lambda *args: args[5].shape[0], total="float64")
@njit(cache=True, parallel=True, fastmath=True)
def adhesion_sums(x, xb, vb, nbr, count, near, inv_h):
    """:func:`adhesion_sum_of` added up over the particles ``near``."""
    total = 0.0
    for m in prange(near.shape[0]):
        total += adhesion_sum_of(m, x, xb, vb, nbr, count, near, inv_h)
    return total


def flat_wall(dimension: int, diameter: float, h: float, layers: int) -> tuple:
    """A flat wall of ``layers`` lattice layers at y = -(k + 1/2) D (the fluid's lattice rows
    at y = (k + 1/2) D): its rows and the Akinci volume (before gamma) of the particle in the
    middle of its first layer, which stands for all of them."""
    wall_rows = -(np.arange(layers) + 0.5) * diameter
    return wall_rows, 1.0 / lattice_rows_sum(dimension, diameter, h, wall_rows, -0.5 * diameter)


def wall_scale(
    dimension: int, diameter: float, h: float, layers: int, fluid_volume: float
) -> float:
    """gamma with rho = rho0 for a fluid particle on its lattice next to the :func:`flat_wall`,
    the fluid particle probed in the first row."""
    wall_rows, wall_volume = flat_wall(dimension, diameter, h, layers)
    probe = 0.5 * diameter
    fluid_part = fluid_volume * half_lattice_sum(dimension, diameter, h)
    wall_part = wall_volume * lattice_rows_sum(dimension, diameter, h, wall_rows, probe)
    return (1.0 - fluid_part) / wall_part
