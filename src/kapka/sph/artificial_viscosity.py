"""Artificial viscosity of Monaghan (1992, "Smoothed particle hydrodynamics", Annu. Rev.
Astron. Astrophys. 30; its Pi_ij with beta = 0), the dissipation WCSPH needs at the viscosity
of water:

    a_i += -sum_j m_j Pi_ij grad W_ij,   Pi_ij = -alpha c h mu_ij / rho_ij  for v_ij . x_ij < 0,
    mu_ij = v_ij . x_ij / (|x_ij|^2 + 0.01 h^2),  rho_ij = (rho_i + rho_j) / 2,

zero for separating pairs; c is the EOS's speed of sound and h kapka's support radius (so
alpha here is about half Monaghan's, whose h is the smoothing length). It damps the acoustic
noise of a weakly compressible fluid, which the walls' mirrored pressure otherwise pumps into
the flow: the dam break of Martin & Moyce at a/25 without viscosity gained 100% of its initial
energy in 0.6 s, and lost 32% with alpha = 0.02 (DualSPHysics' default, 0.01 of its smoothing
length, is about 0.01 here; 0.01 left a 3% rise). Its shear viscosity is about
alpha c h / (2 (d + 2)), which vanishes with h.
"""

import numpy as np
from numba import njit

from .viscosity import SOFTENING_F32

_ZERO = np.float32(0.0)  # float32: the pair term computes in its arguments' precision


@njit(cache=True, fastmath=True, inline="always")
def monaghan1992_pair(coefficient, v_dot_x, r2, h2, mass_j, inverse_rho_mean, grad_factor):
    """Scalar s with the pair's acceleration a_i += s * x_ij (grad W_ij = grad_factor x_ij),
    ``coefficient`` = alpha c h; a multiplication instead of a branch for separating pairs."""
    mu = min(v_dot_x, _ZERO) / (r2 + SOFTENING_F32 * h2)
    return mass_j * coefficient * mu * inverse_rho_mean * grad_factor
