"""The strength of a pair-potential surface tension from sigma: cutting the particles'
lattice along a lattice plane makes two surfaces, and the energy it takes per area of them,
-(1 / 2 A) sum over the pairs across the cut of U (A = D^(d-1) per particle column), is sigma
(the surface energy of a pair potential, as in the pairwise-force SPH of Tartakovsky &
Panchenko 2016), exact on the lattice as kapka's particle volume is; and the particles that a
kernel in a lattice plane counts, for a model that shares the surface's area among them."""

import math

import numpy as np

from ..kernels import kernel_constant, kernel_w


def surface_energy_strength(pair_energy, sigma, dimension, diameter, h, mass) -> float:
    """The strength whose lattice surface energy is ``sigma``, for ``pair_energy(r, mass,
    inv_h, kernel_constant)``, the pair energy (J) at strength 1."""
    if sigma == 0.0:
        return 0.0
    reach = int(math.ceil(h / diameter)) + 1
    lateral = np.arange(-reach, reach + 1) * diameter
    rows = (np.arange(reach) + 0.5) * diameter  # above the cut; their mirror images below
    grids = np.meshgrid(rows, rows, *([lateral] * (dimension - 1)), indexing="ij")
    above, below = grids[0].ravel(), grids[1].ravel()
    across = np.sqrt((above + below) ** 2 + sum(g.ravel() ** 2 for g in grids[2:]))
    inv_h, sigma_kernel = 1.0 / h, kernel_constant(dimension, h)
    energy = sum(float(pair_energy(float(r), mass, inv_h, sigma_kernel)) for r in across if r < h)
    per_area = -energy / (2.0 * diameter ** (dimension - 1))
    return sigma / per_area


def plane_sum(dimension, diameter, h) -> float:
    """sum_j w(|x_j| / h) over a lattice plane of particles (d - 1 dimensions) around one of
    them, w the kernel's shape (its constant 1): how many particles per D^(d-1) of surface a
    kernel in the surface counts."""
    reach = int(math.ceil(h / diameter))
    lateral = np.arange(-reach, reach + 1) * diameter
    grids = np.meshgrid(*([lateral] * (dimension - 1)), indexing="ij")
    r = np.sqrt(sum(g.ravel() ** 2 for g in grids))
    return sum(kernel_w(float(ri), 1.0 / h, 1.0) for ri in r)
