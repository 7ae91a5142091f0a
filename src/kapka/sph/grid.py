"""Uniform-grid neighbour search over a bounded domain (Ihmsen et al. 2010, Sec. 3; SPH-Taichi).

Each step: the cell of every particle, a counting sort that makes the particles of a cell
contiguous (the caller reorders all particle arrays with the returned order), then a neighbour
list per particle. Cells are flattened as ``(g_x * n_y + g_y) * n_z + g_z``, so the cells along
z next to each other (along y in 2D, where n_z = 1) form one contiguous run of sorted particles.

The seed's cells have the size of the support radius h, so all neighbours of a particle lie in
the 3^d cells around its own. kapka splits each of them in two per axis (cell size h/2, reach
2 cells): a query then scans 5^3 half-cells, a volume of (2.5 h)^3 instead of (3 h)^3, and finds
the same neighbours with 42% fewer distance tests. Measured on the 100k-particle 3D dam break
(2 cores): neighbour lists in 18.6 ms plus 2.7 ms sort, against 29.5 ms plus 1.0 ms with cells
of size h. Culling further does not pay: trimming each column's run to the cells within h (a
square root per column) made the search 1.7x slower, and skipping the columns farther than h
(a seventh of them) gained 2%, within the noise (same dam break, same runs).

Positions are always stored with three components; a 2D problem has z = 0 and n_z = 1.

Along a periodic axis (kapka.sph.periodic) the grid spans exactly one period and a query's
cells wrap around; if the period is not a whole number of cells the last cell is shorter, and
the query reaches one cell further along that axis so that no neighbour across it is missed.
"""

import math
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from .targets import two_targets

OUTSIDE = -1
CELLS_PER_SUPPORT = 2  # cells per support radius along each axis


@dataclass(frozen=True)
class GridGeometry:
    """Origin (lower corner), cell size and cell counts of the bounded domain."""

    origin: np.ndarray  # (3,) float64
    cell_size: float
    dims: np.ndarray  # (3,) int64, dims[2] == 1 in 2D

    @classmethod
    def covering(cls, lower, upper, cell_size: float, dimension: int) -> "GridGeometry":
        """The smallest grid of cells of ``cell_size`` that covers the box [lower, upper].

        For neighbour search use ``cell_size = h / CELLS_PER_SUPPORT``.
        """
        lower = np.zeros(3) + np.pad(np.asarray(lower, float), (0, 3 - dimension))
        upper = np.zeros(3) + np.pad(np.asarray(upper, float), (0, 3 - dimension))
        dims = np.maximum(np.ceil((upper - lower) / cell_size).astype(np.int64), 1)
        if dimension == 2:
            dims[2] = 1
        return cls(origin=lower, cell_size=float(cell_size), dims=dims)

    def block(self, lower: np.ndarray, upper: np.ndarray) -> "GridGeometry":
        """The cells lower..upper (integer cell coordinates, inclusive) of this grid, as a
        grid of their own."""
        return GridGeometry(
            origin=self.origin + lower * self.cell_size,
            cell_size=self.cell_size,
            dims=(upper - lower + 1).astype(np.int64),
        )

    @property
    def cell_count(self) -> int:
        return int(np.prod(self.dims))

    @property
    def upper(self) -> np.ndarray:
        return self.origin + self.dims * self.cell_size


@njit(cache=True, inline="always")
def _cell_coord(value, origin, inv_cell):
    return int(math.floor((value - origin) * inv_cell))


@njit(cache=True, inline="always")
def cell_of(i, x, origin, inv_cell, dims, out):
    """Flattened cell index of particle i, or OUTSIDE for one beyond the domain."""
    gx = _cell_coord(x[i, 0], origin[0], inv_cell)
    gy = _cell_coord(x[i, 1], origin[1], inv_cell)
    gz = _cell_coord(x[i, 2], origin[2], inv_cell) if dims[2] > 1 else 0
    inside = 0 <= gx < dims[0] and 0 <= gy < dims[1] and 0 <= gz < dims[2]
    out[i] = (gx * dims[1] + gy) * dims[2] + gz if inside else OUTSIDE


