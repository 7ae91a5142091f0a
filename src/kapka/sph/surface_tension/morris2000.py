"""Continuum surface force (Brackbill, Kothe & Zemach 1992, "A continuum method for modeling
surface tension", Eq. 6-8; in SPH after Morris 2000, "Simulating surface tension with
smoothed particle hydrodynamics", Eq. 17-22): the surface's pressure jump sigma kappa, each
surface particle carrying its share of the surface's area,

    a_i = sigma kappa_i A_i u_i / m,   A_i = g(s_i) D^(d-1) S / sum_j g(s_j) w(|P_i x_ji| / h),

u = n / s the unit normal into the fluid, n the colour gradient h sum_j V grad W_ij (V the
rest volume m / rho0) after two Shepard averages n_i <- sum_j W_ij n_j / sum_j W_ij, as
Morris smooths it: on particles 2 spacings apart the raw gradient turns with every step of the
particles' surface (the curvature, fitted about the particle's own normal, 1.5-1.7 times a
ball's on its lattice, 2-5 times among particles jittered by 0.1 D), the smoothed one with
the surface. g is a smoothstep from 0 at s =
``INSIDE`` to 1 at ``SURFACE``: n vanishes inside the fluid on the lattice (0.72 in a flat
lattice's top row, 0.23 in the next) but not among disordered particles, and the gate keeps
that noise from pushing the inside. A_i divides the surface among the particles that carry
it, w being the kernel's shape (constant 1) in the tangent plane P_i = I - u_i u_i and S its
sum over a lattice plane (kapka.sph.surface_tension.lattice.plane_sum): D^(d-1) on a flat
lattice, and the same area however densely a solver packs its surface (the clamped pressure
of WCSPH lets the pull pack it to rho0, and with the colour gradient for the area share, as
Brackbill's delta function, the force grew by 30% as it did).

kappa_i = div of the outward unit normal is the slope of a weighted least-squares fit (kapka's,
in place of Morris's normalised divergence) of the neighbours' normals along the surface,
exact where the normal turns linearly along it, as on a ball, though the free surface cuts
the kernel:

    kappa_i = -(d - 1) sum_j c_j (u_j - u_m) . (y_j - y_m) / sum_j c_j |y_j - y_m|^2,

y_j = P_i x_ji, c_j = g_j w'_ij (w'_ij = -grad W's scalar factor > 0), u_m and y_m their
c-weighted means: the fit's intercept is free, so that particle i's own normal, which leans
towards where its neighbours are, does not enter (with u_i for u_m and 0 for y_m the
curvature read 1.15-1.55 times a ball's or a disc's, growing with the radius and with the
particles' disorder; fitted so, 1.05-1.15 and shrinking with the radius). On balls of lattice
particles, R = 10, 16 and 24 mm, D = 2 mm, the force sums to 0.87-0.89, 0.94-0.95 and 1.02-1.04
times Laplace's 2 sigma / R over their area, the particles on their lattice or jittered by 0.1
D, and on discs in 2D to 0.96-0.99 (tests/test_surface_tension.py); a water drop released 10%
prolate rings at Rayleigh's n = 2 period within +2.4%, +2.5% and +0.1% at R / D = 8, 10.7 and
13.3, in 2D within +1.1%, -0.5% and -1.0% at R / D = 8, 10.6 and 16 (``kapka validate``). No
pair potential binds the particles: Akinci's cohesion makes them an elastic solid that rings at
under half that period (the manual, "Surface tension"). The force is not a potential's: the
energy budget counts sigma times the area, sigma sum_i A_i, and the momentum is conserved only
as far as the curvature is even along a closed surface.
"""

import numpy as np
from numba import njit, prange

from ..kernels import kernel_grad_factor, kernel_w
from ..periodic import nearest_image
from ..targets import two_targets
from .lattice import plane_sum

title = "continuum surface force of Brackbill et al. 1992 (SPH: Morris 2000)"
PAIRWISE = False  # a force from the curvature, no pair forces or pair potential
# no adhesion to walls: the force sees no walls and holds no particle that leaves the surface;
# a 2D drop of 256 particles pulled to a floor at W = sigma shed 39 of them along it by 0.4 s
ADHESION = False
INSIDE = 0.4  # s up to which a particle is inside the fluid (no force)
SURFACE = 0.7  # s from which its force counts whole (0.72 in a flat lattice's top row)
# the least weighted variance of the fit's tangential separations, per h^2: a pair alone read a
# curvature of round-off over round-off and was thrown at 4e6 m/s
FLAT = 1e-3


