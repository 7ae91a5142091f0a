"""Surface tension (``fluid.surface_tension`` = sigma, N/m) as a pair potential between
fluid particles: one module per force law, each with its pair energy U(r) for a strength of 1.

The strength follows from sigma through the surface energy of the potential: cutting the
particles' lattice along a lattice plane makes two surfaces, and the energy it takes per
area of them, -(1 / 2 A) sum over the pairs across the cut of U (A = D^(d-1) per particle
column), is sigma (the surface energy of a pair potential, as in the pairwise-force SPH of
Tartakovsky & Panchenko 2016), exact on the lattice as kapka's particle volume is.
"""

import math

import numpy as np
from numba import njit, prange

from ..kernels import kernel_constant, kernel_tail_moment
from ..periodic import nearest_image
from . import akinci2013, becker2007

SURFACE_TENSIONS = {"akinci2013": akinci2013, "becker2007": becker2007}


def strength(model: str, sigma: float, dimension: int, diameter: float, h: float, mass: float):
    """The model's strength (gamma or kappa) whose lattice surface energy is ``sigma``."""
    if sigma == 0.0:
        return 0.0
    reach = int(math.ceil(h / diameter)) + 1
    lateral = np.arange(-reach, reach + 1) * diameter
    rows = (np.arange(reach) + 0.5) * diameter  # above the cut; their mirror images below
    grids = np.meshgrid(rows, rows, *([lateral] * (dimension - 1)), indexing="ij")
    above, below = grids[0].ravel(), grids[1].ravel()
    across = np.sqrt((above + below) ** 2 + sum(g.ravel() ** 2 for g in grids[2:]))
    inv_h, sigma_kernel = 1.0 / h, kernel_constant(dimension, h)
    pair = SURFACE_TENSIONS[model].pair_energy
    energy = sum(pair(float(r), mass, inv_h, sigma_kernel) for r in across if r < h)
    per_area = -energy / (2.0 * diameter ** (dimension - 1))
    return sigma / per_area


@njit(cache=True, parallel=True, fastmath=True)
def cohesion_energy(x, nbr, count, mat):
    """The surface tension's potential energy (J) over the neighbour lists (each pair twice):
    Becker & Teschner's -kappa m int_r^h s W(s) ds and Akinci's -gamma m^2 Phi(r) per pair."""
    inv_h = 1.0 / mat.h
    becker = 0.0
    akinci = 0.0
    for i in prange(x.shape[0]):
        own_becker = 0.0
        own_akinci = 0.0
        for k in range(count[i]):
            j = nbr[i, k]
            if j != i:
                d0, d1, d2 = nearest_image(
                    x[i, 0] - x[j, 0], x[i, 1] - x[j, 1], x[i, 2] - x[j, 2], mat
                )
                r = (d0 * d0 + d1 * d1 + d2 * d2) ** 0.5
                if mat.becker_cohesion != 0.0:
                    own_becker += kernel_tail_moment(r, inv_h, mat.sigma)
                if mat.akinci_cohesion != 0.0:
                    own_akinci += akinci2013.potential_shape(r * inv_h)
        becker += own_becker
        akinci += own_akinci
    akinci *= mat.akinci_cohesion * mat.mass * mat.mass * inv_h * inv_h
    return -0.5 * (mat.becker_cohesion * mat.mass * becker + akinci)
