"""Periodic axes: the fluid leaving one face of the container comes back through the opposite
one, as in an endless channel (Morris, Fox & Zhu 1997, Sec. 4: Poiseuille and Couette flow).

A pair's separation takes the nearest image across a periodic axis (the minimum-image
convention), so every pair loop sees the same neighbourhood it would in the endless fluid;
the neighbour search wraps its cells the same way (kapka.sph.grid) and the simulation puts
the particles back into the box after each step (:func:`wrap_positions`). The period of an
axis is the container's length along it, 0 for an axis that is not periodic; a period must
exceed twice the support radius so that a pair has one nearest image only.
"""

import numpy as np
from numba import njit, prange

from .targets import on_device, two_targets


@njit(cache=True, fastmath=True, inline="always")
def nearest_image(d0, d1, d2, mat):
    """The separation (d0, d1, d2) = x_i - x_j across the nearest periodic image: each
    component minus its period times round(d / period); unchanged where the period is 0."""
    if not mat.periodic:
        return d0, d1, d2
    return (
        d0 - mat.period_x * round(d0 * mat.inverse_period_x),
        d1 - mat.period_y * round(d1 * mat.inverse_period_y),
        d2 - mat.period_z * round(d2 * mat.inverse_period_z),
    )


def periods(container, axes, dimension: int) -> np.ndarray:
    """The period of each axis (3,): the container's length along the ``axes`` named
    ("x", "y", "z"), 0 along the others."""
    out = np.zeros(3)
    for axis in axes:
        a = "xyz".index(axis)
        if a < dimension:
            out[a] = container.max[a] - container.min[a]
    return out


def inverse(period: np.ndarray) -> np.ndarray:
    """1 / period where periodic, 0 elsewhere (so that :func:`nearest_image` is branchless)."""
    return np.divide(1.0, period, out=np.zeros(3), where=period > 0)


@njit(cache=True, inline="always")
def wrap_of(i, x, lower, period):
    """:func:`wrap_positions` of particle i, as NumPy computes it there: in float64, then
    rounded to x's float32."""
    for a in range(3):
        if period[a] > 0.0:
            top = lower[a] + period[a]
            if x[i, a] < lower[a] or x[i, a] >= top:
                back = np.float32(lower[a] + (x[i, a] - lower[a]) % period[a])
                x[i, a] = back if back < top else np.float32(lower[a])


@two_targets(wrap_of)
@njit(cache=True, parallel=True)
def _wrap_all(x, lower, period):
    for i in prange(x.shape[0]):
        wrap_of(i, x, lower, period)


def wrap_positions(x, lower, period) -> None:
    """Put the particles that left the box through a periodic face back through the opposite
    one (in place; NumPy on the host, :func:`wrap_of` on the device)."""
    if on_device(x):
        _wrap_all(x, lower, period)
        return
    for a in np.flatnonzero(period > 0):
        column = x[:, a]
        outside = (column < lower[a]) | (column >= lower[a] + period[a])
        if outside.any():
            back = (lower[a] + np.mod(column[outside] - lower[a], period[a])).astype(x.dtype)
            back[back >= lower[a] + period[a]] = lower[a]  # round-off onto the upper face
            column[outside] = back
