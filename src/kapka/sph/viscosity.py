"""Viscosity from the finite-difference Laplacian of Monaghan (2005), Eq. 6.30 ff.

    lap v_i = 2 (d + 2) sum_j (m_j / rho_j) (v_ij . x_ij) / (|x_ij|^2 + 0.01 h^2) grad W_ij,
    a_i = nu lap v_i.

It avoids the sign change of the kernel's second derivative, is robust to particle disorder
and vanishes for particles moving together. Against a wall particle b the volume V_b takes
the place of m_j / rho_j and the wall's velocity is zero (Akinci et al. 2012).
"""

from numba import njit

SOFTENING = 0.01  # the 0.01 h^2 in the denominator, which keeps close pairs finite


@njit(cache=True, fastmath=True, inline="always")
def monaghan_pair(v_dot_x, r2, h2, volume_j, grad_factor, dimension):
    """Scalar s with the pair's contribution lap v_i += s * x_ij (grad W_ij = grad_factor x_ij)."""
    return 2.0 * (dimension + 2) * volume_j * v_dot_x / (r2 + SOFTENING * h2) * grad_factor
