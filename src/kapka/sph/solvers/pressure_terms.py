"""Pair sums shared by the incompressible solvers (DFSPH, IISPH).

Once a step, :func:`density_and_factor` computes the densities, the factor alpha and stores
the boundary's sum_b V_b grad W_ib; every solver iteration then runs two sums over the
neighbour lists (volumes V_j = m_j / rho0), each recomputing V_j grad W_ij from the positions:

- :func:`velocity_divergence`: D(rho/rho0)/Dt = sum_j V_j (v_i - v_j) . grad W_ij
  + 2 v_i . sum_b V_b grad W_ib (Koschier et al. 2019, Eq. 20 with Akinci's boundary);
- :func:`apply_kappa`: the symmetric pressure-like gradient
  v_i -= dt (sum_j V_j (kappa_i + kappa_j) grad W_ij + 2 kappa_i sum_b V_b grad W_ib)
  (Bender & Koschier 2017, Eq. 11; Akinci et al. 2012, Eq. 10).

The wall is i's mirror image (mirror ghosts: Colagrossi & Landrini 2003, J. Comput. Phys.
191): its pressure is i's, kappa_b = kappa_i, and its normal velocity is i's reversed, so the
wall counts twice (``MIRROR``, folded into the stored wall gradient 2 sum_b V_b grad W_ib) in
the push and in the divergence alike; the divergence stays minus the transpose of the
gradient, and the pressure system D G of the solvers symmetric. The walls' hydrostatic head
is a fixed push among the non-pressure forces (kapka.sph.solvers.base). Pushing with the
particle's own kappa alone (SPlisHSPlasH's walls, Akinci et al. 2012) cannot hold the first
layer of a resting column up at its hydrostatic pressure: the fluid above pushes it down with
twice what the wall pushes up, so it sinks towards the wall until the wall's gradient has
grown enough, and its pressure reads what that compression needs (50-71% above
rho0 g (H - y) in the columns of ``kapka validate``).

The pair sums of the iterations read each pair's gradient factor g_ij = V_j dW/dr / r_ij (grad
W_ij = g_ij x_ij, Koschier et al. 2019, Eq. 4) from ``pair_grad``, which
:func:`density_and_factor` fills as it computes them, and x_ij from the positions, which sit in
cache after the sort. On the built-in dam_break at 98k particles in its flow (2 cores, medians
of 30) the divergence sum took 5.6 ms so against 9.4 ms recomputing the kernel, the kappa push
3.9 against 7.1 ms; the DFSPH pressure solve of SPlisHSPlasH's 100k dam break took 7.8 s
instead of 16.5 s. The factors are float64, 8 bytes a listed pair, as the kernel computes them:
stored in float32 they were faster in one measurement (4.7 and 3.6 ms) and not in a later one
(3.18 against 3.20 ms at 91k in the flow), and the resting columns they seemed to move past
their limits are chaotic within that much (manual section 8, the hydrostatic paragraph).
Storing the whole gradient (three floats a pair) had been slower than recomputing it (6.1
against 4.8 ms on SPlisHSPlasH's 100k dam break).
"""

import math

from numba import njit, prange

from ..kernels import kernel_grad_factor, kernel_w
from ..periodic import nearest_image
from ..targets import two_targets

MIRROR = 2.0  # the wall's share of the pressure terms: i and its mirror image (module docstring)


@njit(cache=True, fastmath=True, inline="always")
def density_and_factor_of(
    i, x, nbr, count, wall_sum, wall_grad_sum, wall_count, mat, rho_ratio, alpha, pair_grad,
    wall_grad
):  # fmt: skip
    """In one pass over the neighbours: rho_i / rho0 by summation, the pairs' gradient factors
    pair_grad[i, k] = V_j dW/dr / r_ij, the wall's gradient w_i = 2 sum_b V_b grad W_ib of the
    pressure terms (wall_grad[i], from ``wall_grad_sum``; the boundary's sums are read where
    ``wall_count`` > 0, zero elsewhere) and the DFSPH factor alpha_i = 1 / (|sum_j V_j grad
    W_ij + w_i|^2 + sum_j |V_j grad W_ij|^2) (Bender & Koschier 2017, Eq. 12, the wall in the
    first sum only): i's density response to its own kappa."""
    volume, inv_h, sigma = mat.mass / mat.rest_density, 1.0 / mat.h, mat.sigma
    xi0, xi1, xi2 = x[i, 0], x[i, 1], x[i, 2]
    ratio = 0.0
    g0 = 0.0
    g1 = 0.0
    g2 = 0.0
    squares = 0.0
    for k in range(count[i]):
        j = nbr[i, k]
        d0, d1, d2 = nearest_image(xi0 - x[j, 0], xi1 - x[j, 1], xi2 - x[j, 2], mat)
        r = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        ratio += volume * kernel_w(r, inv_h, sigma)
        g = volume * kernel_grad_factor(r, inv_h, sigma)
        pair_grad[i, k] = g
        g0 += g * d0
        g1 += g * d1
        g2 += g * d2
        squares += g * g * (d0 * d0 + d1 * d1 + d2 * d2)
    w0 = 0.0
    w1 = 0.0
    w2 = 0.0
    if wall_count[i] > 0:
        w0 = MIRROR * wall_grad_sum[i, 0]
        w1 = MIRROR * wall_grad_sum[i, 1]
        w2 = MIRROR * wall_grad_sum[i, 2]
        ratio += wall_sum[i]
    wall_grad[i, 0] = w0
    wall_grad[i, 1] = w1
    wall_grad[i, 2] = w2
    rho_ratio[i] = ratio
    g0 += w0
    g1 += w1
    g2 += w2
    denominator = g0 * g0 + g1 * g1 + g2 * g2 + squares
    alpha[i] = 1.0 / denominator if denominator > 1e-9 else 0.0


