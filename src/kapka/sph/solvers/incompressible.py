"""What the incompressible solvers (DFSPH, IISPH) share: a tolerance on the average density
error, densities by summation, the factor alpha and the mirrored walls of
kapka.sph.solvers.pressure_terms, non-pressure forces (the walls' hydrostatic head among
them), and time steps limited by the flow's speed alone (no speed of sound)."""

from __future__ import annotations

import math

import numpy as np

from ..array_ops import scaled
from ..hydrostatic import hydrostatic_pressure
from ..material import Material
from ..targets import empty, on_device, zeros
from .base import Solver
from .pressure_terms import density_and_factor

# m^2/s: the least viscosity measured to settle a 2D column 200 particles deep at rest (1e-4
# did not: tests/test_hydrostatic.py)
RESTING_VISCOSITY = 1e-3


class IncompressibleSolver(Solver):
    """Base of DFSPH and IISPH; their settings have ``max_error`` and ``max_iterations``."""

    def __init__(self, sim, settings):
        super().__init__(sim, settings)
        self.rho_ratio = np.zeros(0, np.float32)  # rho_i / rho0
        self.alpha = np.zeros(0, np.float32)
        self.wall_grad = np.empty((0, 3), np.float32)  # 2 sum_b V_b grad W_ib per particle
        self.pair_grad = np.empty((0, 0))  # V_j dW/dr / r of each listed pair

    @classmethod
    def tolerance(cls, settings) -> float:
        return settings.max_error

    def speed_limit(self) -> tuple[float, str]:
        """No speed of sound bounds an incompressible flow: ten times the fastest start (of a
        block or an inlet's jet) plus a fall through the container, sqrt(v0^2 + 2 |g| H), and
        at least 10 m/s."""
        scene = self.sim.scene
        starts = [b.velocity for b in scene.blocks if b.velocity]
        starts += [inlet.velocity for inlet in scene.inlets]
        v0 = max((math.hypot(*velocity) for velocity in starts), default=0.0)
        fall = 2.0 * scene.gravity_size * scene.fall_height()
        limit = 10.0 * max(math.sqrt(v0**2 + fall), 1.0)
        return limit, "ten times what a fall through the container reaches"

    def likely_cause(self, trouble: str) -> str:
        """Below RESTING_VISCOSITY, fluid resting deep below its surface breaks up
        (an odd-even mode the pressure solves do not see: the manual, Choosing parameters)."""
        cause = (
            "the time step is too large for the solver (lower simulation.cfl and "
            f"simulation.max_time_step) or {self.name}.max_iterations too small"
        )
        viscosity = self.sim.scene.fluid.viscosity
        if viscosity < RESTING_VISCOSITY:
            cause = (
                f"too little viscosity for fluid at rest (fluid.viscosity = {viscosity:g}; "
                f"{RESTING_VISCOSITY:g} settles a column 200 particles deep), or {cause}"
            )
        return cause

    def initial_density(self, mat: Material) -> None:
        """Summation densities (by the step's own pass, :meth:`prepare`: a loop of their own
        cost the first run 0.3 s of compilation), and the hydrostatic pressure of the
        fluid resting on a solid (kapka.sph.hydrostatic), from which the first pressure solve
        starts."""
        sim = self.sim
        self.prepare()
        gravity = np.where(sim.period > 0, 0.0, sim.gravity_at(sim.time))  # no head along them
        sim.p[:] = hydrostatic_pressure(
            sim.scene,
            sim.x,
            sim.v,
            sim.rho,
            sim.nbr,
            sim.count,
            gravity,
            sim.diameter,
            mat.rest_density,
        )
        self.start_from(sim.p)

    def start_from(self, pressure: np.ndarray) -> None:
        """Set the carried state so that the first solve starts from ``pressure``."""
        raise NotImplementedError

    def prepare(self) -> None:
        """Densities (into ``sim.rho`` too), factors alpha, the pairs' gradient factors and the
        wall's gradient sums of this step's positions; the carried arrays start at zero for a
        new particle count."""
        sim = self.sim
        n = sim.particle_count
        if self.rho_ratio.shape[0] != n:
            self.rho_ratio = empty(n, np.float32, like=sim.x)
            self.alpha = empty(n, np.float32, like=sim.x)
            self.wall_grad = empty((n, 3), np.float32, like=sim.x)
        for name in self.carried:
            if getattr(self, name).shape[0] != n:
                setattr(self, name, zeros(n, np.float32, like=sim.x))
        self._fit_pair_grad(n)
        wall_sum = self.buffer("wall_sum", (n,))
        wall_grad_sum = self.buffer("wall_grad_sum", (n, 3))
        sim.boundary.volume_and_gradient_sums(sim.x, wall_sum, wall_grad_sum)
        density_and_factor(
            sim.x,
            sim.nbr,
            sim.count,
            wall_sum,
            wall_grad_sum,
            sim.boundary.count,
            sim.material,
            self.rho_ratio,
            self.alpha,
            self.pair_grad,
            self.wall_grad,
        )
        scaled(sim.rho, self.rho_ratio, sim.material.rest_density)

    def _fit_pair_grad(self, n: int) -> None:
        """Make ``pair_grad`` (n, m) as wide as the longest neighbour list so far (on a GPU:
        as the lists, whose counts stay on the device). The lists have room for 64, their
        longest in SPlisHSPlasH's dam break holds 41: DFSPH at 1M particles peaked at 1086 MB
        with the factors as wide as the lists."""
        sim = self.sim
        most = sim.nbr.shape[1] if on_device(sim.count) else int(sim.count.max(initial=0))
        if self.pair_grad.shape[0] != n or self.pair_grad.shape[1] < most:
            self.pair_grad = empty((n, max(most, self.pair_grad.shape[1])), np.float64, like=sim.x)

    @property
    def pair_terms(self) -> tuple:
        """The arguments of velocity_divergence and apply_kappa after the field."""
        sim = self.sim
        return (
            sim.x,
            sim.nbr,
            sim.count,
            sim.material,
            self.pair_grad,
            self.wall_grad,
        )
