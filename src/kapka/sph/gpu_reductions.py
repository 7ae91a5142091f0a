"""The reductions of a step on the GPU: the largest speed and acceleration (for the time step
and the blow-up check, kapka.sph.time_step.max_norms), the fluid's compression (for the
density check, kapka.simulation.Simulation.compression) and, along periodic axes, the sum of
the velocities (gravity's work, Simulation.velocity_sum)."""

from __future__ import annotations

import functools
import math

import numpy as np
from numba import cuda as numba_cuda

from .targets import THREADS, blocks, cuda


@numba_cuda.jit
def _squares(v, a, v2, a2, bad):
    for i in range(numba_cuda.grid(1), v.shape[0], numba_cuda.gridsize(1)):
        s = v[i, 0] * v[i, 0] + v[i, 1] * v[i, 1] + v[i, 2] * v[i, 2]
        t = a[i, 0] * a[i, 0] + a[i, 1] * a[i, 1] + a[i, 2] * a[i, 2]
        v2[i] = s
        a2[i] = t
        if not (math.isfinite(s) and math.isfinite(t)):
            bad[0] = 1


@numba_cuda.jit
def _column(v, c, out):
    for i in range(numba_cuda.grid(1), v.shape[0], numba_cuda.gridsize(1)):
        out[i] = v[i, c]


@numba_cuda.jit
def _excess(rho, rest_density, out):
    for i in range(numba_cuda.grid(1), rho.shape[0], numba_cuda.gridsize(1)):
        out[i] = max(rho[i] - rest_density, 0.0)


@functools.cache
def _reducers():
    cu = cuda()
    return cu.reduce(lambda a, b: max(a, b)), cu.reduce(lambda a, b: a + b)


def max_norms(v, a) -> tuple[float, float]:
    """Largest |v| and |a| (device arrays (n, 3)); NaN if any component is not finite."""
    cu = cuda()
    n = v.shape[0]
    if n == 0:
        return 0.0, 0.0
    largest, _ = _reducers()
    v2, a2 = cu.device_array(n, np.float64), cu.device_array(n, np.float64)
    bad = cu.to_device(np.zeros(1, np.int32))
    _squares[blocks(n), THREADS](v, a, v2, a2, bad)
    if bad.copy_to_host()[0]:
        return math.nan, math.nan
    return math.sqrt(largest(v2)), math.sqrt(largest(a2))


def compression(rho, rest_density: float) -> tuple[float, float]:
    """Mean and largest (rho_i - rho0)+ of a device array of densities."""
    cu = cuda()
    n = rho.shape[0]
    if n == 0:
        return 0.0, 0.0
    largest, total = _reducers()
    excess = cu.device_array(n, np.float64)
    _excess[blocks(n), THREADS](rho, rest_density, excess)
    return float(total(excess)) / n, float(largest(excess))


def column_sums(v) -> np.ndarray:
    """sum_i v_i of a device array (n, 3), in float64 (3,)."""
    cu = cuda()
    n = v.shape[0]
    sums = np.zeros(3)
    if n == 0:
        return sums
    _, total = _reducers()
    column = cu.device_array(n, np.float64)
    for c in range(3):
        _column[blocks(n), THREADS](v, c, column)
        sums[c] = total(column)
    return sums
