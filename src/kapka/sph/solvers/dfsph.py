"""Divergence-free SPH (Bender & Koschier 2015, SCA; 2017, IEEE TVCG 23(3)).

Two pressure solvers per step keep the fluid incompressible at time steps many times those of
WCSPH (2017, Algorithm 2, in SPlisHSPlasH's order):

1. with the positions of the step, the densities rho_i and the factor
   alpha_i = 1 / (|sum_j V_j grad W_ij|^2 + sum_j |V_j grad W_ij|^2)  (2017, Eq. 12,
   volumes V_j = m_j / rho0, the mirrored wall's 2 sum_b V_b grad W_ib in the first sum
   only);
2. the divergence solver drives D rho / Dt to zero (2017, Eq. 15-17);
3. non-pressure forces, the CFL time step, v* = v + dt a;
4. the density solver drives the predicted density rho* = rho + dt D rho / Dt to rho0
   (2017, Eq. 9-11);
5. x += dt v*.

Both solvers are Jacobi iterations on a pressure-like field kappa (m^2/s^2) whose velocity
correction is v_i -= dt (sum_j V_j (kappa_i + kappa_j) grad W_ij + 2 kappa_i sum_b V_b grad
W_ib), stopped once the average error is below the tolerance (at least ``MIN_ITERATIONS``).
kappa is kept non-negative (a projected Jacobi iteration, so that a free surface never pulls).
``dfsph.linear_solver = "mprgp"`` solves the same bound-constrained systems by projected
conjugate gradients instead (kapka.sph.solvers.mprgp).
The walls are the fluid's mirror image with WCSPH's hydrostatic head, as IISPH's
(kapka.sph.solvers.pressure_terms): with the particle's own kappa alone (SPlisHSPlasH's walls)
the floor layer of a resting column sank towards the wall and read 50-71% above rho0 g (H - y).

Each solver starts from its kappa of the last step (2017, Sec. 4.3), scaled to the new step as
SPlisHSPlasH scales it, by (dt_last / dt)^2 (the divergence solver's by dt_last / dt): the part
of kappa that removes a density error moves the particles by dt^2 kappa in one step, and
carried unscaled into a step 1.5 times longer (the growth after a rejected step) it moved a
resting column 2.25 times too far. The density solver carries ``dfsph.warm_start`` = half of
it, as IISPH does (Ihmsen et al. 2014, Sec. 3.3): carried whole, the push that removed the last
step's density error pushes again, a restoring force one step late, and the mirrored resting
column bounced (the kappa of its bottom quarter swinging between 0.01 and 3 times the
hydrostatic, speeds up to 0.4 m/s, its pressure profile 20% off); started from half, every
solve approaches its kappa from below and the column rests (below 1.4 cm/s, within 1.9% of rho0
g (H - y)). The price is the half rebuilt every step: the 40-layer column takes 82 iterations a
step (10 carried whole), the square column of Martin & Moyce collapsing at a/100 250 (35; up to
514 in its first steps), the 3D dam break of
``kapka validate`` at the 0.01% default 58 (16) and 2.6 times the wall time, SPlisHSPlasH's 30k
dam break at 0.05% 3.2 (2.2). ``dfsph.warm_start`` = 1 carries it whole, for speed where
pressures next to walls and fluid at rest do not matter. Nothing is carried at the free surface
(rho below ``SURFACE`` rho0), where pressure carried into a new configuration threw the fluid
running up the back wall of SPlisHSPlasH's dam break faster than it came. The fluid's pressure
is p_i = rho0 (kappa_i of the density solver + kappa_i of the divergence solver).

When the density solver runs out of iterations the step is rejected and halved (pressure could
not spread through the fluid within one step of this size); afterwards the step grows back by
at most 1.5x a step until the cap passes ``simulation.max_time_step``. The iteration cap is
1000, not SPlisHSPlasH's 100: at 100 the 20-layer 3D column of ``kapka validate --quick``
(about 260 iterations a step) ran into it every step and its steps were halved: 899 steps
and 162,954 iterations (101.7 s) against 509 and 112,089 (75.4 s), its pressures 3.9% off
against 1.55%; a halved step does not spread pressure through a deep column in fewer
iterations.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from ..array_ops import (
    add_scaled,
    add_scaled_values,
    any_positive,
    nonnegative_mean,
    positive_mean,
    scale,
    scaled_sum,
    zero_rows,
    zero_where_below,
)
from ..fields import Field
from ..hydrostatic import SURFACE
from ..material import Material
from ..setting import setting
from ..targets import assign, copy, two_targets
from . import mprgp
from .incompressible import IncompressibleSolver
from .pressure_terms import apply_kappa, divergence_at, velocity_divergence

MIN_ITERATIONS = 2  # as SPlisHSPlasH's minIterations
RELAXATION = 0.5  # Jacobi relaxation omega, as IISPH uses it (Ihmsen et al. 2014, Sec. 3.2)
REJECTED_ERROR = 2.0  # a step whose density error ends above this times max_error is redone
GROWTH = 1.5  # after a rejection the step grows by at most this factor a step
SMALLEST_STEP = 1e-3  # of simulation.max_time_step: below it a step is accepted as it is


@dataclass
class DFSPHSettings:
    """Tolerances of the divergence-free solver (Bender & Koschier 2015)."""

    max_error: float = setting(
        1e-4,
        "",
        "density solver: average density error to reach (1e-4 = 0.01%)",
        low=0.0,
        low_open=True,
    )
    max_divergence_error: float = setting(
        1e-3,
        "",
        "divergence solver: average density change per step to reach (1e-3 = 0.1%)",
        low=0.0,
        low_open=True,
    )
    max_iterations: int = setting(
        1000, "", "iterations at most, per solver and step (section 4: why so many)", low=1
    )
    divergence_solver: bool = setting(True, "", "run the divergence solver")
    linear_solver: str = setting(
        "jacobi",
        "",
        "how both solvers iterate: jacobi (relaxed, projected Jacobi) or mprgp (projected "
        "conjugate gradients, kapka.sph.solvers.mprgp: about half the passes in a flow at "
        "tight tolerances, but a deep resting column bounces; CPU only)",
        choices=("jacobi", "mprgp"),
    )
    warm_start: float = setting(
        0.5,
        "",
        "share of the last step's kappa the density solver starts from (0.5: pressures that "
        "hold at walls; 1: SPlisHSPlasH's, fewer iterations, a resting fluid bounces)",
        low=0.0,
        high=1.0,
        low_open=True,
    )


@njit(cache=True, fastmath=True, inline="always")
def kappa_step_of(
    i, v, x, nbr, count, mat, pair_grad, wall_grad, rho_ratio, dt, density, fewest, alpha,
    kappa_total, kappa_step, error
):  # fmt: skip
    """One pass of a solver iteration for particle i: its source (the predicted compression
    rho*/rho0 - 1 = rho/rho0 - 1 + dt D(rho/rho0)/Dt for the density solver, the compression
    rate D(rho/rho0)/Dt for the divergence solver, zero for a particle with fewer than
    ``fewest`` neighbours), whose positive part goes to error[i], and the change kappa_step
    of a relaxed, projected Jacobi iteration kappa += RELAXATION source alpha / dt^2 (or /
    dt), kept >= 0 so that a free surface never pulls. kappa_total is left as it is."""
    scale = 1.0 / (dt * dt) if density else 1.0 / dt
    rate = divergence_at(i, v, x, nbr, count, mat, pair_grad, wall_grad)
    if density:
        source = rho_ratio[i] - 1.0 + dt * rate
    else:
        source = rate if count[i] >= fewest else 0.0
    new = max(kappa_total[i] + RELAXATION * source * alpha[i] * scale, 0.0)
    kappa_step[i] = new - kappa_total[i]
    error[i] = max(source, 0.0)


@two_targets(kappa_step_of)
@njit(cache=True, parallel=True, fastmath=True)
def kappa_steps(
    v, x, nbr, count, mat, pair_grad, wall_grad, rho_ratio, dt, density, fewest, alpha,
    kappa_total, kappa_step, error
):  # fmt: skip
    """:func:`kappa_step_of` every particle. The caller averages ``error``: returned as a
    parallel sum it compiled in 2.06-2.16 s instead of 1.71 s (manual section 8, "Start to
    first step")."""
    for i in prange(v.shape[0]):
        kappa_step_of(
            i, v, x, nbr, count, mat, pair_grad, wall_grad, rho_ratio, dt, density, fewest,
            alpha, kappa_total, kappa_step, error
        )  # fmt: skip


class DFSPH(IncompressibleSolver):
    """The two DFSPH solvers and their warm-start state."""

    name = "dfsph"
    title = "Bender & Koschier 2017"
    Settings = DFSPHSettings
    frame_fields = (
        Field("iterations", "float64", 1, "", "density solver iterations per step"),
        Field("divergence_iterations", "float64", 1, "", "divergence solver iterations per step"),
    )
    carried = ("kappa_density", "kappa_divergence")
    state_values = (
        Field("solved_density", "float64", 1, "s", "the step the density kappa was made for"),
        Field("solved_divergence", "float64", 1, "s", "the step the divergence kappa was made for"),
        Field(
            "step_limit", "float64", 1, "s", "step cap while recovering from a rejection (0: none)"
        ),
    )

    def __init__(self, sim, settings: DFSPHSettings):
        super().__init__(sim, settings)
        self.full_neighbourhood = sim.lattice_neighbours  # neighbours (self included) inside
        self.kappa_density = np.zeros(0, np.float32)
        self.kappa_divergence = np.zeros(0, np.float32)
        self.divergence_error = 0.0
        self.solved_at = {True: 0.0, False: 0.0}  # the step each solver's kappa was made for
        self._dt_limit: float | None = None  # step cap while recovering from a rejection

    def state(self) -> dict[str, float]:
        return {
            "solved_density": self.solved_at[True],
            "solved_divergence": self.solved_at[False],
            "step_limit": self._dt_limit or 0.0,
        }

    def restore(self, values: dict[str, float]) -> None:
        self.solved_at = {True: values["solved_density"], False: values["solved_divergence"]}
        self._dt_limit = values["step_limit"] or None

    def start_from(self, pressure: np.ndarray) -> None:
        """The density solver's kappa, such that its first guess is p / rho0; the divergence
        solver's starts at zero."""
        kappa = pressure / (self.settings.warm_start * self.sim.material.rest_density)
        self.kappa_density = kappa.astype(np.float32)
        self.kappa_divergence = np.zeros_like(self.kappa_density)

    def step(self, mat: Material, max_dt: float | None) -> float:
        """Bender & Koschier 2017, Algorithm 2."""
        sim, s = self.sim, self.settings
        t = time.perf_counter()
        self.prepare()
        t = sim.phase("density", t)
        sim.check_density()
        divergence_iterations = 0
        if s.divergence_solver and sim.last_dt > 0:
            divergence_iterations = self.solve_divergence(sim.v, sim.last_dt)
        t = sim.phase("pressure solve", t)
        self.accelerations(mat, with_pressure=False)  # the non-pressure forces
        t = sim.phase("forces", t)
        dt = sim.time_step(0.0, max_dt)
        if self._dt_limit is not None:
            dt = min(dt, self._dt_limit)
        max_step = sim.scene.simulation.max_time_step
        v_start, kappa_start = copy(sim.v), copy(self.kappa_density)
        solved_at = self.solved_at[True]
        while True:
            add_scaled(sim.v, sim.a, dt)
            density_iterations = self.solve_density(sim.v, dt)
            converged = self.density_error <= REJECTED_ERROR * s.max_error
            if converged or dt < SMALLEST_STEP * max_step:
                break
            assign(sim.v, v_start)
            assign(self.kappa_density, kappa_start)
            self.solved_at[True] = solved_at
            dt *= 0.5
        if not converged or self._dt_limit is not None:
            limit = GROWTH * dt
            grown = converged and limit > max_step
            self._dt_limit = None if grown else limit
        scaled_sum(sim.p, self.kappa_density, self.kappa_divergence, mat.rest_density)
        t = sim.phase("pressure solve", t)
        add_scaled(sim.x, sim.v, dt)
        sim.phase("integrate", t)
        self.diagnostics["iterations"] = density_iterations
        self.diagnostics["divergence_iterations"] = divergence_iterations
        return dt

    def solve_divergence(self, v, dt: float) -> int:
        """Make the velocity field divergence-free (error below max_divergence_error / dt)."""
        return self._solve(v, dt, self.kappa_divergence, density=False)

    def solve_density(self, v, dt: float) -> int:
        """Make the predicted density equal to the rest density (error below max_error)."""
        return self._solve(v, dt, self.kappa_density, density=True)

    def _solve(self, v, dt, kappa_total, density: bool) -> int:
        sim = self.sim
        args = self.pair_terms
        n = v.shape[0]
        if n == 0:
            return 0
        # A particle with under half the neighbours of one inside the fluid (spray, thin
        # sheets) has a near-singular alpha; the divergence solver leaves it alone, like
        # SPlisHSPlasH's rule (20 neighbours in 3D, 7 in 2D; here half of the lattice's 27
        # and 9).
        fewest = 0 if density else int(np.ceil(self.full_neighbourhood / 2))
        if not density:
            zero_where_below(kappa_total, sim.count, fewest)
        zero_where_below(kappa_total, self.rho_ratio, SURFACE)  # no pressure at the surface
        if self.solved_at[density] > 0.0:  # kappa for this step's length (module docstring)
            scale(kappa_total, (self.solved_at[density] / dt) ** (2 if density else 1))
        if density:
            scale(kappa_total, self.settings.warm_start)
        self.solved_at[density] = dt
        if any_positive(kappa_total):  # warm start with the last step's pressure
            apply_kappa(v, *args, kappa_total, dt)
        s = self.settings
        tolerance = s.max_error if density else s.max_divergence_error
        if s.linear_solver == "mprgp":
            return self._solve_mprgp(v, dt, kappa_total, density, fewest, tolerance)
        step = self.buffer("kappa_step", (n,), np.float32)
        sources = self.buffer("sources", (n,))
        iterations = 0
        while True:
            kappa_steps(
                v, *args, self.rho_ratio, dt, density, fewest, self.alpha, kappa_total, step,
                sources
            )  # fmt: skip
            error = nonnegative_mean(sources) * (1.0 if density else dt)  # a density error a step
            if (error <= tolerance and iterations >= MIN_ITERATIONS) or (
                iterations >= s.max_iterations
            ):
                break
            apply_kappa(v, *args, step, dt)
            add_scaled_values(kappa_total, step, 1.0)
            iterations += 1
        self._note_error(density, error)
        return iterations

    def _note_error(self, density: bool, error: float) -> None:
        if density:
            self.density_error = error
        else:
            self.divergence_error = error

    def _solve_mprgp(self, v, dt, kappa_total, density, fewest, tolerance) -> int:
        """The solve of :meth:`_solve` by projected conjugate gradients (kapka.sph.solvers.
        mprgp): L d = c dt (-D (-dt G d)) with c = dt for the density solver, 1 for the
        divergence solver, rows of particles under ``fewest`` neighbours left out."""
        args, n = self.pair_terms, v.shape[0]
        rate = self.buffer("rate", (n,), np.float32)
        change = self.buffer("velocity_change", (n, 3), np.float32)
        rows = self.sim.count >= fewest
        c = dt if density else 1.0

        def operator(direction):
            zero_rows(change)
            apply_kappa(change, *args, direction.astype(np.float32), dt)
            velocity_divergence(change, *args, rate)
            return change, np.where(rows, -c * rate.astype(np.float64), 0.0)

        velocity_divergence(v, *args, rate)
        r = rate.astype(np.float64) * c + (self.rho_ratio - 1.0 if density else 0.0)
        r[~rows] = 0.0
        per_step = 1.0 if density else dt  # the divergence error as a density error per step
        kappa = kappa_total.astype(np.float64)
        iterations, error = mprgp.solve(
            v,
            kappa,
            r,
            np.where(rows, self.alpha / (c * dt), 0.0),
            operator,
            lambda r: positive_mean(r) * per_step,
            tolerance,
            MIN_ITERATIONS,
            self.settings.max_iterations,
            RELAXATION,
        )
        kappa_total[:] = kappa
        self._note_error(density, error)
        return iterations
