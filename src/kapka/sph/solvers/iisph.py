"""Implicit incompressible SPH (Ihmsen, Cornelis, Solenthaler, Horvath and Teschner 2014,
"Implicit incompressible SPH", IEEE TVCG 20(3); in the form of Koschier et al. 2019, Sec. 5.2).

Each step, in the paper's three procedures:

1. predict advection: densities rho_i by summation and the factor alpha_i
   (kapka.sph.solvers.pressure_terms), the non-pressure forces, the
   CFL step and the advected velocity v*_i = v_i + dt a_i, whose predicted density is
   rho*_i / rho0 = rho_i / rho0 + dt (sum_j V_j (v*_i - v*_j) . grad W_ij + 2 v*_i . sum_b V_b
   grad W_ib);
2. pressure solve: the pressure Poisson equation (A p)_i = 1 - rho*_i / rho0 with
   (A p)_i = dt^2 (sum_j V_j (a^p_i - a^p_j) . grad W_ij + 2 a^p_i . sum_b V_b grad W_ib) and
   the pressure acceleration
   a^p_i = -rho0 (sum_j V_j (p_i / rho_i^2 + p_j / rho_j^2) grad W_ij
                  + 2 sum_b V_b p_i / rho_i^2 grad W_ib) + h_i,
   the walls mirroring the fluid (below),
   by relaxed Jacobi iterations p_i <- max(p_i + omega (s_i - (A p)_i) / a_ii, 0) with
   omega = 0.5 (Sec. 3.2) and the diagonal a_ii = -dt^2 rho0 / (rho_i^2 alpha_i), until the
   average predicted compression falls below ``iisph.max_error`` (at least two iterations, as
   the paper's loop), at most ``iisph.max_iterations``; warm start p_i = p_i(t - dt) / 2
   (Sec. 3.3);
3. integration: v = v* + dt a^p, x += dt v.

Unlike DFSPH's kappa, p is a pressure (Pa): the fluid's pressure field is the solution itself.

The walls are the fluid's mirror image (kapka.sph.solvers.pressure_terms): a wall takes the
particle's pressure and its normal velocity reversed, and the hydrostatic head h_i of
WCSPH's walls, p_b - p_i = rho_i g . (x_b - x_i), is a fixed push among the non-pressure
forces (kapka.sph.solvers.base), so a resting column is an equilibrium of the discrete
equations. Measured on the resting columns of ``kapka validate`` (r = 5 mm): the floor layer
69.9% (2D) and 67.7% (3D) above rho0 g (H - y) with the particle's own pressure, 0.6% and
0.7% mirrored (3D at ``iisph.max_error`` = 0.03%); the profile within 2.0% and 1.4%.

The tolerance is SPlisHSPlasH's default, 0.01%, not the paper's 0.1%: a solve that stops at
0.1% ends before the pressure has spread through a deep fluid, and the warm start halves what
it had. The 3D column of ``kapka validate`` (40 layers) then bounces at up to 12 cm/s and its
floor reads 36% below rho0 g H on average over a second; at 0.01% it rests (3 cm/s) within
1.4% (floor probe -0.8%), in five times the wall time. At 0.01% the first steps of a deep
column's collapse take hundreds of iterations (the inviscid 2D dam break at a/100, 200 layers:
184-636 a step in its first 0.1 s), hence a cap of 1000 as DFSPH's: at SPlisHSPlasH's 100 those
solves stopped short and the fluid gained 12% of its energy by t = 0.014 s.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from ..array_ops import add_scaled, affine_sum, positive_mean, scale, zero_rows
from ..fields import Field
from ..material import Material
from ..setting import setting
from ..targets import assign, two_targets
from .incompressible import IncompressibleSolver
from .pressure_terms import apply_kappa, velocity_divergence

RELAXATION = 0.5  # omega of the relaxed Jacobi iteration (Ihmsen et al. 2014, Sec. 3.2)
MIN_ITERATIONS = 2  # the paper's loop runs while the error is too large or l < 2
WARM_START = 0.5  # p^0 = 0.5 p(t - dt) (Sec. 3.3)


@dataclass
class IISPHSettings:
    """Tolerance and iteration bounds of the implicit pressure solver (Ihmsen et al. 2014)."""

    max_error: float = setting(
        1e-4,
        "",
        "average predicted density error to reach (1e-4 = 0.01%, SPlisHSPlasH's default; at "
        "the paper's 0.1% a deep fluid's pressure is not converged)",
        low=0.0,
        low_open=True,
    )
    max_iterations: int = setting(
        1000, "", "pressure solver iterations at most per step (section 4: why so many)", low=2
    )


@njit(cache=True, fastmath=True, inline="always")
def pressure_update_of(i, p, compression, rho_ratio, alpha, scale, rest_density):
    """p_i <- max(p_i + omega e_i rho_i^2 alpha_i / (rho0 dt^2), 0) with e_i the predicted
    compression rho_i/rho0 - 1 after the current pressure: the relaxed Jacobi step
    p_i + omega (s_i - (A p)_i) / a_ii of the module docstring (scale = 1 / dt^2)."""
    rho = rho_ratio[i] * rest_density
    step = RELAXATION * compression[i] * rho * rho * alpha[i] * scale / rest_density
    p[i] = max(p[i] + step, 0.0)


@two_targets(pressure_update_of)
@njit(cache=True, parallel=True, fastmath=True)
def pressure_update(p, compression, rho_ratio, alpha, scale, rest_density):
    """:func:`pressure_update_of` every particle."""
    for i in prange(p.shape[0]):
        pressure_update_of(i, p, compression, rho_ratio, alpha, scale, rest_density)


@njit(cache=True, fastmath=True, inline="always")
def kappa_of_pressure(i, p, rho_ratio, rest_density, out):
    """out_i = rho0 p_i / rho_i^2: the kappa of kapka.sph.solvers.pressure_terms.apply_kappa
    whose gradient is the pressure acceleration."""
    rho = rho_ratio[i] * rest_density
    out[i] = rest_density * p[i] / (rho * rho)


@two_targets(kappa_of_pressure)
@njit(cache=True, parallel=True, fastmath=True)
def pressure_over_density_squared(p, rho_ratio, rest_density, out):
    """:func:`kappa_of_pressure` every particle."""
    for i in prange(p.shape[0]):
        kappa_of_pressure(i, p, rho_ratio, rest_density, out)


class IISPH(IncompressibleSolver):
    """Implicit incompressible SPH: one pressure Poisson solve per step."""

    name = "iisph"
    title = "Ihmsen et al. 2014"
    Settings = IISPHSettings
    frame_fields = (Field("iterations", "float64", 1, "", "pressure solver iterations per step"),)
    carried = ("pressure",)

    def __init__(self, sim, settings: IISPHSettings):
        super().__init__(sim, settings)
        self.pressure = np.zeros(0, np.float32)  # p of the last step, for the warm start

    def start_from(self, pressure: np.ndarray) -> None:
        """The warm start's last pressure, such that its first guess is ``pressure``."""
        self.pressure = (pressure / WARM_START).astype(np.float32)

    def step(self, mat: Material, max_dt: float | None) -> float:
        sim = self.sim
        t = time.perf_counter()
        self.prepare()
        t = sim.phase("density", t)
        sim.check_density()
        self.accelerations(mat, with_pressure=False)  # the non-pressure forces
        t = sim.phase("forces", t)
        dt = sim.time_step(0.0, max_dt)
        add_scaled(sim.v, sim.a, dt)
        iterations, pressure_acceleration = self._solve(dt, mat)
        add_scaled(sim.v, pressure_acceleration, dt)
        assign(sim.p, self.pressure)
        t = sim.phase("pressure solve", t)
        add_scaled(sim.x, sim.v, dt)
        sim.phase("integrate", t)
        self.diagnostics["iterations"] = iterations
        return dt

    def _solve(self, dt, mat) -> tuple[int, np.ndarray]:
        """The relaxed Jacobi iterations; returns them and the final pressure acceleration."""
        sim, s = self.sim, self.settings
        n, rho_ratio, args = sim.particle_count, self.rho_ratio, self.pair_terms
        divergence = self.buffer("divergence", (n,), np.float32)
        velocity_divergence(sim.v, *args, divergence)
        advected = self.buffer("advected", (n,))  # rho*/rho0 - 1 without pressure
        affine_sum(advected, rho_ratio, divergence, dt, -1.0)
        compression = self.buffer("compression", (n,))
        p = self.pressure
        scale(p, WARM_START)
        kappa = self.buffer("kappa", (n,), np.float32)
        acceleration = self.buffer("pressure_acceleration", (n, 3), np.float32)
        iterations = 0
        while True:
            pressure_over_density_squared(p, rho_ratio, mat.rest_density, kappa)
            zero_rows(acceleration)
            apply_kappa(acceleration, *args, kappa, 1.0)  # a^p = -(gradient of kappa)
            velocity_divergence(acceleration, *args, divergence)
            # rho/rho0 - 1 with this pressure
            affine_sum(compression, advected, divergence, dt * dt, 0.0)
            error = positive_mean(compression) if n else 0.0
            if (error <= s.max_error and iterations >= MIN_ITERATIONS) or (
                iterations >= s.max_iterations
            ):
                break
            pressure_update(
                p, compression, rho_ratio, self.alpha, 1.0 / (dt * dt), mat.rest_density
            )
            iterations += 1
        self.density_error = error
        return iterations, acceleration
