"""Surface tension of Akinci, Akinci & Teschner (2013), "Versatile surface tension and
adhesion for SPH fluids", Eq. 1-5: cohesion plus curvature minimisation,

    a_i = -gamma sum_j K_ij (m_j C(r_ij) x_ij / r_ij + (pi / 32) (n_i - n_j)),
    C(r) = c(r / h) / h^3,  c(q) = (1 - q)^3 q^3 for 1/2 < q <= 1,
                             2 (1 - q)^3 q^3 - 1/64 for 0 < q <= 1/2,
    K_ij = 2 rho0 / (rho_i + rho_j),  n_i = h sum_j (m_j / rho_j) grad W_ij

(the paper's 32 / pi of C is part of gamma here, hence the pi / 32 of the curvature term).
Unlike Becker & Teschner's pull, C is negative below q = 0.32, a repulsion that keeps
particles from gathering into clumps. gamma follows from sigma through the surface energy of
the cohesion's pair potential U = -gamma m^2 Phi(r), Phi(r) = int_r^h C(s) ds
(kapka.sph.surface_tension.lattice); the energy budget counts that potential. The curvature term
derives from no potential and is not counted; without it the cohesion alone leaves a cube of
12^3 particles stuck as a faceted lump (caliper ratio 1.15-1.2), with it the cube pulls round
(1.03). The cohesion's pull binds the particles into an elastic solid, though: a water drop of
R / h = 4-5 rings at under half Rayleigh's period (the manual, "Surface tension"; issue 11).
The paper's adhesion to the walls is ``walls.adhesion`` (kapka.sph.boundary.adhesion).
"""

import math

from numba import njit, prange

from ..kernels import kernel_grad_factor
from ..periodic import nearest_image
from ..targets import two_targets
from .lattice import surface_energy_strength

title = "cohesion kernel of Akinci et al. 2013"
PAIRWISE = True  # equal and opposite pair forces, the cohesion a pair potential's
# the adhesion to walls of the same paper goes with it (kapka.sph.boundary.adhesion)
ADHESION = True
CURVATURE = math.pi / 32  # the curvature term's share of gamma (the paper's 32 / pi is in it)


@njit(cache=True, fastmath=True, inline="always")
def _antiderivative(q):
    """int_0^q (1 - t)^3 t^3 dt."""
    q2 = q * q
    q4 = q2 * q2
    return q4 * (0.25 - 0.6 * q + 0.5 * q2 - q2 * q / 7.0)


@njit(cache=True, fastmath=True, inline="always")
def cohesion_shape(q):
    """c(q) of the module docstring (0 beyond q = 1)."""
    if q >= 1.0:
        return 0.0
    c = (1.0 - q) ** 3 * q**3
    return c if q > 0.5 else 2.0 * c - 1.0 / 64.0


@njit(cache=True, fastmath=True, inline="always")
def potential_shape(q):
    """int_q^1 c(t) dt, so that Phi(r) = potential_shape(r / h) / h^2."""
    if q >= 1.0:
        return 0.0
    outer = _antiderivative(1.0) - _antiderivative(max(q, 0.5))
    if q >= 0.5:
        return outer
    return outer + 2.0 * (_antiderivative(0.5) - _antiderivative(q)) - (0.5 - q) / 64.0


@njit(cache=True, fastmath=True, inline="always")
def pair_energy(r, mass, inv_h, sigma):
    """U of one pair at distance r for gamma = 1 (J)."""
    return -mass * mass * potential_shape(r * inv_h) * inv_h * inv_h


def strength(sigma, dimension, diameter, h, mass, volume):
    """gamma whose lattice surface energy is sigma."""
    return surface_energy_strength(pair_energy, sigma, dimension, diameter, h, mass)


@njit(cache=True, fastmath=True, inline="always")
def surface_normal_of(i, x, rho, nbr, count, mat, out):
    """n_i = h sum_j (m_j / rho_j) grad W_ij (Akinci et al. 2013, Eq. 3; grad W_ij points from
    x_i towards x_j): zero inside the fluid, at its surface about the unit normal into the
    fluid (|n| = 1.11 on a ball of shells 2 mm apart, h = 4 mm), as SPlisHSPlasH's."""
    inv_h = 1.0 / mat.h
    n0 = 0.0
    n1 = 0.0
    n2 = 0.0
    for k in range(count[i]):
        j = nbr[i, k]
        d0, d1, d2 = nearest_image(x[i, 0] - x[j, 0], x[i, 1] - x[j, 1], x[i, 2] - x[j, 2], mat)
        r = (d0 * d0 + d1 * d1 + d2 * d2) ** 0.5
        g = mat.mass / rho[j] * kernel_grad_factor(r, inv_h, mat.sigma)
        n0 += g * d0
        n1 += g * d1
        n2 += g * d2
    out[i, 0] = mat.h * n0
    out[i, 1] = mat.h * n1
    out[i, 2] = mat.h * n2


@two_targets(surface_normal_of)
@njit(cache=True, parallel=True, fastmath=True)
def surface_normals(x, rho, nbr, count, mat, out):
    """:func:`surface_normal_of` every particle."""
    for i in prange(x.shape[0]):
        surface_normal_of(i, x, rho, nbr, count, mat, out)


@njit(cache=True, fastmath=True, inline="always")
def pair_force_of(i, x, rho, nbr, count, mat, strength, normal, out):
    """a_i of the module docstring (gamma = ``strength``) from the normals, into ``out[i]``."""
    inv_h = 1.0 / mat.h
    cohesion = strength * mat.mass * inv_h * inv_h * inv_h
    a0 = 0.0
    a1 = 0.0
    a2 = 0.0
    for k in range(count[i]):
        j = nbr[i, k]
        d0, d1, d2 = nearest_image(x[i, 0] - x[j, 0], x[i, 1] - x[j, 1], x[i, 2] - x[j, 2], mat)
        r = (d0 * d0 + d1 * d1 + d2 * d2) ** 0.5
        boost = 2.0 * mat.rest_density / (rho[i] + rho[j])
        s = 0.0
        if r > 0.0:
            s = -boost * cohesion * cohesion_shape(r * inv_h) / r
        c = -boost * strength * CURVATURE
        a0 += s * d0 + c * (normal[i, 0] - normal[j, 0])
        a1 += s * d1 + c * (normal[i, 1] - normal[j, 1])
        a2 += s * d2 + c * (normal[i, 2] - normal[j, 2])
    out[i, 0] = a0
    out[i, 1] = a1
    out[i, 2] = a2


@two_targets(pair_force_of)
@njit(cache=True, parallel=True, fastmath=True)
def pair_forces(x, rho, nbr, count, mat, strength, normal, out):
    """:func:`pair_force_of` every particle."""
    for i in prange(x.shape[0]):
        pair_force_of(i, x, rho, nbr, count, mat, strength, normal, out)


def accelerations(x, rho, nbr, count, mat, strength, work, out):
    """Normals into ``work``, then the cohesion and curvature forces into ``out``."""
    surface_normals(x, rho, nbr, count, mat, work)
    pair_forces(x, rho, nbr, count, mat, strength, work, out)


@njit(cache=True, fastmath=True, inline="always")
def energy_of(i, x, rho, nbr, count, mat, strength, work):
    """-Phi of particle i's pairs for gamma = 1 (J)."""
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
    """The cohesion's pair potential U = -gamma m^2 Phi(r) summed over the pairs (J)."""
    return 0.5 * strength * _pair_energies(x, rho, nbr, count, mat, strength, work)