@two_targets(density_and_factor_of)
@njit(cache=True, parallel=True, fastmath=True)
def density_and_factor(
    x, nbr, count, wall_sum, wall_grad_sum, wall_count, mat, rho_ratio, alpha, pair_grad,
    wall_grad
):  # fmt: skip
    """:func:`density_and_factor_of` every particle."""
    for i in prange(x.shape[0]):
        density_and_factor_of(
            i, x, nbr, count, wall_sum, wall_grad_sum, wall_count, mat, rho_ratio, alpha,
            pair_grad, wall_grad
        )  # fmt: skip


@njit(cache=True, fastmath=True, inline="always")
def divergence_at(i, v, x, nbr, count, mat, pair_grad, wall_grad):
    """D(rho_i/rho0)/Dt = sum_j V_j (v_i - v_j) . grad W_ij + v_i . w_i (the pairs' gradient
    factors and w_i, the wall's gradient, stored by :func:`density_and_factor`)."""
    xi0, xi1, xi2 = x[i, 0], x[i, 1], x[i, 2]
    vi0, vi1, vi2 = v[i, 0], v[i, 1], v[i, 2]
    total = vi0 * wall_grad[i, 0] + vi1 * wall_grad[i, 1] + vi2 * wall_grad[i, 2]
    for k in range(count[i]):
        j = nbr[i, k]
        d0, d1, d2 = nearest_image(xi0 - x[j, 0], xi1 - x[j, 1], xi2 - x[j, 2], mat)
        g = pair_grad[i, k]
        total += g * (d0 * (vi0 - v[j, 0]) + d1 * (vi1 - v[j, 1]) + d2 * (vi2 - v[j, 2]))
    return total


@njit(cache=True, fastmath=True, inline="always")
def divergence_into(i, v, x, nbr, count, mat, pair_grad, wall_grad, out):
    out[i] = divergence_at(i, v, x, nbr, count, mat, pair_grad, wall_grad)


@two_targets(divergence_into)
@njit(cache=True, parallel=True, fastmath=True)
def velocity_divergence(v, x, nbr, count, mat, pair_grad, wall_grad, out):
    """out_i = D(rho_i/rho0)/Dt of every particle (:func:`divergence_at`)."""
    for i in prange(v.shape[0]):
        divergence_into(i, v, x, nbr, count, mat, pair_grad, wall_grad, out)


@njit(cache=True, fastmath=True, inline="always")
def apply_kappa_of(i, v, x, nbr, count, mat, pair_grad, wall_grad, kappa, dt):
    """v_i -= dt (sum_j (kappa_i + kappa_j) V_j grad W_ij + kappa_i w_i) of particle i."""
    xi0, xi1, xi2 = x[i, 0], x[i, 1], x[i, 2]
    ki = kappa[i]
    a0 = ki * wall_grad[i, 0]
    a1 = ki * wall_grad[i, 1]
    a2 = ki * wall_grad[i, 2]
    for k in range(count[i]):
        j = nbr[i, k]
        d0, d1, d2 = nearest_image(xi0 - x[j, 0], xi1 - x[j, 1], xi2 - x[j, 2], mat)
        s = (ki + kappa[j]) * pair_grad[i, k]
        a0 += s * d0
        a1 += s * d1
        a2 += s * d2
    v[i, 0] -= dt * a0
    v[i, 1] -= dt * a1
    v[i, 2] -= dt * a2


@two_targets(apply_kappa_of)
@njit(cache=True, parallel=True, fastmath=True)
def apply_kappa(v, x, nbr, count, mat, pair_grad, wall_grad, kappa, dt):
    """:func:`apply_kappa_of` every particle (it reads x and kappa only: no race on v)."""
    for i in prange(v.shape[0]):
        apply_kappa_of(i, v, x, nbr, count, mat, pair_grad, wall_grad, kappa, dt)