@two_targets(cell_of)
@njit(cache=True)
def cell_indices(x, origin, inv_cell, dims, out):
    """:func:`cell_of` every particle. One thread on the CPU, as the gathers below: memory
    bound, two threads saved 0.04 ms at 100k particles, and compiling it for them cost a
    first run 0.5 s more (kapka.sph.time_step.max_norms)."""
    for i in range(x.shape[0]):
        cell_of(i, x, origin, inv_cell, dims, out)


@njit(cache=True)
def point_bounds(x):
    """The lowest and the highest coordinates (3,) of the points x (n, 3), NaN along an
    axis where some coordinate is NaN. One thread: NumPy's x.min(axis=0) took 3.6 ms at 100k
    points, and a parallel loop compiles a second longer than this one."""
    lower = np.full(3, np.inf)
    upper = np.full(3, -np.inf)
    for i in range(x.shape[0]):
        for a in range(3):
            value = x[i, a]
            if value < lower[a]:
                lower[a] = value
            if value > upper[a]:
                upper[a] = value
            if value != value:  # a NaN stays: no value compares below or above it
                lower[a] = upper[a] = value
    return lower, upper


@njit(cache=True)
def counting_sort(cells, start, order):
    """Fill ``order`` (one entry per cell index of ``cells``) so that it groups the particles
    by cell, in their order within a cell, and ``start`` (cell count + 1 entries): cell c
    holds order[start[c]:start[c + 1]]. Both are caller's buffers, reused step after step
    (a new 6 MB ``start`` a step cost the 30k dam break of SPlisHSPlasH's box 2 ms)."""
    cell_count = start.shape[0] - 1
    start[:] = 0
    for i in range(cells.shape[0]):
        start[cells[i]] += 1
    for c in range(1, cell_count):  # start[c]: the end of cell c
        start[c] += start[c - 1]
    for i in range(cells.shape[0] - 1, -1, -1):  # backwards: start[c] ends at its begin
        c = cells[i]
        start[c] -= 1
        order[start[c]] = i
    start[cell_count] = cells.shape[0]


@njit(cache=True, inline="always")
def neighbours_of(m, xq, queries, xs, cell_start, origin, inv_cell, dims, h, nbr, count):
    """Neighbours within h of the query point xq[i], i = queries[m], among the sorted points
    xs (:func:`build_neighbour_lists`)."""
    last = nbr.shape[1] - 1
    h2 = h * h
    reach = CELLS_PER_SUPPORT
    i = queries[m]
    px = xq[i, 0]
    py = xq[i, 1]
    pz = xq[i, 2]
    gx = _cell_coord(px, origin[0], inv_cell)
    gy = _cell_coord(py, origin[1], inv_cell)
    gz = _cell_coord(pz, origin[2], inv_cell) if dims[2] > 1 else 0
    y0 = max(gy - reach, 0)
    y1 = min(gy + reach, dims[1] - 1)
    if dims[2] == 1:  # 2D: the cells along y form the contiguous run
        cy0, cy1, run0, run1 = 0, 0, y0, y1
    else:
        cy0, cy1 = y0, y1
        run0, run1 = max(gz - reach, 0), min(gz + reach, dims[2] - 1)
    k = 0
    if run0 <= run1:  # else a query beyond the grid's cells along the run: nothing in reach
        for cx in range(max(gx - reach, 0), min(gx + reach + 1, dims[0])):
            for cy in range(cy0, cy1 + 1):
                row = (cx * dims[1] + cy) * dims[2]
                for j in range(cell_start[row + run0], cell_start[row + run1 + 1]):
                    dx = px - xs[j, 0]
                    dy = py - xs[j, 1]
                    dz = pz - xs[j, 2]
                    nbr[i, min(k, last)] = j  # kept if within h (build_neighbour_lists)
                    k += np.int32(dx * dx + dy * dy + dz * dz < h2)
    count[i] = k


