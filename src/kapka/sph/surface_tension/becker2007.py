"""Surface tension as micro-scale cohesion (Becker & Teschner 2007, "Weakly compressible SPH
for free surface flows", Eq. 8):

    a_i = -(kappa / m_i) sum_j m_j (x_i - x_j) W_ij.

Particles attract their neighbours; inside the fluid the pulls cancel, at the surface they add
up to a force towards the fluid that rounds a free blob into a sphere. It is -grad of the pair
potential U = -kappa m sum_{i<j} int_{r_ij}^h s W(s) ds (equal masses m), from which kappa
follows from sigma (kapka.sph.surface_tension) and which the energy budget counts.

Without a repulsion at short range the pull can gather particles into clumps: a drop at
h = 4 r without viscosity breaks up into them within a second.
"""

from numba import njit

from ..kernels import kernel_tail_moment

title = "micro-scale cohesion, Becker & Teschner 2007"


def pair_energy(r: float, mass: float, inv_h: float, sigma: float) -> float:
    """U of one pair at distance r for kappa = 1 (J)."""
    return -mass * float(kernel_tail_moment(r, inv_h, sigma))


@njit(cache=True, fastmath=True, inline="always")
def becker_cohesion_pair(kappa, mass_ratio, w):
    """Scalar s with the pair's contribution a_i += s * x_ij (mass_ratio = m_j / m_i)."""
    return -kappa * mass_ratio * w
