"""Neighbour lists kept over several steps: Verlet lists with a skin (Verlet 1967), pruned every
step to the pairs within h (the dynamic pruning of Páll & Hess 2013, "A flexible algorithm for
calculating pair interactions on SIMD architectures", Sec. 3.3).

A full search (the sort and the cell scan of kapka.sph.grid) lists the pairs within
h (1 + skin). Until some particle has moved more than half the skin, skin h / 2, from where it
was then, every pair now within h is among those (each of the two moved at most that much), so
a step only prunes the lists to the pairs within h: a pass over about 1.1 times the true
neighbours instead of a scan of 5^3 cells. The particles keep their order between full
searches.

It pays where the particles move little per step, as under WCSPH's acoustic step; an
incompressible solver's step moves the fastest particle a good part of h, so its skin is 0 and
every step searches afresh (``Solver.neighbour_skin``).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from .grid import CELLS_PER_SUPPORT, GridGeometry, NeighbourSearch
from .periodic import nearest_image


@njit(cache=True, fastmath=True, inline="always")
def prune_of(i, x, outer, outer_count, h, mat, nbr, count):
    """The pairs of particle i's list ``outer`` within h now (across the nearest periodic
    image), into nbr[i] and count[i]."""
    h2 = h * h
    xi0, xi1, xi2 = x[i, 0], x[i, 1], x[i, 2]
    k = 0
    for m in range(outer_count[i]):
        j = outer[i, m]
        d0, d1, d2 = nearest_image(xi0 - x[j, 0], xi1 - x[j, 1], xi2 - x[j, 2], mat)
        nbr[i, k] = j  # kept if within h: branchless, as kapka.sph.grid.neighbours_of
        k += np.int32(d0 * d0 + d1 * d1 + d2 * d2 < h2)
    count[i] = k


@njit(cache=True, parallel=True, fastmath=True)
def prune(x, outer, outer_count, h, mat, nbr, count):
    """:func:`prune_of` every particle."""
    for i in prange(x.shape[0]):
        prune_of(i, x, outer, outer_count, h, mat, nbr, count)


@njit(cache=True, fastmath=True)
def largest_shift(x, x0):
    """The largest squared distance |x_i - x0_i|^2 (float64). One thread: memory bound, it
    took 0.19 ms at 100k particles on one thread as on two, and compiles in 0.16 s instead of
    0.78 s."""
    most = 0.0
    for i in range(x.shape[0]):
        d0 = np.float64(x[i, 0]) - np.float64(x0[i, 0])
        d1 = np.float64(x[i, 1]) - np.float64(x0[i, 1])
        d2 = np.float64(x[i, 2]) - np.float64(x0[i, 2])
        most = max(most, d0 * d0 + d1 * d1 + d2 * d2)
    return most


class VerletLists:
    """The fluid's neighbour lists within h, searched afresh only when the skin runs out."""

    def __init__(self, lower, upper, dimension: int, h: float, skin: float, period):
        self.h = h
        periods = np.asarray(period, float)
        if (periods > 0.0).any():  # a pair within the lists' radius has one nearest image
            skin = min(skin, max(0.0, 0.999 * periods[periods > 0.0].min() / (2.0 * h) - 1.0))
        self.skin = skin
        radius = h * (1.0 + skin)
        domain = GridGeometry.covering(lower, upper, radius / CELLS_PER_SUPPORT, dimension)
        self.search = NeighbourSearch(domain, radius, period=period)
        self.builds = 0  # full searches so far
        self._source: np.ndarray | None = None  # the positions array the lists belong to
        self._built = np.zeros((0, 3), np.float32)  # its values at the last full search
        self._outer = self._outer_count = None
        self._nbr = np.empty((0, 1), np.int32)
        self._count = np.zeros(0, np.int32)

    def current(self, x: np.ndarray) -> bool:
        """Whether the lists of the last full search still hold every pair within h of the
        particles ``x``: the same particles in the same order (the same array, moved in
        place) and none farther than half the skin from where it was then."""
        if self.skin == 0.0 or x is not self._source:
            return False
        return largest_shift(x, self._built) < (0.5 * self.skin * self.h) ** 2

    def expire(self) -> None:
        """Make the next step search afresh."""
        self._source = None

    def sort(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The full search's sort (:meth:`kapka.sph.grid.NeighbourSearch.sort`); the caller
        reorders the particles and calls :meth:`build` with the sorted positions."""
        return self.search.sort(x)

    def build(self, x: np.ndarray, cell_start: np.ndarray, mat) -> tuple[np.ndarray, np.ndarray]:
        """Search the sorted particles ``x`` afresh; returns (nbr, count) within h, valid
        until the next call of this or :meth:`prune`."""
        self.builds += 1
        outer, outer_count = self.search.neighbours(x, x, cell_start)
        if self.skin == 0.0:
            return outer, outer_count
        self._source = x
        self._built = x.copy()
        self._outer, self._outer_count = outer, outer_count
        return self.prune(x, mat)

    def prune(self, x: np.ndarray, mat) -> tuple[np.ndarray, np.ndarray]:
        """(nbr, count) within h of the particles now, from the last full search's lists."""
        n, capacity = self._outer.shape
        if self._nbr.shape != (n, capacity):
            self._nbr = np.empty((n, capacity), np.int32)
            self._count = np.empty(n, np.int32)
        prune(x, self._outer, self._outer_count, self.h, mat, self._nbr, self._count)
        return self._nbr, self._count