@njit(cache=True, fastmath=True, inline="always")
def gate(s):
    """g(s) of the module docstring."""
    t = min(max((s - INSIDE) / (SURFACE - INSIDE), 0.0), 1.0)
    return t * t * (3.0 - 2.0 * t)


def strength(sigma, dimension, diameter, h, mass, volume):
    """sigma D^(d-1) S (module docstring)."""
    return sigma * diameter ** (dimension - 1) * plane_sum(dimension, diameter, h)


@njit(cache=True, fastmath=True, inline="always")
def colour_gradient_of(i, x, rho, nbr, count, mat, out):
    """n_i = h V sum_j grad W_ij into ``out[i]``."""
    inv_h = 1.0 / mat.h
    n0 = 0.0
    n1 = 0.0
    n2 = 0.0
    for k in range(count[i]):
        j = nbr[i, k]
        d0, d1, d2 = nearest_image(x[i, 0] - x[j, 0], x[i, 1] - x[j, 1], x[i, 2] - x[j, 2], mat)
        g = kernel_grad_factor((d0 * d0 + d1 * d1 + d2 * d2) ** 0.5, inv_h, mat.sigma)
        n0 += g * d0
        n1 += g * d1
        n2 += g * d2
    scale = mat.h * mat.mass / mat.rest_density
    out[i, 0] = scale * n0
    out[i, 1] = scale * n1
    out[i, 2] = scale * n2


@two_targets(colour_gradient_of)
@njit(cache=True, parallel=True, fastmath=True)
def colour_gradients(x, rho, nbr, count, mat, out):
    """:func:`colour_gradient_of` every particle."""
    for i in prange(x.shape[0]):
        colour_gradient_of(i, x, rho, nbr, count, mat, out)


@njit(cache=True, fastmath=True, inline="always")
def smooth_of(i, x, rho, nbr, count, mat, normal, out):
    """The Shepard average sum_j W_ij n_j / sum_j W_ij of ``normal`` into ``out[i]``."""
    inv_h = 1.0 / mat.h
    total = 0.0
    n0 = 0.0
    n1 = 0.0
    n2 = 0.0
    for k in range(count[i]):
        j = nbr[i, k]
        d0, d1, d2 = nearest_image(x[i, 0] - x[j, 0], x[i, 1] - x[j, 1], x[i, 2] - x[j, 2], mat)
        w = kernel_w((d0 * d0 + d1 * d1 + d2 * d2) ** 0.5, inv_h, mat.sigma)
        total += w
        n0 += w * normal[j, 0]
        n1 += w * normal[j, 1]
        n2 += w * normal[j, 2]
    out[i, 0] = n0 / total
    out[i, 1] = n1 / total
    out[i, 2] = n2 / total


@two_targets(smooth_of)
@njit(cache=True, parallel=True, fastmath=True)
def smooth(x, rho, nbr, count, mat, normal, out):
    """:func:`smooth_of` every particle."""
    for i in prange(x.shape[0]):
        smooth_of(i, x, rho, nbr, count, mat, normal, out)


def smoothed_normals(x, rho, nbr, count, mat, work, spare):
    """The colour gradient n after its two averages, in ``work`` (``spare`` is scratch)."""
    colour_gradients(x, rho, nbr, count, mat, work)
    smooth(x, rho, nbr, count, mat, work, spare)
    smooth(x, rho, nbr, count, mat, spare, work)


