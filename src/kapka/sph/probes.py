"""Measuring probes: SPH-interpolated pressure at a point, free-surface height on a line.

pressure: the Shepard-normalised interpolation with the hydrostatic difference between the
probe and each particle, p(x) = sum_j V_j (p_j + rho_j g . (x - x_j)) W(x - x_j) / sum_j V_j W
(Adami, Hu & Adams 2012, Eq. 27, their wall pressure for walls at rest). At a wall only the
fluid side of the kernel holds particles: the normalisation makes a probe placed on the wall
surface read the pressure of the fluid against it (the *wall point rule*, as DualSPHysics'
gauges), and the hydrostatic term adds the head between the probe and the fluid's particles,
which sit half a spacing and more above the floor (without it a floor probe under a resting
column read 2% short of rho0 g H at 40 layers). With no fluid within h the probe reads 0
(gauge pressure of air).

height: the fluid's colour c(x) = sum_j V_j W(x - x_j) (1 inside, 0 outside) sampled upwards
along a vertical line every quarter particle spacing; the surface is the highest point where c
crosses 1/2, linearly interpolated. A dry line reads the bottom of the line.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from .kernels import kernel_w
from .periodic import nearest_image


@njit(cache=True, parallel=True, fastmath=True)
def kernel_sums(xq, xs, values, rho, nbr, count, mat, weight, weighted, head):
    """weight_i = sum_j V W(xq_i - xs_j), weighted_i = sum_j V values_j W(...) and
    head_i = sum_j V rho_j g . (xq_i - xs_j) W(...), g the gravity of ``mat``."""
    volume, inv_h = mat.mass / mat.rest_density, 1.0 / mat.h
    for i in prange(xq.shape[0]):
        w_sum = 0.0
        v_sum = 0.0
        h_sum = 0.0
        for k in range(count[i]):
            j = nbr[i, k]
            d0, d1, d2 = nearest_image(
                xq[i, 0] - xs[j, 0], xq[i, 1] - xs[j, 1], xq[i, 2] - xs[j, 2], mat
            )
            w = volume * kernel_w(np.sqrt(d0 * d0 + d1 * d1 + d2 * d2), inv_h, mat.sigma)
            w_sum += w
            v_sum += w * values[j]
            h_sum += w * rho[j] * (mat.gravity_x * d0 + mat.gravity_y * d1 + mat.gravity_z * d2)
        weight[i] = w_sum
        weighted[i] = v_sum
        head[i] = h_sum


def height_samples(at, lower: float, upper: float, step: float) -> np.ndarray:
    """Points (n, 3) on the vertical line through ``at`` from y = lower to y = upper."""
    ys = np.arange(lower, upper + 0.5 * step, step)
    points = np.zeros((len(ys), 3), np.float32)
    points[:, 0] = at[0]
    if len(at) == 3:
        points[:, 2] = at[2]
    points[:, 1] = ys
    return points


def surface_height(ys: np.ndarray, colour: np.ndarray) -> float:
    """Highest y where the colour crosses 1/2 (downwards going up), or ys[0] if dry."""
    inside = colour >= 0.5
    if not inside.any():
        return float(ys[0])
    top = int(np.nonzero(inside)[0].max())
    if top == len(ys) - 1:
        return float(ys[-1])
    c0, c1 = colour[top], colour[top + 1]
    return float(ys[top] + (c0 - 0.5) / (c0 - c1) * (ys[top + 1] - ys[top]))
