"""Surface tension as micro-scale cohesion (Becker & Teschner 2007, "Weakly compressible SPH
for free surface flows", Eq. 8):

    a_i = -(kappa / m_i) sum_j m_j (x_i - x_j) W_ij.

Particles attract their neighbours; inside the fluid the pulls cancel, at the surface they add
up to a force towards the fluid that rounds a free blob into a sphere.

The force is conservative: it is -grad of the pair potential
U = -kappa m sum_{i<j} int_{r_ij}^h s W(s) ds (equal masses m), which the energy budget of
kapka.simulation counts.
"""

from numba import njit, prange

from .kernels import kernel_tail_moment
from .periodic import nearest_image


@njit(cache=True, fastmath=True, inline="always")
def becker_cohesion_pair(kappa, mass_ratio, w):
    """Scalar s with the pair's contribution a_i += s * x_ij (mass_ratio = m_j / m_i)."""
    return -kappa * mass_ratio * w


@njit(cache=True, parallel=True, fastmath=True)
def becker_cohesion_energy(x, nbr, count, mat):
    """The cohesion's potential energy U (J) over the neighbour lists (each pair twice)."""
    inv_h = 1.0 / mat.h
    total = 0.0
    for i in prange(x.shape[0]):
        own = 0.0
        for k in range(count[i]):
            j = nbr[i, k]
            if j != i:
                d0, d1, d2 = nearest_image(
                    x[i, 0] - x[j, 0], x[i, 1] - x[j, 1], x[i, 2] - x[j, 2], mat
                )
                r = (d0 * d0 + d1 * d1 + d2 * d2) ** 0.5
                own += kernel_tail_moment(r, inv_h, mat.sigma)
        total += own
    return -0.5 * mat.surface_tension * mat.mass * total
