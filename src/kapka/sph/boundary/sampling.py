"""Boundary particles on the fluid's lattice (the container's walls and solid boxes), and the
kernel sums over lattice rows next to a flat wall with which the boundary methods make a fluid
at rest on its lattice start at its rest density.
"""

import numpy as np
from numba import njit

from ..kernels import kernel_constant, kernel_grad_factor, kernel_w
from ..targets import two_targets


def _offsets_to_rows(dimension: int, diameter: float, h: float, rows, height: float):
    """x_0 - x_j for the lattice points x_j within h in the rows y = ``rows`` (spacing
    ``diameter`` along the other axes) from x_0 = (0, height, 0), and their lengths."""
    reach = int(np.ceil(h / diameter)) + 1
    lateral = np.arange(-2 * reach, 2 * reach + 1) * diameter
    mesh = np.meshgrid(*([lateral, np.asarray(rows)] + [lateral] * (dimension - 2)), indexing="ij")
    offsets = -np.stack([m.ravel() for m in mesh], axis=1)
    offsets[:, 1] += height
    r = np.linalg.norm(offsets, axis=1)
    return offsets[r < h], r[r < h]


def lattice_rows_sum(
    dimension: int, diameter: float, h: float, rows, height: float, of=None
) -> float:
    """sum_j W(x_0 - x_j) over the lattice rows y = ``rows`` from x_0 = (0, height, 0), or
    sum_j of(r_j) of another function ``of`` of the distances (an array) within h."""
    _, r = _offsets_to_rows(dimension, diameter, h, rows, height)
    if of is not None:
        return float(np.sum(of(r)))
    sigma, inv_h = kernel_constant(dimension, h), 1.0 / h
    return sum(kernel_w(float(ri), inv_h, sigma) for ri in r)


def lattice_rows_moment(
    dimension: int, diameter: float, h: float, rows, height: float, power: int
) -> float:
    """sum_j g_j dy_j^power over the same points, grad W(x_0 - x_j) = g_j (x_0 - x_j): the y
    component of sum_j grad W for power 1, the yy component of sum_j grad W (x_0 - x_j)^T
    for power 2."""
    sigma, inv_h = kernel_constant(dimension, h), 1.0 / h
    offsets, r = _offsets_to_rows(dimension, diameter, h, rows, height)
    factors = [kernel_grad_factor(float(ri), inv_h, sigma) for ri in r]
    return float(np.dot(factors, offsets[:, 1] ** power))


def fluid_rows(diameter: float, h: float) -> np.ndarray:
    """The heights y = (k + 1/2) D of a fluid lattice's rows on a flat wall at y = 0, as far as
    a particle of the first row reaches and one more."""
    return (np.arange(int(np.ceil(h / diameter)) + 2) + 0.5) * diameter


def half_lattice_sum(dimension: int, diameter: float, h: float) -> float:
    """The fluid's kernel sum at a particle of its first lattice row next to a flat wall."""
    return lattice_rows_sum(dimension, diameter, h, fluid_rows(diameter, h), 0.5 * diameter)


def _axis_coords(lo: float, hi: float, spacing: float, layers: int) -> tuple[np.ndarray, int]:
    """Lattice coordinates inside [lo, hi] plus ``layers`` outside each end; count inside."""
    n = max(1, round((hi - lo) / spacing))
    step = (hi - lo) / n
    inside = lo + (np.arange(n) + 0.5) * step
    below = lo - (np.arange(layers)[::-1] + 0.5) * spacing
    above = hi + (np.arange(layers) + 0.5) * spacing
    return np.concatenate([below, inside, above]), n


def container_walls(lower, upper, spacing: float, layers: int) -> np.ndarray:
    """Particles filling ``layers`` lattice layers outside every face of the box [lower, upper].

    Each axis a contributes the two slabs beyond its faces; along axes before a the slab spans
    only the box, along axes after a also the walls, so edges and corners are sampled once.
    """
    d = len(lower)
    axes = [_axis_coords(lower[a], upper[a], spacing, layers) for a in range(d)]
    parts = []
    for a in range(d):
        coords = []
        for b, (c, n) in enumerate(axes):
            if b == a:
                coords.append(np.concatenate([c[:layers], c[layers + n :]]))
            elif b < a:
                coords.append(c[layers : layers + n])
            else:
                coords.append(c)
        mesh = np.meshgrid(*coords, indexing="ij")
        parts.append(np.stack([m.ravel() for m in mesh], axis=1))
    return _as_xyz(np.concatenate(parts))


def solid_box(lower, upper, spacing: float, layers: int) -> np.ndarray:
    """Particles in the outer ``layers`` lattice layers inside the box [lower, upper] (a shell)."""
    d = len(lower)
    coords, counts = zip(
        *(_axis_coords(lower[a], upper[a], spacing, 0) for a in range(d)), strict=True
    )
    mesh = np.meshgrid(*coords, indexing="ij")
    index = np.meshgrid(*(np.arange(n) for n in counts), indexing="ij")
    shell = np.zeros(mesh[0].shape, bool)
    for a in range(d):
        shell |= (index[a] < layers) | (index[a] >= counts[a] - layers)
    return _as_xyz(np.stack([m[shell] for m in mesh], axis=1))


def inside_box(x: np.ndarray, lower, upper, margin: float = 0.0) -> np.ndarray:
    """Mask of the points (n, 3) that lie inside the box grown by ``margin``."""
    d = len(lower)
    mask = np.ones(x.shape[0], bool)
    for a in range(d):
        mask &= (x[:, a] > lower[a] - margin) & (x[:, a] < upper[a] + margin)
    return mask


def obstacle_corners(obstacles) -> np.ndarray:
    """The scene's obstacles as their corners (k, 2, 3); a 2D box spans every z."""
    corners = np.empty((len(obstacles), 2, 3))
    corners[:, 0], corners[:, 1] = -np.inf, np.inf
    for k, o in enumerate(obstacles):
        corners[k, 0, : len(o.min)] = o.min
        corners[k, 1, : len(o.max)] = o.max
    return corners


@njit(cache=True, inline="always")
def in_solids(i, x, lower, upper, obstacles, dimension):
    """1 if point i lies outside the box [lower, upper] or inside one of ``obstacles``
    (k, 2, 3: lower and upper corners), else 0."""
    solid = 0
    for a in range(dimension):
        if x[i, a] < lower[a] or x[i, a] > upper[a]:
            solid = 1
    for k in range(obstacles.shape[0]):
        inside = 1
        for a in range(dimension):
            if x[i, a] <= obstacles[k, 0, a] or x[i, a] >= obstacles[k, 1, a]:
                inside = 0
        solid = max(solid, inside)
    return solid


@two_targets(in_solids, total="int64")
@njit(cache=True)
def count_in_solids(x, lower, upper, obstacles, dimension):
    """How many points (n, 3) lie in a solid (:func:`in_solids`): fluid particles that
    crossed a wall. One thread on the CPU (kapka.sph.time_step.max_norms: why)."""
    total = 0
    for i in range(x.shape[0]):
        total += in_solids(i, x, lower, upper, obstacles, dimension)
    return total


def _as_xyz(points: np.ndarray) -> np.ndarray:
    out = np.zeros((points.shape[0], 3), np.float32)
    out[:, : points.shape[1]] = points
    return out
