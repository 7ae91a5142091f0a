"""Viscosity from the Laplacian of Morris, Fox & Zhu (1997), Eq. 30:

    lap v_i = 2 sum_j (m_j / rho_j) v_ij (x_ij . grad W_ij) / (|x_ij|^2 + 0.01 h^2),
    a_i = nu lap v_i.

A finite-difference Laplacian of each velocity component: it avoids the sign change of the
kernel's second derivative, dissipates energy pair by pair and vanishes for particles moving
together. Chosen over Monaghan's (2005) 2 (d + 2) sum_j V_j (v_ij . x_ij) / (|x_ij|^2 +
0.01 h^2) grad W_ij (which SPlisHSPlasH uses) because at kapka's support of two particle
diameters the discrete sums on the particles' lattice give the true Laplacian with this form
only: of a shear u = y^2 (lap = 2) this sum gives 0.980 of it in 2D and 0.992 in 3D, the same
for a shear along a diagonal, while Monaghan's gives 0.648 along the axes and 1.31 along the
diagonal (2D; 3D: 0.698 and 1.43). The price: the pair force is along v_ij rather than x_ij, so
a rigidly spinning blob is slowed where its neighbourhoods are one-sided (its angular
momentum is not exactly kept).

Against a wall the velocity is mirrored into it (Morris et al. 1997, Sec. 3.3), so that the
wall's surface is where the fluid's velocity extrapolates to zero (kapka.sph.boundary).
"""

import math

import numpy as np
from numba import njit

from .kernels import kernel_constant, kernel_grad_factor, kernel_w

SOFTENING = 0.01  # the 0.01 h^2 in the denominator, which keeps close pairs finite
# float32 constants: the pair terms compute in their arguments' precision (kapka.sph.kernels);
# the artificial viscosity's pair term shares the softening
SOFTENING_F32, _TWO = np.float32(SOFTENING), np.float32(2.0)


@njit(cache=True, fastmath=True, inline="always")
def morris_pair(r2, h2, volume_j, grad_factor):
    """Scalar s with the pair's contribution lap v_i += s * v_ij (grad W_ij = grad_factor x_ij)."""
    return _TWO * volume_j * grad_factor * r2 / (r2 + SOFTENING_F32 * h2)


def lattice_normalization(dimension: int, diameter: float, h: float, offsets: int = 20) -> float:
    """The factor that makes the Laplacian exact, on average, on the particles' lattice as a
    shear flow finds it (as kapka's particle volume makes the density exact at rest): 2 over
    the sum for u = y^2 on the lattice whose rows y = k D are shifted by k delta along x, the
    densities from the same sheared lattice, averaged over ``offsets`` shifts delta in
    [0, D). A shear slides the rows past each other through every shift, and the sum depends
    on it (2D, h = 2 D: 0.980 unsheared, 0.951 at worst, 0.965 on average; 3D: 0.992, 0.976,
    0.983), so the factor is 1.036 in 2D and 1.017 in 3D."""
    reach = int(math.ceil(h / diameter)) + 1
    ticks = np.arange(-reach, reach + 1) * diameter
    lattice = np.stack(np.meshgrid(*([ticks] * dimension), indexing="ij"), -1)
    lattice = lattice.reshape(-1, dimension)
    sigma, inv_h = kernel_constant(dimension, h), 1.0 / h
    sums = []
    for delta in np.arange(offsets) / offsets * diameter:
        points = lattice.copy()
        points[:, 0] += points[:, 1] / diameter * delta
        r = np.linalg.norm(points, axis=1)
        volume = 1.0 / sum(kernel_w(float(s), inv_h, sigma) for s in r)  # m / rho here
        near = (r > 0) & (r < h)
        sums.append(
            sum(
                morris_pair(s * s, h * h, volume, kernel_grad_factor(float(s), inv_h, sigma))
                * -(y * y)
                for s, y in zip(r[near], points[near, 1], strict=True)
            )
        )
    return 2.0 / float(np.mean(sums))
