"""Adhesion of the fluid to the walls (Akinci, Akinci & Teschner 2013, "Versatile surface
tension and adhesion for SPH fluids", Eq. 6-7): a pull towards the wall from the wall's
volume between h / 2 and h away,

    a_i = -beta sum_b V_b a(r_ib / h) x_ib / r_ib,
    a(q) = ((2 q - 1) (1 - q))^(1/4) for 1/2 < q <= 1, else 0

(the paper's 0.007 / h^3.25 (2 h)^(1/4) rho0 is part of beta here), the force of the pair
potential U_ib = -beta m V_b h phi(r_ib / h), phi(q) = int_q^1 a(t) dt, which the energy
budget counts. beta follows from ``walls.adhesion``, the work of adhesion W (N/m): the
energy it takes to pull a unit area of fluid off a wall (Dupre), here that of a fluid lattice
at rest on a flat wall, computed for each boundary method's own wall (:func:`lattice_strength`
for boundary particles, :func:`continuum_strength` for a density map). With a surface tension
sigma, Young and Dupre's W = sigma (1 + cos theta) names the contact angle theta the fluid
meets the wall at: W = 0 (no adhesion) a wall it does not wet, W = 2 sigma one it wets fully.

A density map sums no pairs: its wall is the continuum, and the potential
-beta m int_solid phi(|x_i - y| / h) dy is a signed sum over the solid's boxes of phi's
distribution function, tabulated as the kernel's is (:func:`box_tables`), so that the pull is
its exact gradient at edges, corners and obstacles too.
"""

from functools import lru_cache

import numpy as np
from numba import njit

from .kernel_integrals import NODES, distribution_tables
from .sampling import fluid_rows, lattice_rows_sum

_SAMPLES = 4096  # intervals of the table of phi over q in [1/2, 1]


def _shape(q):
    """a(q) of the module docstring for an array q (:func:`shape`'s NumPy form: the table
    PHI, which :func:`potential` compiles in, is built at import, before any compilation)."""
    inside = (q > 0.5) & (q < 1.0)
    return np.where(inside, np.abs((2.0 * q - 1.0) * (1.0 - q)) ** 0.25, 0.0)


def _potential_table() -> np.ndarray:
    """phi(q) at q = 1/2 + k / (2 _SAMPLES), by the midpoint rule on 16 points per interval."""
    fine = 16 * _SAMPLES
    mid = 0.5 + (np.arange(fine) + 0.5) * (0.5 / fine)
    cells = _shape(mid).reshape(_SAMPLES, 16).sum(axis=1) * (0.5 / fine)
    return np.append(np.cumsum(cells[::-1])[::-1], 0.0)


PHI = _potential_table()


@njit(cache=True, fastmath=True, inline="always")
def shape(q):
    """a(q) of the module docstring."""
    if q <= 0.5 or q >= 1.0:
        return 0.0
    return ((2.0 * q - 1.0) * (1.0 - q)) ** 0.25


@njit(cache=True, fastmath=True, inline="always")
def potential(q):
    """phi(q) = int_q^1 a(t) dt (phi(1/2) below q = 1/2, 0 beyond 1), from the table PHI."""
    if q >= 1.0:
        return 0.0
    f = (max(q, 0.5) - 0.5) * 2.0 * (PHI.shape[0] - 1)
    k = min(int(f), PHI.shape[0] - 2)
    t = f - k
    return PHI[k] * (1.0 - t) + PHI[k + 1] * t


def lattice_strength(work, dimension, diameter, h, mass, wall_rows, wall_volume) -> float:
    """beta for boundary particles: a fluid lattice on a flat wall of lattice layers at
    y = ``wall_rows`` (each particle of volume ``wall_volume``) has the potential energy -W
    per area, sum over one column of fluid rows of beta m V_b h sum_b phi = W D^(d-1)."""
    if work == 0.0:
        return 0.0
    phi = np.vectorize(potential, otypes=[float])
    total = sum(
        lattice_rows_sum(dimension, diameter, h, wall_rows, y, lambda r: phi(r / h))
        for y in fluid_rows(diameter, h)
    )
    return work * diameter ** (dimension - 1) / (mass * wall_volume * h * total)


@njit(cache=True)
def _potential_grid(a, b, c):
    out = np.empty((a.shape[0], b.shape[0], c.shape[0]))
    for i in range(a.shape[0]):
        for j in range(b.shape[0]):
            for k in range(c.shape[0]):
                out[i, j, k] = potential(np.sqrt(a[i] * a[i] + b[j] * b[j] + c[k] * c[k]))
    return out


def _potential_on(*coords: np.ndarray) -> np.ndarray:
    """phi(|s|) on the grid of ``coords`` (h = 1)."""
    d = len(coords)
    values = _potential_grid(*(list(coords) + [np.zeros(1)] * (3 - d)))
    return values.reshape(values.shape[:d])


@lru_cache(maxsize=2)
def box_tables(dimension: int) -> tuple[np.ndarray, np.ndarray]:
    """The distribution function of phi(|s|) and its slice, as kapka.sph.boundary.
    kernel_integrals tabulates the kernel's (normalised by phi's integral): with them a
    density map's ``psi_at`` gives Psi_phi(x) = int_solid phi(|x - y| / h) dy / (h^d int phi),
    and its gradient, exactly for the boxes."""
    return distribution_tables(dimension, _potential_on)[:2]


def continuum_strength(work, dimension, diameter, h, mass, offset) -> float:
    """The factor c of a density map's adhesion a_i = c grad Psi_phi(x_i), the force of the
    potential -m c Psi_phi (:func:`box_tables`; c = beta h^(d+1) int phi): a fluid lattice on a
    flat wall whose kernel surface lies ``offset`` behind the real one has -W per area,
    c m sum over a column of fluid rows of Psi_phi = W D^(d-1)."""
    if work == 0.0:
        return 0.0
    F = box_tables(dimension)[0]
    line = F[(-1,) * (dimension - 1) + (slice(None),)]  # F(1, u): the fluid side of a wall
    q = (fluid_rows(diameter, h) + offset) / h
    solid = 1.0 - np.interp(q, np.linspace(-1.0, 1.0, NODES + 1), line)
    return work * diameter ** (dimension - 1) / (mass * float(solid.sum()))
