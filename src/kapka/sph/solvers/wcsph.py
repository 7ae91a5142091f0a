"""Weakly compressible SPH (Becker & Teschner 2007; Koschier et al. 2019, Sec. 4).

Two passes a step, both over the neighbour lists:

1. density by summation (kapka.sph.density), or with ``wcsph.density_diffusion`` > 0 by the
   continuity equation with density diffusion (kapka.sph.density_diffusion), then the equation
   of state
   p_i = k (rho_i / rho0 - 1) (Desbrun & Cani 1996) or p_i = k ((rho_i / rho0)^gamma - 1)
   (Tait, Becker & Teschner 2007 Eq. 7), clamped at zero so a free surface does not pull
   particles together;
2. accelerations (kapka.sph.forces): the symmetric pressure gradient, the boundary's push and
   friction, Morris et al. 1997 viscosity, Monaghan 1992 artificial viscosity, the surface
   tension (kapka.sph.surface_tension) and gravity;

then the acoustic CFL step and symplectic Euler. The stiffness k and the EOS are the fluid's
(``fluid.stiffness``, ``fluid.eos``); the artificial viscosity's alpha is WCSPH's one setting
(``wcsph.artificial_viscosity``, kapka.sph.artificial_viscosity).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from ..array_ops import add_scaled, add_scaled_values
from ..density import density_at
from ..density_diffusion import coefficient, density_rates, fluid_shares, total_densities
from ..material import Material
from ..setting import setting
from ..targets import empty, two_targets
from ..time_step import symplectic_euler
from .base import Solver


@dataclass
class WCSPHSettings:
    """The dissipation of the weakly compressible solver."""

    artificial_viscosity: float = setting(
        0.02,
        "",
        "alpha of Monaghan 1992 artificial viscosity (0 = none; without it a fluid of "
        "viscosity 0 gains energy)",
        low=0.0,
        high=1.0,
    )
    density_diffusion: float = setting(
        0.0,
        "",
        "delta of the density diffusion of Molteni & Colagrossi 2009 with the hydrostatic "
        "correction of Fourtakas et al. 2019 (DualSPHysics: 0.1); above 0 the density follows "
        "the continuity equation instead of the summation, which removes the odd-even pressure "
        "staircase of a resting 2D column (kapka.sph.density_diffusion)",
        low=0.0,
        high=1.0,
    )


@njit(cache=True, fastmath=True, inline="always")
def pressure_from_density(rho, mat):
    """The equation of state, clamped at zero."""
    ratio = rho / mat.rest_density
    if mat.exponent == 1.0:
        p = mat.stiffness * (ratio - 1.0)
    else:
        p = mat.stiffness * (ratio**mat.exponent - 1.0)
    return max(p, 0.0)


def eos_energy(rho, mat) -> float:
    """The compression energy sum_i m e(rho_i) (J) of the EOS, e = int_rho0^rho p / rho'^2
    drho' per unit mass, with s = rho / rho0 >= 1 (zero below, where p is clamped):
    (k / rho0) (ln s + 1/s - 1) for the linear EOS, (k / rho0) ((s^(gamma-1) - 1) / (gamma - 1)
    + 1/s - 1) for Tait."""
    s = np.maximum(np.asarray(rho, np.float64) / mat.rest_density, 1.0)
    gamma = mat.exponent
    growth = np.log(s) if gamma == 1.0 else (s ** (gamma - 1.0) - 1.0) / (gamma - 1.0)
    e = mat.stiffness / mat.rest_density * (growth + 1.0 / s - 1.0)
    return mat.mass * float(e.sum())


@njit(cache=True, fastmath=True, inline="always")
def density_and_pressure_of(i, x, nbr, count, wall_sum, wall_count, mat, rho, p):
    """Summation density (fluid and wall) and EOS pressure of fluid particle i."""
    density = density_at(i, x, nbr, count, wall_sum, wall_count, mat)
    rho[i] = density
    p[i] = pressure_from_density(density, mat)


@njit(cache=True, fastmath=True, inline="always")
def pressure_of(i, rho, mat, p):
    """The EOS pressure of fluid particle i from its density."""
    p[i] = pressure_from_density(rho[i], mat)


@two_targets(pressure_of)
@njit(cache=True, parallel=True, fastmath=True)
def pressures(rho, mat, p):
    """:func:`pressure_of` every fluid particle."""
    for i in prange(rho.shape[0]):
        pressure_of(i, rho, mat, p)


@two_targets(density_and_pressure_of)
@njit(cache=True, parallel=True, fastmath=True)
def density_and_pressure(x, nbr, count, wall_sum, wall_count, mat, rho, p):
    """Summation density and EOS pressure of every fluid particle."""
    for i in prange(x.shape[0]):
        density_and_pressure_of(i, x, nbr, count, wall_sum, wall_count, mat, rho, p)


def sound_speed(fluid) -> float:
    """The EOS's speed of sound sqrt(k gamma / rho0) (gamma = 1 for the linear EOS)."""
    exponent = fluid.tait_exponent if fluid.eos == "tait" else 1.0
    return math.sqrt(fluid.stiffness * exponent / fluid.rest_density)


