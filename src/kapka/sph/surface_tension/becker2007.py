"""Surface tension as micro-scale cohesion (Becker & Teschner 2007, "Weakly compressible SPH
for free surface flows", Eq. 8):

    a_i = -(kappa / m_i) sum_j m_j (x_i - x_j) W_ij.

Particles attract their neighbours; inside the fluid the pulls cancel, at the surface they add
up to a force towards the fluid that rounds a free blob into a sphere. It is -grad of the pair
potential U = -kappa m sum_{i<j} int_{r_ij}^h s W(s) ds (equal masses m), from which kappa
follows from sigma (kapka.sph.surface_tension.lattice) and which the energy budget counts.

Without a repulsion at short range the pull can gather particles into clumps: a drop at
h = 4 r without viscosity breaks up into them within a second.
"""

from numba import njit, prange

from ..kernels import kernel_tail_moment, kernel_w
from ..periodic import nearest_image
from ..targets import two_targets
from .lattice import surface_energy_strength

title = "micro-scale cohesion, Becker & Teschner 2007"
PAIRWISE = True  # equal and opposite pair forces, the cohesion a pair potential's
# no adhesion to walls: a 2D drop of 256 particles pulled to a floor at W = sigma shed 58
# of them in 0.05 s, its pull having no repulsion to hold them
ADHESION = False


@njit(cache=True, fastmath=True, inline="always")
def pair_energy(r, mass, inv_h, sigma):
    """U of one pair at distance r for kappa = 1 (J)."""
    return -mass * kernel_tail_moment(r, inv_h, sigma)


def strength(sigma, dimension, diameter, h, mass, volume):
    """kappa whose lattice surface energy is sigma."""
    return surface_energy_strength(pair_energy, sigma, dimension, diameter, h, mass)


@njit(cache=True, fastmath=True, inline="always")
def acceleration_of(i, x, rho, nbr, count, mat, strength, work, out):
    """a_i of the module docstring (kappa = ``strength``; ``work`` unused) into ``out[i]``."""
    inv_h = 1.0 / mat.h
    a0 = 0.0
    a1 = 0.0
    a2 = 0.0
    for k in range(count[i]):
        j = nbr[i, k]
        d0, d1, d2 = nearest_image(x[i, 0] - x[j, 0], x[i, 1] - x[j, 1], x[i, 2] - x[j, 2], mat)
        r = (d0 * d0 + d1 * d1 + d2 * d2) ** 0.5
        s = -strength * kernel_w(r, inv_h, mat.sigma)
        a0 += s * d0
        a1 += s * d1
        a2 += s * d2
    out[i, 0] = a0
    out[i, 1] = a1
    out[i, 2] = a2


@two_targets(acceleration_of)
@njit(cache=True, parallel=True, fastmath=True)
def accelerations(x, rho, nbr, count, mat, strength, work, out):
    """:func:`acceleration_of` every particle."""
    for i in prange(x.shape[0]):
        acceleration_of(i, x, rho, nbr, count, mat, strength, work, out)


@njit(cache=True, fastmath=True, inline="always")
def energy_of(i, x, rho, nbr, count, mat, strength, work):
    """U of particle i's pairs for kappa = 1 (J)."""
    inv_h = 1.0 / mat.h
    own = 0.0
    for k in range(count[i]):
        j = nbr[i, k]
        if j != i:
            d0, d1, d2 = nearest_image(x[i, 0] - x[j, 0], x[i, 1] - x[j, 1], x[i, 2] - x[j, 2], mat)
            r = (d0 * d0 + d1 * d1 + d2 * d2) ** 0.5
            own += pair_energy(r, mat.mass, inv_h, mat.sigma)
    return own


@two_targets(energy_of, total="float64")
@njit(cache=True, parallel=True, fastmath=True)
def _pair_energies(x, rho, nbr, count, mat, strength, work):
    total = 0.0
    for i in prange(x.shape[0]):
        total += energy_of(i, x, rho, nbr, count, mat, strength, work)
    return total


def energy(x, rho, nbr, count, mat, strength, work) -> float:
    """The pair potential U summed over the pairs (J)."""
    return 0.5 * strength * _pair_energies(x, rho, nbr, count, mat, strength, work)
