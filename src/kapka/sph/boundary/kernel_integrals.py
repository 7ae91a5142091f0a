"""Integrals of the smoothing kernel over boxes and half-spaces, tabulated once per dimension.

All tables are for a support radius h = 1 (coordinates in units of h) and are built from the
kernel of kapka.sph.kernels by the midpoint rule on ``FINE`` samples per table interval,
then normalised so that the whole kernel integrates to exactly 1 (the rule misses by ~1e-5).

- The kernel's distribution function F(u) = int_{s < u} W(s) ds (componentwise <) and its
  slice G(u_1; u_2, u_3) = dF/du_1 = int_{s_2 < u_2, s_3 < u_3} W(u_1, s_2, s_3), on
  ``NODES`` + 1 nodes per axis over [-1, 1]. The integral of W(x - y) over a box of y is then
  the sum of F over the box's 2^d corners with signs (as a box's probability from a joint
  distribution function), and its gradient the same sum of G, which is dF/du_k for every
  axis k because W is symmetric under swapping axes. F(u) with any |u_k| >= 1 is the
  clamped value: the kernel has support 1.
- For the half-space s_n > d (a flat wall at distance d), on ``NODES`` + 1 distances in
  [0, 1]: its kernel integral psi(d), the moments T0 = int (grad W) s^T ds along the normal
  (n) and along one tangent (t), and the no-slip moment
  N = int 2 s_n (s . grad W) / (|s|^2 + 0.01) ds of Morris' Laplacian against a velocity
  mirrored into the wall (kapka.sph.viscosity). T0 at d = 0 is -1/2 I (half of
  int (grad W) s^T = -I).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from numba import njit

from ..kernels import kernel_constant, kernel_grad_factor, kernel_w
from ..viscosity import SOFTENING

NODES = 96  # table intervals over [-1, 1] (box tables) or [0, 1] (half-space tables)
FINE = 2  # midpoint samples per table interval in each direction


@njit(cache=True)
def _kernel_grid(a, b, c, sigma, grad):
    """W (or its gradient factor, h = 1) at every point (a_i, b_j, c_k)."""
    out = np.empty((a.shape[0], b.shape[0], c.shape[0]))
    for i in range(a.shape[0]):
        for j in range(b.shape[0]):
            for k in range(c.shape[0]):
                r = np.sqrt(a[i] * a[i] + b[j] * b[j] + c[k] * c[k])
                out[i, j, k] = (
                    kernel_grad_factor(r, 1.0, sigma) if grad else kernel_w(r, 1.0, sigma)
                )
    return out


def _kernel_on(*coords: np.ndarray, grad: bool = False) -> np.ndarray:
    """W (or its gradient factor) at the points of the grid of ``coords`` (h = 1)."""
    d = len(coords)
    padded = list(coords) + [np.zeros(1)] * (3 - d)
    values = _kernel_grid(*padded, kernel_constant(d, 1.0), grad)
    return values.reshape(values.shape[:d])


@lru_cache(maxsize=2)
def box_tables(dimension: int) -> tuple[np.ndarray, np.ndarray]:
    """F and G on (NODES + 1)^d nodes over [-1, 1]^d (float64)."""
    return distribution_tables(dimension, _kernel_on)[:2]


def distribution_tables(dimension: int, values_on) -> tuple[np.ndarray, np.ndarray, float]:
    """F and G of the module docstring for another radial function f of support 1 in place
    of W, ``values_on(*coords)`` its values on the grid of ``coords``, normalised by its
    integral, which comes third."""
    m = NODES * FINE
    step = 2.0 / m
    mid = -1.0 + (np.arange(m) + 0.5) * step
    nodes = np.linspace(-1.0, 1.0, NODES + 1)
    samples = values_on(*([mid] * dimension)) * step**dimension
    for axis in range(dimension):
        np.cumsum(samples, axis=axis, out=samples)
    total = samples[(-1,) * dimension]
    pick = slice(FINE - 1, None, FINE)
    F = np.zeros((NODES + 1,) * dimension)
    F[(slice(1, None),) * dimension] = samples[(pick,) * dimension]
    G = np.zeros((NODES + 1,) * dimension)
    for i, u in enumerate(nodes):
        sl = values_on(np.array([u]), *([mid] * (dimension - 1)))[0] * step ** (dimension - 1)
        for axis in range(dimension - 1):
            np.cumsum(sl, axis=axis, out=sl)
        G[(i,) + (slice(1, None),) * (dimension - 1)] = sl[(pick,) * (dimension - 1)]
    return F / total, G / total, float(total)


@lru_cache(maxsize=2)
def half_space_tables(dimension: int) -> np.ndarray:
    """Rows psi, T0_n, T0_t, N of the half-space s_n > d, at d = k / NODES."""
    m = NODES * FINE
    step = 1.0 / m
    normal = (np.arange(m) + 0.5) * step  # s_n in (0, 1)
    if dimension == 3:  # the tangent plane in polar coordinates: ds_t = 2 pi rho d rho
        radial = (np.arange(m) + 0.5) * step
        weight = 2.0 * np.pi * radial * step * step
        tangent2 = 0.5 * radial**2  # the mean of s_t1^2 over a circle of radius rho
    else:
        radial = -1.0 + (np.arange(2 * m) + 0.5) * step
        weight = np.full(2 * m, step * step)
        tangent2 = radial**2
    sn2 = (normal**2)[:, None]
    r2 = sn2 + (radial**2)[None, :]
    w = _kernel_on(normal, radial)
    g = _kernel_on(normal, radial, grad=True)
    no_slip = 2.0 * normal[:, None] * g * r2 / (r2 + SOFTENING)
    integrands = [w, g * sn2, g * tangent2[None, :], no_slip]
    rows = np.zeros((len(integrands), NODES + 1))
    for row, f in zip(rows, integrands, strict=True):
        per_layer = (f * weight[None, :]).sum(axis=1)  # integral over the tangent plane
        row[:NODES] = np.cumsum(per_layer[::-1])[::-1][::FINE]  # from s_n = d up to 1
    return rows / (2.0 * rows[0, 0])  # the whole kernel (twice psi(0)) integrates to 1
