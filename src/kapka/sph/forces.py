"""The accelerations every solver shares, in one pass over the fluid neighbours.

a_i = -sum_j m_j (p_i / rho_i^2 + p_j / rho_j^2) grad W_ij   (symmetric pressure gradient,
                                                           Koschier et al. 2019, Eq. 31)
      + nu lap v_i                                   (Morris et al. 1997, kapka.sph.viscosity)
      - sum_j m_j Pi_ij grad W_ij                           (WCSPH: Monaghan 1992,
                                                           kapka.sph.artificial_viscosity)
      + g + the boundary's pressure push and friction    (computed before, ``wall``)
      + the surface tension          (computed before, ``tension``; kapka.sph.surface_tension).

The pressure term is skipped (``with_pressure`` false) by the incompressible solvers, which
use this for their non-pressure forces.
"""

import math

from numba import njit, prange

from .artificial_viscosity import monaghan1992_pair
from .kernels import kernel_grad_factor
from .periodic import nearest_image
from .targets import two_targets
from .viscosity import morris_pair


@njit(cache=True, fastmath=True, inline="always")
def acceleration_of(i, x, v, rho, p, nbr, count, mat, with_pressure, wall, wall_count, tension, a):
    """Pressure (if ``with_pressure``), viscosity, gravity, the wall's acceleration ``wall``
    (n, 3; read where ``wall_count`` > 0) and the surface tension's ``tension`` (n, 3, or
    (0, 3) without one) of fluid particle i, into ``a[i]``."""
    inv_h = 1.0 / mat.h
    h2 = mat.h * mat.h
    m = mat.mass
    g0, g1, g2 = mat.gravity_x, mat.gravity_y, mat.gravity_z
    # multipliers rather than branches: a branch in the pair loop costs a third of its speed
    m_pressure = m if with_pressure else 0.0
    xi0, xi1, xi2 = x[i, 0], x[i, 1], x[i, 2]
    vi0, vi1, vi2 = v[i, 0], v[i, 1], v[i, 2]
    pi_term = p[i] / (rho[i] * rho[i])
    a0 = g0
    a1 = g1
    a2 = g2
    lap0 = 0.0
    lap1 = 0.0
    lap2 = 0.0
    for k in range(count[i]):
        j = nbr[i, k]
        d0, d1, d2 = nearest_image(xi0 - x[j, 0], xi1 - x[j, 1], xi2 - x[j, 2], mat)
        r2 = d0 * d0 + d1 * d1 + d2 * d2
        r = math.sqrt(r2)
        g = kernel_grad_factor(r, inv_h, mat.sigma)
        s = -m_pressure * (pi_term + p[j] / (rho[j] * rho[j])) * g
        vdx = (vi0 - v[j, 0]) * d0 + (vi1 - v[j, 1]) * d1 + (vi2 - v[j, 2]) * d2
        s += monaghan1992_pair(mat.artificial_viscosity, vdx, r2, h2, m, 0.5 * (rho[i] + rho[j]), g)
        lap = morris_pair(r2, h2, m / rho[j], g)
        a0 += s * d0
        a1 += s * d1
        a2 += s * d2
        lap0 += lap * (vi0 - v[j, 0])
        lap1 += lap * (vi1 - v[j, 1])
        lap2 += lap * (vi2 - v[j, 2])
    a0 += mat.viscosity * lap0
    a1 += mat.viscosity * lap1
    a2 += mat.viscosity * lap2
    if wall_count[i] > 0:
        a0 += wall[i, 0]
        a1 += wall[i, 1]
        a2 += wall[i, 2]
    if tension.shape[0] > 0:
        a0 += tension[i, 0]
        a1 += tension[i, 1]
        a2 += tension[i, 2]
    a[i, 0] = a0
    a[i, 1] = a1
    a[i, 2] = a2


@two_targets(acceleration_of)
@njit(cache=True, parallel=True, fastmath=True)
def accelerations(x, v, rho, p, nbr, count, mat, with_pressure, wall, wall_count, tension, a):
    """The accelerations of every fluid particle (:func:`acceleration_of`)."""
    for i in prange(x.shape[0]):
        acceleration_of(
            i, x, v, rho, p, nbr, count, mat, with_pressure, wall, wall_count, tension, a
        )
