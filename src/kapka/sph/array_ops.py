"""The elementwise array updates of the solvers' steps, as two-target loops
(kapka.sph.targets), so that a step's glue between its kernels runs where its arrays are.

On the host each is the NumPy expression it names: the CPU's results stay what they were bit
for bit (the DFSPH column at rest of tests/test_dfsph.py is sensitive to round-off: computing
one of its velocity updates in float32 instead of float64 moved its worst layer from 1.9% to
5.0% of rho0 g H, an issue of the solver's convergence, not of these updates). On the device
each is a two-target loop in float64, cast to the array's type."""

import numpy as np
from numba import njit, prange

from .targets import on_device, two_targets


@njit(cache=True, fastmath=True, inline="always")
def add_scaled_row(i, y, x, s):
    for c in range(3):
        y[i, c] += s * x[i, c]


@two_targets(add_scaled_row)
@njit(cache=True, parallel=True, fastmath=True)
def _add_scaled(y, x, s):
    for i in prange(y.shape[0]):
        add_scaled_row(i, y, x, s)


def add_scaled(y, x, s) -> None:
    """y += s x for (n, 3) arrays."""
    if on_device(y):
        _add_scaled(y, x, s)
    else:
        y += s * x


@njit(cache=True, fastmath=True, inline="always")
def add_scaled_value(i, y, x, s):
    y[i] += s * x[i]


@two_targets(add_scaled_value)
@njit(cache=True, parallel=True, fastmath=True)
def _add_scaled_values(y, x, s):
    for i in prange(y.shape[0]):
        add_scaled_value(i, y, x, s)


def add_scaled_values(y, x, s) -> None:
    """y += s x for 1D arrays."""
    if on_device(y):
        _add_scaled_values(y, x, s)
    else:
        y += s * x


@njit(cache=True, fastmath=True, inline="always")
def scale_value(i, y, s):
    y[i] *= s


@two_targets(scale_value)
@njit(cache=True, parallel=True, fastmath=True)
def _scale(y, s):
    for i in prange(y.shape[0]):
        scale_value(i, y, s)


def scale(y, s) -> None:
    """y *= s for a 1D array."""
    if on_device(y):
        _scale(y, s)
    else:
        y *= s


@njit(cache=True, fastmath=True, inline="always")
def scaled_value(i, out, a, s):
    out[i] = s * a[i]


@two_targets(scaled_value)
@njit(cache=True, parallel=True, fastmath=True)
def _scaled(out, a, s):
    for i in prange(out.shape[0]):
        scaled_value(i, out, a, s)


def scaled(out, a, s) -> None:
    """out = s a for 1D arrays."""
    if on_device(out):
        _scaled(out, a, s)
    else:
        out[:] = a * s


@njit(cache=True, fastmath=True, inline="always")
def scaled_sum_value(i, out, a, b, s):
    out[i] = s * (a[i] + b[i])


@two_targets(scaled_sum_value)
@njit(cache=True, parallel=True, fastmath=True)
def _scaled_sum(out, a, b, s):
    for i in prange(out.shape[0]):
        scaled_sum_value(i, out, a, b, s)


def scaled_sum(out, a, b, s) -> None:
    """out = s (a + b) for 1D arrays."""
    if on_device(out):
        _scaled_sum(out, a, b, s)
    else:
        out[:] = s * (a + b)


@njit(cache=True, fastmath=True, inline="always")
def affine_value(i, out, a, b, s, c):
    out[i] = a[i] + c + s * b[i]


@two_targets(affine_value)
@njit(cache=True, parallel=True, fastmath=True)
def _affine_sum(out, a, b, s, c):
    for i in prange(out.shape[0]):
        affine_value(i, out, a, b, s, c)


def affine_sum(out, a, b, s, c) -> None:
    """out = a + c + s b for 1D arrays."""
    if on_device(out):
        _affine_sum(out, a, b, s, c)
    else:
        out[:] = a + c + s * b


@njit(cache=True, fastmath=True, inline="always")
def zero_row(i, y):
    for c in range(y.shape[1]):
        y[i, c] = 0.0


@two_targets(zero_row)
@njit(cache=True, parallel=True, fastmath=True)
def _zero_rows(y):
    for i in prange(y.shape[0]):
        zero_row(i, y)


def zero_rows(y) -> None:
    """y[:] = 0 for a 2D array."""
    if on_device(y):
        _zero_rows(y)
    else:
        y[:] = 0.0


@njit(cache=True, fastmath=True, inline="always")
def zero_value(i, y):
    y[i] = 0.0


@two_targets(zero_value)
@njit(cache=True, parallel=True, fastmath=True)
def _zero_values(y):
    for i in prange(y.shape[0]):
        zero_value(i, y)


def zero_values(y) -> None:
    """y[:] = 0 for a 1D array."""
    if on_device(y):
        _zero_values(y)
    else:
        y[:] = 0.0


@njit(cache=True, fastmath=True, inline="always")
def zero_below(i, y, reference, bound):
    if reference[i] < bound:
        y[i] = 0.0


@two_targets(zero_below)
@njit(cache=True, parallel=True, fastmath=True)
def _zero_where_below(y, reference, bound):
    for i in prange(y.shape[0]):
        zero_below(i, y, reference, bound)


def zero_where_below(y, reference, bound) -> None:
    """y[reference < bound] = 0."""
    if on_device(y):
        _zero_where_below(y, reference, bound)
    else:
        y[reference < bound] = 0.0


@njit(cache=True, fastmath=True, inline="always")
def positive_part(i, y):
    return max(y[i], 0.0)


@two_targets(positive_part, total="float64")
@njit(cache=True, parallel=True, fastmath=True)
def _positive_sum(y):
    total = 0.0
    for i in prange(y.shape[0]):
        total += positive_part(i, y)
    return total


def positive_mean(y) -> float:
    """The mean of max(y, 0) over a non-empty 1D array."""
    if on_device(y):
        return _positive_sum(y) / y.shape[0]
    return float(np.maximum(y, 0.0).mean())


def nonnegative_mean(y) -> float:
    """The mean of a non-empty 1D array of entries >= 0 (positive_mean without the host's
    clipped copy: 25 us instead of 76 us at 100k entries)."""
    if on_device(y):
        return _positive_sum(y) / y.shape[0]
    return float(y.mean())


def any_positive(y) -> bool:
    """Whether an array of entries >= 0 has one above zero."""
    if on_device(y):
        return _positive_sum(y) > 0.0
    return bool(y.any())