@njit(cache=True, fastmath=True, inline="always")
def surface_sums(i, x, nbr, count, mat, normal, u0, u1, u2):
    """(turn, spread, crowd, weights) of particle i with the unit normal u: the sums above
    and below the fraction of kappa_i, from the weighted sums of the neighbours' separations
    and normals (their covariances), the sum of A_i's denominator (module docstring) and
    the fit's weights."""
    inv_h = 1.0 / mat.h
    weights = 0.0  # sum of the fit's weights g_j w'_ij
    x0 = 0.0  # their sums of P_i x_ji and of u_j
    x1 = 0.0
    x2 = 0.0
    n0 = 0.0
    n1 = 0.0
    n2 = 0.0
    turn = 0.0  # sum of u_j . P_i x_ji
    spread = 0.0  # sum of |P_i x_ji|^2
    crowd = 0.0
    for k in range(count[i]):
        j = nbr[i, k]
        nj0, nj1, nj2 = normal[j, 0], normal[j, 1], normal[j, 2]
        size_j = (nj0 * nj0 + nj1 * nj1 + nj2 * nj2) ** 0.5
        if size_j <= INSIDE:
            continue
        d0, d1, d2 = nearest_image(x[j, 0] - x[i, 0], x[j, 1] - x[i, 1], x[j, 2] - x[i, 2], mat)
        r = (d0 * d0 + d1 * d1 + d2 * d2) ** 0.5
        g = gate(size_j)
        along = d0 * u0 + d1 * u1 + d2 * u2
        p0, p1, p2 = d0 - along * u0, d1 - along * u1, d2 - along * u2  # P_i x_ji
        tangential = p0 * p0 + p1 * p1 + p2 * p2
        crowd += g * kernel_w(tangential**0.5, inv_h, 1.0)
        w = -kernel_grad_factor(r, inv_h, mat.sigma) * g  # 0 for j = i
        weights += w
        x0 += w * p0
        x1 += w * p1
        x2 += w * p2
        n0 += w * nj0 / size_j
        n1 += w * nj1 / size_j
        n2 += w * nj2 / size_j
        turn += w * (nj0 * p0 + nj1 * p1 + nj2 * p2) / size_j
        spread += w * tangential
    if weights > 0.0:  # about the weighted means (P_i of the mean separation is x's mean)
        turn -= (n0 * x0 + n1 * x1 + n2 * x2) / weights
        spread -= (x0 * x0 + x1 * x1 + x2 * x2) / weights
    return turn, spread, crowd, weights


@njit(cache=True, fastmath=True, inline="always")
def curvature_force_of(i, x, rho, nbr, count, mat, strength, normal, out):
    """a_i of the module docstring (``strength`` = sigma D^(d-1) S, ``normal`` = n smoothed)."""
    out[i, 0] = 0.0
    out[i, 1] = 0.0
    out[i, 2] = 0.0
    size = (normal[i, 0] ** 2 + normal[i, 1] ** 2 + normal[i, 2] ** 2) ** 0.5
    if size <= INSIDE:
        return
    u0, u1, u2 = normal[i, 0] / size, normal[i, 1] / size, normal[i, 2] / size
    turn, spread, crowd, weights = surface_sums(i, x, nbr, count, mat, normal, u0, u1, u2)
    if spread <= FLAT * mat.h * mat.h * weights:
        return  # no surface to fit: a lone pair (spread 0 but for round-off) or a line in 3D
    kappa = -(mat.dimension - 1) * turn / spread
    scale = strength * gate(size) * kappa / (crowd * mat.mass)
    out[i, 0] = scale * u0
    out[i, 1] = scale * u1
    out[i, 2] = scale * u2


@two_targets(curvature_force_of)
@njit(cache=True, parallel=True, fastmath=True)
def curvature_forces(x, rho, nbr, count, mat, strength, normal, out):
    """:func:`curvature_force_of` every particle."""
    for i in prange(x.shape[0]):
        curvature_force_of(i, x, rho, nbr, count, mat, strength, normal, out)


def accelerations(x, rho, nbr, count, mat, strength, work, out):
    """The smoothed colour gradient into ``work`` (``out`` its scratch), then the forces into
    ``out``."""
    smoothed_normals(x, rho, nbr, count, mat, work, out)
    curvature_forces(x, rho, nbr, count, mat, strength, work, out)


@njit(cache=True, fastmath=True, inline="always")
def area_of(i, x, rho, nbr, count, mat, strength, normal):
    """sigma times particle i's share of the surface's area (module docstring)."""
    size = (normal[i, 0] ** 2 + normal[i, 1] ** 2 + normal[i, 2] ** 2) ** 0.5
    if size <= INSIDE:
        return 0.0
    u0, u1, u2 = normal[i, 0] / size, normal[i, 1] / size, normal[i, 2] / size
    return strength * gate(size) / surface_sums(i, x, nbr, count, mat, normal, u0, u1, u2)[2]


@two_targets(area_of, total="float64")
@njit(cache=True, parallel=True, fastmath=True)
def _areas(x, rho, nbr, count, mat, strength, normal):
    total = 0.0
    for i in prange(x.shape[0]):
        total += area_of(i, x, rho, nbr, count, mat, strength, normal)
    return total


def energy(x, rho, nbr, count, mat, strength, work) -> float:
    """sigma times the surface's area, sigma sum_i A_i (J)."""
    work = np.empty((x.shape[0], 3)) if work is None else work
    smoothed_normals(x, rho, nbr, count, mat, work, np.empty_like(work))
    return _areas(x, rho, nbr, count, mat, strength, work)