class WCSPH(Solver):
    """The seed's solver: state equation pressure, small acoustic time steps."""

    name = "wcsph"
    title = "Becker & Teschner 2007"
    Settings = WCSPHSettings
    couples_bodies = True  # the fluid's own wall forces act back on the bodies, step for step
    # its acoustic step moves a particle a few hundredths of h: a full neighbour search every
    # few steps only (kapka.sph.verlet)
    neighbour_skin = 0.1
    # with density diffusion: the fluid's share of each density, which the continuity
    # equation carries from step to step (empty under summation density)
    carried = ("fluid_density",)

    def __init__(self, sim, settings: WCSPHSettings | None = None):
        settings = settings or WCSPHSettings()
        super().__init__(sim, settings)
        self.sound_speed = sound_speed(sim.scene.fluid)
        self.carried = self.carried_under(settings)
        self.fluid_density = np.zeros(0, np.float32)
        alpha_c_h = settings.artificial_viscosity * self.sound_speed * sim.h
        sim.material = sim.material._replace(artificial_viscosity=alpha_c_h)

    @classmethod
    def carried_under(cls, settings) -> tuple[str, ...]:
        """The fluid's densities only where the continuity equation carries them."""
        diffusion = (settings or WCSPHSettings()).density_diffusion
        return cls.carried if diffusion > 0.0 else ()

    def initial_density(self, mat: Material) -> None:
        self.fluid_density = np.zeros(0, np.float32)
        self._density_and_pressure(mat)

    def _density_and_pressure(self, mat: Material) -> None:
        sim = self.sim
        wall_sum = self.buffer("wall_sum", (sim.particle_count,))
        sim.boundary.volume_sums(sim.x, wall_sum)
        wall_count = sim.boundary.count
        fluid = self.fluid_density
        if self.settings.density_diffusion == 0.0:
            args = (sim.x, sim.nbr, sim.count, wall_sum, wall_count, mat)
            density_and_pressure(*args, sim.rho, sim.p)
            return
        if fluid.shape[0] != sim.particle_count:  # the continuity's first step: the summation
            fluid = self.fluid_density = empty(sim.particle_count, np.float32, like=sim.x)
            fluid_shares(sim.x, sim.nbr, sim.count, wall_sum, wall_count, mat, fluid)
        # the floor of total_densities starts an inlet's particles (carried arrays grow with
        # zeros) at rho0
        total_densities(fluid, wall_sum, wall_count, mat, sim.rho)
        pressures(sim.rho, mat, sim.p)

    def step(self, mat: Material, max_dt: float | None) -> float:
        sim = self.sim
        t = time.perf_counter()
        self._density_and_pressure(mat)
        t = sim.phase("density", t)
        self.density_error = sim.check_density()
        self.accelerations(mat, with_pressure=True)
        t = sim.phase("forces", t)
        dt = sim.time_step(self.sound_speed, max_dt)
        if self.settings.density_diffusion == 0.0:
            symplectic_euler(sim.x, sim.v, sim.a, dt)
        else:  # the density's rate with the new velocities at the old positions
            add_scaled(sim.v, sim.a, dt)
            rate = self.buffer("density_rate", (sim.particle_count,))
            c = self.sound_speed
            diffusion = coefficient(self.settings.density_diffusion, sim.h, c)
            args = (sim.nbr, sim.count, mat, diffusion, 1.0 / (c * c), rate)
            density_rates(sim.x, sim.v, sim.rho, *args)
            add_scaled(sim.x, sim.v, dt)
            add_scaled_values(self.fluid_density, rate, dt)
        sim.phase("integrate", t)
        return dt

    def internal_energy(self) -> float:
        """The EOS's compression energy of the current densities (J)."""
        return eos_energy(self.sim.rho, self.sim.material)

    def speed_limit(self) -> tuple[float, str]:
        """Ten times the speed of sound: no sound WCSPH flow comes near it."""
        return 10.0 * self.sound_speed, (f"ten times the speed of sound {self.sound_speed:.3g} m/s")

    def likely_cause(self, trouble: str) -> str:
        if trouble == "compression":
            return (
                f"fluid.stiffness = {self.sim.scene.fluid.stiffness:g} Pa is too low for this "
                "flow; try k >= rho0 (10 v_max)^2"
            )
        if trouble == "energy":
            alpha = self.settings.artificial_viscosity
            return (
                f"too little dissipation for this flow: raise wcsph.artificial_viscosity "
                f"(now {alpha:g}) or fluid.viscosity"
            )
        return "fluid.stiffness is too low or the time step too large"
