"""Continuity density with density diffusion, the delta-SPH of DualSPHysics (WCSPH's
``wcsph.density_diffusion``):

    d rho_i / dt = sum_j m_j v_ij . grad W_ij                      (continuity; Monaghan 1992)
                 + delta h_s c sum_j V_j psi_ij . grad W_ij,        (Molteni & Colagrossi 2009)
    psi_ij = 2 (rho_j - rho_i - rho^H_ji) x_ji / |x_ij|^2,
    rho^H_ji = rho0 g . x_ji / c^2                      (Fourtakas et al. 2019, Eq. 11-12)

with x_ji = x_j - x_i, V_j = m / rho_j, c the EOS's speed of sound and h_s = h / 2 the
smoothing length (kapka's h is the support radius; delta = 0.1 is DualSPHysics' default).
rho^H_ji is the density difference of the hydrostatic column between j and i under the linear
EOS (under Tait's, its linearisation at rho0, within the 1% compression of WCSPH), so the
diffusion smooths what departs from hydrostatics and leaves a resting column alone. The sums
run over the fluid; the walls' share of the density stays the summation's (kapka.sph.boundary),
the fluid's is the integral of the first line, held where it would take the total below rho0:
a liquid does not rarefy, and the EOS gives no pressure below rho0 anyway. Without that floor
a jet's density kept falling as it spread (600 kg/m^3 in the spray of a dam break), so that the
wall's share could not lift it back above rho0 and no pressure pushed it off the wall: the
walls' contact stopped 46,279 particles in the first 0.6 s of the 2D dam break at a/50 without
fluid viscosity, 2,630 with the floor (summation density: 26,878).

Why: summation density ties the pressure to the particles' arrangement. At h = 2 spacings a
layer's pressure gradient sees only the layers next to it, so odd and even layers of a resting
2D column hold pressures at different offsets, a staircase whose amplitude grows with
resolution (3.1% of rho0 g H at 40 layers, 3.8% at 80). The diffusion term is a Laplacian of
the density, largest for exactly that alternating mode, and removes it (manual section 8).
The pair term is antisymmetric in i and j, so sum_i V_i (d rho_i / dt) of the diffusion is zero.
"""

import math

import numpy as np
from numba import njit, prange

from .density import density_at
from .kernels import kernel_grad_factor
from .periodic import nearest_image
from .targets import two_targets


def coefficient(delta: float, h: float, sound_speed: float) -> float:
    """delta h_s c of the module docstring, h_s = h / 2 (h: kapka's support radius)."""
    return delta * 0.5 * h * sound_speed


@njit(cache=True, fastmath=True, inline="always")
def density_rate_of(i, x, v, rho, nbr, count, mat, coefficient, inverse_c2, out):
    """d rho_i / dt of the module docstring into ``out[i]`` (``coefficient`` = delta h_s c,
    ``inverse_c2`` = 1 / c^2)."""
    inv_h = 1.0 / mat.h
    m = mat.mass
    hydrostatic = mat.rest_density * inverse_c2
    xi0, xi1, xi2 = x[i, 0], x[i, 1], x[i, 2]
    vi0, vi1, vi2 = v[i, 0], v[i, 1], v[i, 2]
    rho_i = rho[i]
    flow = 0.0
    diffusion = 0.0
    for k in range(count[i]):
        j = nbr[i, k]
        d0, d1, d2 = nearest_image(xi0 - x[j, 0], xi1 - x[j, 1], xi2 - x[j, 2], mat)
        g = kernel_grad_factor(math.sqrt(d0 * d0 + d1 * d1 + d2 * d2), inv_h, mat.sigma)
        flow += g * ((vi0 - v[j, 0]) * d0 + (vi1 - v[j, 1]) * d1 + (vi2 - v[j, 2]) * d2)
        # rho^H_ji = rho0 g . (x_j - x_i) / c^2, and psi_ij . grad W_ij = -2 g (rho_j - ...)
        head = -hydrostatic * (mat.gravity_x * d0 + mat.gravity_y * d1 + mat.gravity_z * d2)
        diffusion -= 2.0 * g * (rho[j] - rho_i - head) / rho[j]
    out[i] = m * (flow + coefficient * diffusion)


@two_targets(density_rate_of)
@njit(cache=True, parallel=True, fastmath=True)
def density_rates(x, v, rho, nbr, count, mat, coefficient, inverse_c2, out):
    """:func:`density_rate_of` every fluid particle."""
    for i in prange(x.shape[0]):
        density_rate_of(i, x, v, rho, nbr, count, mat, coefficient, inverse_c2, out)


@njit(cache=True, fastmath=True, inline="always")
def fluid_share_of(i, x, nbr, count, wall_sum, wall_count, mat, fluid):
    """The fluid's share of particle i's summation density, rho_i - rho0 sum_b V_b W_ib, into
    ``fluid[i]``: where the continuity equation starts a run."""
    total = np.float32(density_at(i, x, nbr, count, wall_sum, wall_count, mat))
    fluid[i] = total - mat.rest_density * wall_sum[i] if wall_count[i] > 0 else total


@two_targets(fluid_share_of)
@njit(cache=True, fastmath=True)
def fluid_shares(x, nbr, count, wall_sum, wall_count, mat, fluid):
    """:func:`fluid_share_of` every fluid particle. One thread on the CPU: it runs once, at
    the start of a run, where two threads would cost the first run's compilation about 0.5 s
    more than they save (manual section 8, "Start to first step")."""
    for i in range(x.shape[0]):
        fluid_share_of(i, x, nbr, count, wall_sum, wall_count, mat, fluid)


@njit(cache=True, fastmath=True, inline="always")
def total_density_of(i, fluid, wall_sum, wall_count, mat, rho):
    """rho_i = the fluid's share ``fluid[i]`` plus rho0 times the walls' volume sum, the
    share raised where the total would be below rho0 (module docstring)."""
    wall = mat.rest_density * wall_sum[i] if wall_count[i] > 0 else 0.0
    fluid[i] = max(fluid[i], mat.rest_density - wall)
    rho[i] = fluid[i] + wall


@two_targets(total_density_of)
@njit(cache=True, parallel=True, fastmath=True)
def total_densities(fluid, wall_sum, wall_count, mat, rho):
    """:func:`total_density_of` every fluid particle."""
    for i in prange(fluid.shape[0]):
        total_density_of(i, fluid, wall_sum, wall_count, mat, rho)
