"""Density by summation: rho_i = sum_j m_j W_ij + rho0 sum_b V_b W_ib (Koschier et al. 2019,
Eq. 6, with the boundary's share of Akinci et al. 2012, Eq. 6, computed by the boundary)."""

import math

from numba import njit

from .kernels import kernel_w
from .periodic import nearest_image


@njit(cache=True, fastmath=True, inline="always")
def density_at(i, x, nbr, count, wall_sum, wall_count, mat):
    """rho_i (float64); the neighbour list includes i itself, ``wall_sum`` is the boundary's
    sum_b V_b W_ib, written for the particles with ``wall_count`` > 0 only."""
    inv_h = 1.0 / mat.h
    xi0, xi1, xi2 = x[i, 0], x[i, 1], x[i, 2]
    fluid = 0.0
    for k in range(count[i]):
        j = nbr[i, k]
        d0, d1, d2 = nearest_image(xi0 - x[j, 0], xi1 - x[j, 1], xi2 - x[j, 2], mat)
        fluid += kernel_w(math.sqrt(d0 * d0 + d1 * d1 + d2 * d2), inv_h, mat.sigma)
    if wall_count[i] == 0:
        return mat.mass * fluid
    return mat.mass * fluid + mat.rest_density * wall_sum[i]