@two_targets(neighbours_of, trips=lambda xq, queries, *rest: queries.shape[0])
@njit(cache=True, parallel=True)
def build_neighbour_lists(xq, queries, xs, cell_start, origin, inv_cell, dims, h, nbr, count):
    """Neighbours within h of the query points xq[i], i in ``queries``, among the sorted
    points xs.

    Writes up to nbr.shape[1] - 1 indices into nbr[i] and the true neighbour count into
    count[i]; the caller grows nbr and calls again if count.max() reaches nbr.shape[1]. A
    point of xs at the query point itself is listed too (every pair term vanishes at zero
    distance; the density sum wants it; skipping it costs 40% of the search).

    Branchless: every candidate is written to the next free slot, which advances only if it
    lies within h (the last slot takes the overflow). In a flow's disorder whether a
    candidate is in is a coin toss that a branch mispredicts: on the 100k 3D dam break at
    t = 0.2 s the branch took 38.5 ms, this 29.1 ms (2 cores; on the starting lattice, where
    the branch always guesses right, it was 1.5x slower).
    """
    for m in prange(queries.shape[0]):
        neighbours_of(m, xq, queries, xs, cell_start, origin, inv_cell, dims, h, nbr, count)


@njit(cache=True, inline="always")
def periodic_neighbours_of(
    m, xq, queries, xs, cell_start, origin, inv_cell, dims, h, period, reach, nbr, count
):  # fmt: skip
    """:func:`neighbours_of` with the cells wrapping around along the axes of ``period`` > 0,
    ``reach[a]`` cells each way along axis a, and the pairs' distances across the nearest
    image."""
    last = nbr.shape[1] - 1
    h2 = h * h
    i = queries[m]
    p0, p1, p2 = xq[i, 0], xq[i, 1], xq[i, 2]
    g0 = min(max(_cell_coord(p0, origin[0], inv_cell), 0), dims[0] - 1)
    g1 = min(max(_cell_coord(p1, origin[1], inv_cell), 0), dims[1] - 1)
    g2 = min(max(_cell_coord(p2, origin[2], inv_cell), 0), dims[2] - 1)
    r2 = reach[2] if dims[2] > 1 else 0
    k = 0
    for o0 in range(-reach[0], reach[0] + 1):
        c0 = _wrapped_cell(g0 + o0, dims[0], period[0])
        if c0 < 0:
            continue
        for o1 in range(-reach[1], reach[1] + 1):
            c1 = _wrapped_cell(g1 + o1, dims[1], period[1])
            if c1 < 0:
                continue
            for o2 in range(-r2, r2 + 1):
                c2 = _wrapped_cell(g2 + o2, dims[2], period[2])
                if c2 < 0:
                    continue
                c = (c0 * dims[1] + c1) * dims[2] + c2
                for j in range(cell_start[c], cell_start[c + 1]):
                    d0 = p0 - xs[j, 0]
                    d1 = p1 - xs[j, 1]
                    d2 = p2 - xs[j, 2]
                    if period[0] > 0.0:
                        d0 -= period[0] * round(d0 / period[0])
                    if period[1] > 0.0:
                        d1 -= period[1] * round(d1 / period[1])
                    if period[2] > 0.0:
                        d2 -= period[2] * round(d2 / period[2])
                    nbr[i, min(k, last)] = j  # kept if within h (build_neighbour_lists)
                    k += np.int32(d0 * d0 + d1 * d1 + d2 * d2 < h2)
    count[i] = k


@two_targets(periodic_neighbours_of, trips=lambda xq, queries, *rest: queries.shape[0])
@njit(cache=True, parallel=True)
def build_periodic_neighbour_lists(
    xq, queries, xs, cell_start, origin, inv_cell, dims, h, period, reach, nbr, count
):  # fmt: skip
    """:func:`periodic_neighbours_of` every query point."""
    for m in prange(queries.shape[0]):
        periodic_neighbours_of(
            m, xq, queries, xs, cell_start, origin, inv_cell, dims, h, period, reach, nbr, count
        )  # fmt: skip


