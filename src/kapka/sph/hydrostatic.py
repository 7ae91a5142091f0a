"""The hydrostatic pressure of fluid at rest: where the incompressible solvers' pressure starts.

Their Jacobi iterations spread pressure by about one neighbourhood per iteration, so a fluid
released at rest on a floor, its pressure zero, needs about as many iterations as its column
is particles deep before the pressure carries its weight; until then it falls into the floor
and is thrown back up (a 2D column at a/100 rose by 12% of its height, and the first DFSPH
steps of a 1M-particle column ran into their 100-iteration cap at 10 s a step). Started from
p = rho0 |g| (H - y), the solvers only correct it.

A column of particles (one diameter wide, along gravity) counts as resting when its particles
are at rest and its lowest particle is within one diameter of a solid below it (outside the
container or inside an obstacle). Only its bottom segment, up to the first gap wider than
1.5 diameters, carries the pressure, measured from the segment's top particle plus half a
diameter (the free surface of a lattice); a falling block, or one above a gap, starts at zero.
The depth is capped by the distance to the nearest free-surface particle (plus half a
diameter), so that next to a free side face, as at a dam break's column, the pressure falls
to zero sideways too instead of pushing that face out with the full head; the solvers then
find the actual pressure from there. On Martin & Moyce's column (kapka validate's dam break)
this took DFSPH's largest front error from 4.0% / 6.6% (a/50, a/100) to 2.9% / 3.3% (4.3% /
4.2% with DFSPH's later rule of carrying no pressure at the free surface).
"""

import numpy as np
from numba import njit

from .boundary.sampling import inside_box

GAP = 1.5  # diameters between two particles of a column that end its resting segment
SURFACE = 0.99  # a particle this short of the rest density or more is at the free surface


@njit(cache=True)
def _column_depths(column, height, resting, supported_column, diameter, depth):
    """depth[i] of every particle (in ``column`` order, then by ``height`` ascending) below
    its segment's top, for the bottom segment of a supported column; -1 elsewhere."""
    n = column.shape[0]
    depth[:] = -1.0
    start = 0
    while start < n:
        end = start
        while end + 1 < n and column[end + 1] == column[start]:
            end += 1
        if supported_column[start]:
            top = start
            while top < end and height[top + 1] - height[top] <= GAP * diameter:
                top += 1
            still = True
            for k in range(start, top + 1):
                still = still and resting[k]
            if still:
                surface = height[top] + 0.5 * diameter
                for k in range(start, top + 1):
                    depth[k] = surface - height[k]
        start = end + 1


@njit(cache=True)
def surface_distance(x, nbr, count, surface, out):
    """Distance from every particle to the nearest ``surface`` particle along paths through
    the neighbour graph (within a few percent of the straight distance on a lattice), by
    relaxing out_i = min_j (out_j + |x_i - x_j|) in alternating forward and backward sweeps
    (a chamfer distance transform) until nothing changes; inf where no path reaches the
    surface."""
    n = x.shape[0]
    for i in range(n):
        out[i] = 0.0 if surface[i] else np.inf
    changed = True
    sweep = 0
    while changed:
        changed = False
        sweep += 1
        for m in range(n):
            i = m if sweep % 2 == 1 else n - 1 - m
            best = out[i]
            for k in range(count[i]):
                j = nbr[i, k]
                d0, d1, d2 = x[i, 0] - x[j, 0], x[i, 1] - x[j, 1], x[i, 2] - x[j, 2]
                via = out[j] + np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
                if via < best:
                    best = via
            if best < out[i]:
                out[i] = best
                changed = True


def _perpendicular_basis(down: np.ndarray, dimension: int) -> np.ndarray:
    """Unit vectors spanning the plane (3D) or line (2D) perpendicular to ``down``."""
    if dimension == 2:
        return np.array([[-down[1], down[0], 0.0]])
    helper = np.eye(3)[int(np.argmin(np.abs(down)))]
    e1 = np.cross(down, helper)
    e1 /= np.linalg.norm(e1)
    return np.array([e1, np.cross(down, e1)])


def solid_at(scene, points: np.ndarray) -> np.ndarray:
    """True for the points outside the container or inside an obstacle (the scene's solids)."""
    c = scene.container
    solid = ~inside_box(points, c.min, c.max)
    for obstacle in scene.boxes:
        solid |= inside_box(points, obstacle.min, obstacle.max)
    return solid


def hydrostatic_pressure(
    scene, x, v, rho, nbr, count, gravity, diameter: float, rest_density: float
):  # fmt: skip
    """p_i = rho0 |g| (H - h_i) of the resting columns (see the module), zero elsewhere and
    at the free surface (rho below SURFACE rho0); the depth H - h_i is at most the distance
    to the nearest free surface plus half a diameter, so that the pressure falls to zero
    towards a free side face as well as towards the top."""
    n = x.shape[0]
    g = np.asarray(gravity, float)
    size = float(np.linalg.norm(g))
    pressure = np.zeros(n, np.float32)
    if n == 0 or size == 0.0:
        return pressure
    down = g / size
    xs = x.astype(float)
    height = -xs @ down
    cells = np.floor(xs @ _perpendicular_basis(down, scene.dimension).T / diameter)
    _, column = np.unique(cells, axis=0, return_inverse=True)
    column = column.ravel()
    order = np.lexsort((height, column))
    column, height = column[order], height[order]
    first = np.ones(n, bool)
    first[1:] = column[1:] != column[:-1]
    lowest = order[first]  # the bottom particle of every column, in column order
    below = x[lowest].astype(float) + diameter * down
    supported = np.repeat(solid_at(scene, below), np.diff(np.append(np.flatnonzero(first), n)))
    resting = ~np.any(v[order] != 0.0, axis=1)
    in_columns = np.empty(n)
    _column_depths(column, height, resting, supported, diameter, in_columns)
    depth = np.empty(n)
    depth[order] = in_columns
    surface = rho < SURFACE * rest_density
    distance = np.empty(n)
    surface_distance(x, nbr, count, surface, distance)
    depth = np.minimum(depth, distance + 0.5 * diameter)  # -1 (no pressure) stays -1
    pressure[:] = np.where(depth >= 0.0, rest_density * size * depth, 0.0)
    pressure[surface] = 0.0
    return pressure
