"""The neighbour search of kapka.sph.grid on an NVIDIA GPU (numba-cuda).

The same grid, cells and neighbour lists as the CPU's (the cell index and the list of one
particle are the CPU's own bodies, kapka.sph.targets); only the counting sort differs, since
its serial prefix sum does not run on a GPU (Green 2010, "Particle simulation using CUDA";
Hoetzlein 2014, "Fast fixed-radius nearest neighbors"):

1. every particle adds one to its cell's count (an atomic add; particles outside the domain
   count in one extra cell past the last);
2. an exclusive prefix sum of the counts gives each cell's first slot (Blelloch 1990: a scan
   of each block in shared memory, the blocks' totals scanned the same way, then added);
3. every particle takes the next slot of its cell (an atomic add again), and each cell puts
   its few particles back in index order, so that the sort is stable as the CPU's is and a
   GPU run lists the same neighbours in the same order as a CPU run.

The grid spans the whole domain (the CPU lays a smaller block over the occupied cells to
save memory; a GPU has it): in SPlisHSPlasH's 4 x 3 x 1.5 m box at 1M particles 19.9M cells,
160 MB of cell starts.
"""

from __future__ import annotations

import functools

import numpy as np
from numba import cuda as numba_cuda

from .grid import (
    OUTSIDE,
    build_neighbour_lists,
    build_periodic_neighbour_lists,
    cell_indices,
    periodic_reach,
)
from .targets import THREADS, blocks, cuda


@numba_cuda.jit
def count_cells(cells, last, counts):
    for i in range(numba_cuda.grid(1), cells.shape[0], numba_cuda.gridsize(1)):
        c = cells[i]
        numba_cuda.atomic.add(counts, c if c != OUTSIDE else last, 1)


ITEMS = 8  # consecutive values each thread of the scan adds up on its own


@numba_cuda.jit
def block_scan(values, totals):
    """Exclusive scan of each block of THREADS * ITEMS values, in place; each block's total.
    A thread scans its ITEMS values serially, the block scans its threads' sums in shared
    memory (Hillis & Steele 1986), and each thread adds what lies before it."""
    shared = numba_cuda.shared.array(THREADS, np.int64)
    t = numba_cuda.threadIdx.x
    first = (numba_cuda.blockIdx.x * THREADS + t) * ITEMS
    own = 0
    for k in range(first, min(first + ITEMS, values.shape[0])):
        own += values[k]
    shared[t] = own
    numba_cuda.syncthreads()
    step = 1
    while step < THREADS:
        add = shared[t - step] if t >= step else 0
        numba_cuda.syncthreads()
        shared[t] += add
        numba_cuda.syncthreads()
        step *= 2
    before = shared[t] - own
    for k in range(first, min(first + ITEMS, values.shape[0])):
        value = values[k]
        values[k] = before
        before += value
    if t == THREADS - 1:
        totals[numba_cuda.blockIdx.x] = shared[t]