@njit(cache=True, inline="always")
def _wrapped_cell(c, n, period):
    """Cell coordinate c along an axis of n cells: wrapped if the axis is periodic, else c
    itself, or -1 beyond the grid."""
    if period > 0.0:
        return c % n
    return c if 0 <= c < n else -1


@njit(cache=True, inline="always")
def gather_row(i, src, order, dst):
    """dst[i] = src[order[i]], a row of 2D arrays."""
    for c in range(src.shape[1]):
        dst[i, c] = src[order[i], c]


@two_targets(gather_row, trips=lambda src, order, dst: order.shape[0])
@njit(cache=True)
def gather_rows(src, order, dst):
    """dst[i] = src[order[i]] for 2D arrays (one thread on the CPU: :func:`cell_indices`)."""
    for i in range(order.shape[0]):
        gather_row(i, src, order, dst)


@njit(cache=True, inline="always")
def gather_value(i, src, order, dst):
    """dst[i] = src[order[i]] of 1D arrays."""
    dst[i] = src[order[i]]


@two_targets(gather_value, trips=lambda src, order, dst: order.shape[0])
@njit(cache=True)
def gather_values(src, order, dst):
    """dst[i] = src[order[i]] for 1D arrays (one thread on the CPU: :func:`cell_indices`)."""
    for i in range(order.shape[0]):
        gather_value(i, src, order, dst)


def cells_within_reach(geometry: GridGeometry, x: np.ndarray) -> np.ndarray:
    """Mask over the cells of ``geometry``: true for the cells whose queries scan a cell
    holding a point of ``x`` (within CELLS_PER_SUPPORT cells along every axis), so that a
    query point in any other cell has no neighbour among ``x``."""
    cells = np.empty(x.shape[0], np.int64)
    cell_indices(x, geometry.origin, 1.0 / geometry.cell_size, geometry.dims, cells)
    dims = geometry.dims
    occupied = np.stack(np.unravel_index(np.unique(cells[cells != OUTSIDE]), dims), axis=1)
    reach = np.arange(-CELLS_PER_SUPPORT, CELLS_PER_SUPPORT + 1)
    offsets = np.stack(np.meshgrid(reach, reach, reach if dims[2] > 1 else [0]), -1)
    mask = np.zeros(geometry.cell_count, bool)
    for offset in offsets.reshape(-1, 3):
        coords = np.clip(occupied + offset, 0, dims - 1)
        mask[np.ravel_multi_index(coords.T, dims)] = True
    return mask


def near_points(xq: np.ndarray, xs: np.ndarray, distance: float) -> np.ndarray:
    """Which points of ``xq`` (n, 3) lie closer than ``distance`` to a point of ``xs``."""
    if len(xq) == 0 or len(xs) == 0:
        return np.zeros(len(xq), bool)
    lower = np.minimum(xq.min(axis=0), xs.min(axis=0)) - distance
    upper = np.maximum(xq.max(axis=0), xs.max(axis=0)) + distance
    search = NeighbourSearch(GridGeometry.covering(lower, upper, distance / 2, 3), distance)
    inside, order, start = search.sort(np.asarray(xs, np.float32))
    near = np.ascontiguousarray(np.asarray(xs, np.float32)[inside][order])
    _, count = search.neighbours(np.asarray(xq, np.float32), near, start)
    return count > 0


def periodic_reach(domain: GridGeometry, period: np.ndarray) -> np.ndarray:
    """Cells a query scans each way along every axis (3,): one more along a periodic axis
    whose period is not a whole number of cells (the module docstring)."""
    whole = np.abs(period / domain.cell_size - np.rint(period / domain.cell_size))
    return np.where(whole < 1e-6, CELLS_PER_SUPPORT, CELLS_PER_SUPPORT + 1)


