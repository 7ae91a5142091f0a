"""The accelerations every solver shares, in one pass over the fluid neighbours.

a_i = -sum_j m_j (p_i / rho_i^2 + p_j / rho_j^2) grad W_ij   (symmetric pressure gradient,
                                                           Koschier et al. 2019, Eq. 31)
      + nu lap v_i                                   (Morris et al. 1997, kapka.sph.viscosity)
      - sum_j m_j Pi_ij grad W_ij                           (WCSPH: Monaghan 1992,
                                                           kapka.sph.artificial_viscosity)
      + g + the boundary's pressure push and friction    (computed before, ``wall``)
      + the surface tension          (computed before, ``tension``; kapka.sph.surface_tension).

The pass reads a neighbour's state from one row of :func:`pair_rows`, (x, p / rho^2, v,
1 / rho) in 32 bytes, and adds its pair terms up in float32: 1.5-1.7x faster than four
arrays and float64 scalars (14 against 22 ms at 100k particles; manual section 8). The
pressure term is left out (p / rho^2 = 0 in the rows) by the incompressible solvers, which use
this for their non-pressure forces.
"""

import math

import numpy as np
from numba import njit, prange

from .artificial_viscosity import monaghan1992_pair
from .kernels import kernel_grad_factor
from .periodic import nearest_image
from .targets import two_targets
from .viscosity import morris_pair

ROW = 8  # x (3), p / rho^2, v (3), 1 / rho


@njit(cache=True, fastmath=True, inline="always")
def pair_row_of(i, x, v, rho, p, with_pressure, rows):
    inverse = np.float32(1.0) / rho[i]
    for c in range(3):
        rows[i, c] = x[i, c]
        rows[i, 4 + c] = v[i, c]
    rows[i, 3] = p[i] * inverse * inverse if with_pressure else np.float32(0.0)
    rows[i, 7] = inverse


@two_targets(pair_row_of)
@njit(cache=True, fastmath=True)
def pair_rows(x, v, rho, p, with_pressure, rows):
    """rows (n, ROW, float32) = (x, p / rho^2 or 0 without the pressure, v, 1 / rho), what
    :func:`acceleration_of` reads of a neighbour. One thread: memory bound (0.3 ms at 100k;
    NumPy's strided column writes took 2.1 ms)."""
    for i in range(x.shape[0]):
        pair_row_of(i, x, v, rho, p, with_pressure, rows)


@njit(cache=True, fastmath=True, inline="always")
def acceleration_of(i, rows, nbr, count, mat, wall, wall_count, tension, a):
    """Pressure, viscosity, gravity, the wall's acceleration ``wall`` (n, 3; read where
    ``wall_count`` > 0) and the surface tension's ``tension`` (n, 3, or (0, 3) without one)
    of fluid particle i, into ``a[i]``; the pair terms in float32."""
    f32 = np.float32
    inv_h, h2 = f32(1.0 / mat.h), f32(mat.h * mat.h)
    m, sigma, alpha_c_h = f32(mat.mass), f32(mat.sigma), f32(mat.artificial_viscosity)
    xi0, xi1, xi2, pi_term = rows[i, 0], rows[i, 1], rows[i, 2], rows[i, 3]
    vi0, vi1, vi2, inv_rho_i = rows[i, 4], rows[i, 5], rows[i, 6], rows[i, 7]
    a0 = a1 = a2 = lap0 = lap1 = lap2 = f32(0.0)
    for k in range(count[i]):
        j = nbr[i, k]
        e0, e1, e2 = nearest_image(xi0 - rows[j, 0], xi1 - rows[j, 1], xi2 - rows[j, 2], mat)
        d0, d1, d2 = f32(e0), f32(e1), f32(e2)  # float64 only across a periodic face
        r2 = d0 * d0 + d1 * d1 + d2 * d2
        g = kernel_grad_factor(math.sqrt(r2), inv_h, sigma)
        inv_rho_j = rows[j, 7]
        s = -m * (pi_term + rows[j, 3]) * g
        w0, w1, w2 = vi0 - rows[j, 4], vi1 - rows[j, 5], vi2 - rows[j, 6]
        vdx = w0 * d0 + w1 * d1 + w2 * d2
        # 1 / rho_ij = 2 / (rho_i + rho_j)
        inv_mean = f32(2.0) * inv_rho_i * inv_rho_j / (inv_rho_i + inv_rho_j)
        s += monaghan1992_pair(alpha_c_h, vdx, r2, h2, m, inv_mean, g)
        lap = morris_pair(r2, h2, m * inv_rho_j, g)
        a0 += s * d0
        a1 += s * d1
        a2 += s * d2
        lap0 += lap * w0
        lap1 += lap * w1
        lap2 += lap * w2
    b0 = mat.gravity_x + mat.viscosity * lap0
    b1 = mat.gravity_y + mat.viscosity * lap1
    b2 = mat.gravity_z + mat.viscosity * lap2
    if wall_count[i] > 0:
        b0 += wall[i, 0]
        b1 += wall[i, 1]
        b2 += wall[i, 2]
    if tension.shape[0] > 0:
        b0 += tension[i, 0]
        b1 += tension[i, 1]
        b2 += tension[i, 2]
    a[i, 0] = a0 + b0
    a[i, 1] = a1 + b1
    a[i, 2] = a2 + b2


@two_targets(acceleration_of)
@njit(cache=True, parallel=True, fastmath=True)
def accelerations(rows, nbr, count, mat, wall, wall_count, tension, a):
    """The accelerations of every fluid particle (:func:`acceleration_of`) from their
    :func:`pair_rows`."""
    for i in prange(rows.shape[0]):
        acceleration_of(i, rows, nbr, count, mat, wall, wall_count, tension, a)