@numba_cuda.jit
def add_offsets(values, offsets):
    for i in range(numba_cuda.grid(1), values.shape[0], numba_cuda.gridsize(1)):
        values[i] += offsets[i // (THREADS * ITEMS)]


@numba_cuda.jit
def scatter(cells, last, start, fill, order):
    for i in range(numba_cuda.grid(1), cells.shape[0], numba_cuda.gridsize(1)):
        c = cells[i]
        c = c if c != OUTSIDE else last
        order[start[c] + numba_cuda.atomic.add(fill, c, 1)] = i


@numba_cuda.jit
def order_cells(start, order):
    """Insertion sort of each cell's few particles by index."""
    for c in range(numba_cuda.grid(1), start.shape[0] - 1, numba_cuda.gridsize(1)):
        for k in range(start[c] + 1, start[c + 1]):
            value = order[k]
            j = k - 1
            while j >= start[c] and order[j] > value:
                order[j + 1] = order[j]
                j -= 1
            order[j + 1] = value


@numba_cuda.jit
def zero(values):
    for i in range(numba_cuda.grid(1), values.shape[0], numba_cuda.gridsize(1)):
        values[i] = 0


def largest(values) -> int:
    """The largest entry of a non-empty device array."""
    return int(_max_reduce()(values))


@functools.cache
def _max_reduce():
    return cuda().reduce(lambda a, b: max(a, b))


def exclusive_scan(values) -> None:
    """values[k] = sum of values[:k] (int64 device array), in place."""
    per_block = THREADS * ITEMS  # the scan's blocks each take their own values: no stride
    count = max((values.shape[0] + per_block - 1) // per_block, 1)
    totals = cuda().device_array(count, np.int64)
    block_scan[totals.shape[0], THREADS](values, totals)
    if totals.shape[0] > 1:
        exclusive_scan(totals)
        add_offsets[blocks(values.shape[0]), THREADS](values, totals)


@numba_cuda.jit
def _flags(values, flags):
    for i in range(numba_cuda.grid(1), values.shape[0], numba_cuda.gridsize(1)):
        flags[i] = 1 if values[i] != 0 else 0


@numba_cuda.jit
def _compact(values, slots, out):
    for i in range(numba_cuda.grid(1), values.shape[0], numba_cuda.gridsize(1)):
        if values[i] != 0:
            out[slots[i]] = i


def flatnonzero(values):
    """np.flatnonzero of a device array, in order (a scan of the non-zero flags)."""
    cu = cuda()
    n = values.shape[0]
    if n == 0:
        return cu.device_array(0, np.int64)
    slots = cu.device_array(n, np.int64)
    _flags[blocks(n), THREADS](values, slots)
    exclusive_scan(slots)
    total = int(slots[n - 1 : n].copy_to_host()[0])
    total += int(values[n - 1 : n].copy_to_host()[0] != 0)
    out = cu.device_array(total, np.int64)
    _compact[blocks(n), THREADS](values, slots, out)
    return out


class GpuNeighbourSearch:
    """:class:`kapka.sph.grid.NeighbourSearch` of a fluid against itself, on the GPU: the
    arrays in and out are device arrays."""

    def __init__(self, domain, h: float, capacity: int = 64, period=None):
        cu = cuda()
        self.geometry = domain
        period = np.zeros(3) if period is None else np.asarray(period, float)
        self._period = cu.to_device(period) if period.any() else None
        self._reach = cu.to_device(periodic_reach(domain, period))
        self.h = h
        self.capacity = capacity
        cells = domain.cell_count
        self.origin = cu.to_device(np.asarray(domain.origin, np.float64))
        self.dims = cu.to_device(np.asarray(domain.dims, np.int64))
        self.inv_cell = 1.0 / domain.cell_size
        self._counts = cu.device_array(cells + 2, np.int64)  # the cells, OUTSIDE's, the end
        self._fill = cu.device_array(cells + 1, np.int64)
        self._nbr = None

    def sort(self, x) -> tuple[int, object, object]:
        """(how many points lie inside the domain, the order that sorts them by cell with the
        outside ones last, the cells' first slots: cell c holds order[start[c]:start[c+1]])."""
        cu = cuda()
        n = x.shape[0]
        cells = cu.device_array(n, np.int64)
        cell_indices(x, self.origin, self.inv_cell, self.dims, cells)
        last = self.geometry.cell_count
        zero[blocks(last + 2), THREADS](self._counts)
        zero[blocks(last + 1), THREADS](self._fill)
        count_cells[blocks(n), THREADS](cells, last, self._counts)
        exclusive_scan(self._counts)
        order = cu.device_array(n, np.int64)
        scatter[blocks(n), THREADS](cells, last, self._counts, self._fill, order)
        order_cells[blocks(last + 1), THREADS](self._counts, order)
        inside = int(self._counts[last : last + 1].copy_to_host()[0])
        return inside, order, self._counts[: last + 1]

    def neighbours(self, x, cell_start, queries, points=None) -> tuple[object, object]:
        """(nbr, count) of the points ``queries`` of x (indices) among the sorted points
        x, or among ``points`` sorted into the same grid (the boundary's; then every other
        point of x gets count 0), grown until every list fits, as on the CPU; valid until
        the next call."""
        cu = cuda()
        n = x.shape[0]
        count = cu.device_array(n, np.int32)
        if points is not None:
            zero[blocks(n), THREADS](count)
        while True:
            if self._nbr is None or self._nbr.shape[0] < n or self._nbr.shape[1] != self.capacity:
                self._nbr = cu.device_array((max(n, 1), self.capacity), np.int32)
            nbr = self._nbr[:n]
            among = x if points is None else points
            grid = (x, queries, among, cell_start, self.origin, self.inv_cell, self.dims, self.h)
            if self._period is None:
                build_neighbour_lists(*grid, nbr, count)
            else:
                build_periodic_neighbour_lists(*grid, self._period, self._reach, nbr, count)
            most = largest(count) if n else 0
            if most <= self.capacity:
                return nbr, count
            self.capacity = int(most * 1.25) + 1