class NeighbourSearch:
    """Neighbour lists within radius h of one point set against a sorted point set.

    Points outside ``domain`` are dropped by the sort. Each sort then lays its grid over the
    block of the domain's cells that its points occupy (``geometry``), so the counting sort
    walks those cells rather than the whole domain: in SPlisHSPlasH's 4 x 3 x 1.5 m box at
    1M particles the block starts at 1.1M cells instead of 19.9M, which saved 159 MB and
    39 ms a step (2 cores)."""

    def __init__(self, domain: GridGeometry, h: float, capacity: int = 64, period=None):
        self.domain = domain
        self.period = np.zeros(3) if period is None else np.asarray(period, float)
        self.reach = periodic_reach(domain, self.period)
        self.geometry = domain  # the grid of the last sort
        self.h = h
        self.capacity = capacity
        self._inv_cell = 1.0 / domain.cell_size
        self._nbr = np.empty((0, capacity), np.int32)
        self._start = np.empty(0, np.int64)

    def sort(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Cell of each point; returns (inside mask, order of the inside points, cell_start).

        ``cell_start`` is a buffer of this search, valid until its next sort."""
        if x.shape[0] > 0 and not self.period.any():  # a periodic grid stays whole
            self.geometry = self._block_around(x)
        g = self.geometry
        cells = np.empty(x.shape[0], np.int64)
        cell_indices(x, g.origin, self._inv_cell, g.dims, cells)
        inside = cells != OUTSIDE
        if not inside.all():
            cells = cells[inside]
        needed = self.geometry.cell_count + 1
        if self._start.shape[0] < needed:
            self._start = np.empty(int(needed * 1.25), np.int64)
        start = self._start[:needed]
        order = np.empty(cells.shape[0], np.int64)
        counting_sort(cells, start, order)
        return inside, order, start

    def _block_around(self, x: np.ndarray) -> GridGeometry:
        """The block of the domain's cells from the lowest to the highest point of x, one
        cell wider on every side (so that no rounding of the block's origin puts an extreme
        point outside it) and clipped to the domain (so that a point outside the domain is
        outside the block too); the whole domain along an axis where a coordinate is not
        finite. From the positions rather than from the cells: two parallel loops over the
        cells (their bounds, then the indices in the block) cost 2.4 s of a first run's
        compilation and 1.4 ms a sort at 100k particles."""
        d = self.domain
        low, high = point_bounds(x)
        lowest = (low - d.origin) * self._inv_cell - 1.0
        highest = (high - d.origin) * self._inv_cell + 1.0
        top = d.dims - 1
        lower = np.where(np.isfinite(lowest), np.clip(np.floor(lowest), 0, top), 0)
        upper = np.where(np.isfinite(highest), np.clip(np.floor(highest), 0, top), top)
        return d.block(lower.astype(np.int64), upper.astype(np.int64))

    def neighbours(
        self, xq: np.ndarray, xs: np.ndarray, cell_start: np.ndarray, queries=None
    ) -> tuple[np.ndarray, np.ndarray]:
        """(nbr, count): indices into xs of the points within h of every point of xq, or of
        the points ``queries`` (indices into xq) only, the others getting count 0.

        The index buffer is reused between calls: nbr is valid until the next call.
        """
        g = self.geometry
        n = xq.shape[0]
        if queries is None:
            queries = np.arange(n)
            count = np.empty(n, np.int32)
        else:
            count = np.zeros(n, np.int32)
        while True:
            if self._nbr.shape[0] < n or self._nbr.shape[1] != self.capacity:
                self._nbr = np.empty((n, self.capacity), np.int32)
            nbr = self._nbr[:n]
            grid = (xq, queries, xs, cell_start, g.origin, self._inv_cell, g.dims, self.h)
            if self.period.any():
                build_periodic_neighbour_lists(*grid, self.period, self.reach, nbr, count)
            else:
                build_neighbour_lists(*grid, nbr, count)
            most = int(count.max()) if count.size else 0
            if most < self.capacity:  # the last slot is the overflow's (neighbours_of)
                return nbr, count
            self.capacity = int(most * 1.25) + 1
