"""The simulation loop: particles from a scene, one step at a time, frames out.

Data flows one way: a :class:`~kapka.scene.Scene` builds a :class:`Simulation`; ``run`` steps
it and hands every output frame to callbacks (recorder, progress bar, GUI). No I/O here.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from .scene import Scene
from .sph import boundary, probes, wcsph
from .sph.dfsph import DFSPH
from .sph.grid import CELLS_PER_SUPPORT, GridGeometry, NeighbourSearch, gather_rows
from .sph.kernels import cubic_w, kernel_constant
from .sph.time_step import max_norms, stable_time_step, symplectic_euler

PHASES = ("neighbours", "density", "forces", "pressure solve", "integrate")
DFSPH_UNSTABLE = (  # the likely cause of a DFSPH run going unstable
    "the time step is too large for the solver (lower simulation.cfl) or "
    "dfsph.max_iterations too small"
)


class SimulationBlowup(RuntimeError):
    """The run became unstable; the message names the step, time and likely cause."""


@dataclass
class Frame:
    """One output frame; particle arrays are in particle-id order, with d components."""

    index: int
    time: float
    step: int
    ids: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    density: np.ndarray
    pressure: np.ndarray | None = None
    # solver figures averaged over the steps since the previous frame
    iterations: float = 0.0  # DFSPH density solver iterations per step
    divergence_iterations: float = 0.0  # DFSPH divergence solver iterations per step
    density_error: float = 0.0  # average density error (rho - rho0)/rho0 per step
    probes: np.ndarray | None = None  # one value per scene probe (Pa or m)


@dataclass
class RunStats:
    """What a run did, for the summary line and the recording."""

    particles: int = 0
    boundary_particles: int = 0
    steps: int = 0
    frames: int = 0
    simulated_time: float = 0.0
    wall_time: float = 0.0
    particles_lost: int = 0
    max_density_error: float = 0.0  # largest (rho_i - rho0)/rho0 of any particle at any step
    max_mean_density_error: float = 0.0  # largest average compression over the steps
    phase_time: dict = field(default_factory=lambda: dict.fromkeys(PHASES, 0.0))
    status: str = "running"  # running | completed | stopped | failed
    message: str = ""

    @property
    def particle_steps_per_second(self) -> float:
        return self.particles * self.steps / self.wall_time if self.wall_time > 0 else 0.0


def lattice(lower, upper, spacing: float, count=None) -> np.ndarray:
    """Points at the centres of the whole lattice cells of ``spacing`` that fit in
    [lower, upper] (n, 3): every particle keeps half a spacing from the faces."""
    d = len(lower)
    counts = count or [
        max(1, math.floor((hi - lo) / spacing + 1e-6)) for lo, hi in zip(lower, upper, strict=True)
    ]
    axes = [lower[a] + (np.arange(counts[a]) + 0.5) * spacing for a in range(d)]
    mesh = np.meshgrid(*axes, indexing="ij")
    points = np.zeros((mesh[0].size, 3), np.float32)
    for a in range(d):
        points[:, a] = mesh[a].ravel()
    return points


def lattice_neighbours(dimension: int, diameter: float, h: float) -> int:
    """Neighbours within h (itself included) of a particle inside its ideal lattice."""
    reach = int(math.ceil(h / diameter))
    offsets = np.arange(-reach, reach + 1) * diameter
    grids = np.meshgrid(*([offsets] * dimension), indexing="ij")
    return int((sum(g**2 for g in grids) < h * h).sum())


def particle_volume(dimension: int, diameter: float, h: float) -> float:
    """Volume of a particle of the given diameter: 1 / sum_j W_ij on its ideal lattice.

    Close to diameter^d, but exact for the discrete kernel sum, so a fluid at rest on the
    lattice starts at its rest density instead of slightly off it.
    """
    reach = int(math.ceil(h / diameter))
    offsets = np.arange(-reach, reach + 1) * diameter
    grids = np.meshgrid(*([offsets] * dimension), indexing="ij")
    r = np.sqrt(sum(g**2 for g in grids)).ravel()
    sigma = kernel_constant(dimension, h)
    return 1.0 / sum(cubic_w(float(ri), 1.0 / h, sigma) for ri in r)


class Simulation:
    """A running simulation of one scene (the WCSPH solver of the seed)."""

    def __init__(self, scene: Scene):
        self.scene = scene
        f = scene.fluid
        d = scene.dimension
        self.dimension = d
        self.h = scene.support_radius
        diameter = 2.0 * f.particle_radius
        self.diameter = diameter
        volume = particle_volume(d, diameter, self.h)
        exponent = f.tait_exponent if f.eos == "tait" else 1.0
        self.sound_speed = math.sqrt(f.stiffness * exponent / f.rest_density)
        self.material = wcsph.Material(
            mass=f.rest_density * volume,
            rest_density=f.rest_density,
            stiffness=f.stiffness,
            exponent=exponent,
            viscosity=f.viscosity,
            wall_viscosity=scene.walls.viscosity,
            surface_tension=f.surface_tension,
            gravity=scene.gravity,
            h=self.h,
            sigma=kernel_constant(d, self.h),
            dimension=d,
        )
        self._init_fluid()
        self._init_boundary()
        self.dfsph = None
        if scene.simulation.solver == "dfsph":
            d = scene.dfsph
            self.dfsph = DFSPH(
                volume,
                self.h,
                self.material.sigma,
                d.max_error,
                d.max_divergence_error,
                d.max_iterations,
                lattice_neighbours(self.dimension, diameter, self.h),
            )
        self.speed_limit = self._speed_limit()
        self.iterations = (0, 0)  # density and divergence solver iterations of the last step
        self._dfsph_dt_limit: float | None = None  # step cap while recovering from a rejection
        self.density_error = 0.0  # average density error the last step achieved
        self._since_frame = [0, 0.0, 0.0, 0.0]  # steps and solver sums since the last frame
        self.time = 0.0
        self.steps = 0
        self.stats = RunStats(
            particles=self.particle_count, boundary_particles=self.boundary_x.shape[0]
        )
        self.last_dt = 0.0

    # ------------------------------------------------------------------ set-up

    def _init_fluid(self) -> None:
        scene, d = self.scene, self.dimension
        spacing = scene.spacing
        blocks, velocities = [], []
        for block in scene.blocks:
            lower, upper = scene.block_corners(block)
            points = lattice(lower, upper, spacing, block.count)
            blocks.append(points)
            vel = np.zeros_like(points)
            vel[:, :d] = block.velocity or [0.0] * d
            velocities.append(vel)
        x = np.concatenate(blocks)
        v = np.concatenate(velocities)
        keep = np.ones(x.shape[0], bool)
        for obstacle in scene.obstacles:
            keep &= ~boundary.inside_box(x, obstacle.min, obstacle.max, margin=0.25 * spacing)
        self.x = np.ascontiguousarray(x[keep])
        self.v = np.ascontiguousarray(v[keep])
        self.ids = np.arange(self.x.shape[0], dtype=np.int32)
        n = self.x.shape[0]
        self.a = np.zeros((n, 3), np.float32)
        self.rho = np.zeros(n, np.float32)
        self.p = np.zeros(n, np.float32)

    def _init_boundary(self) -> None:
        scene, d = self.scene, self.dimension
        layers = scene.walls.layers
        c = scene.container
        parts = [boundary.container_walls(c.min, c.max, self.diameter, layers)]
        for obstacle in scene.obstacles:
            parts.append(boundary.solid_box(obstacle.min, obstacle.max, self.diameter, layers))
        xb = np.concatenate(parts)
        reach = layers * self.diameter + self.h
        lower = np.asarray(c.min, float) - reach
        upper = np.asarray(c.max, float) + reach
        self.geometry = GridGeometry.covering(lower, upper, self.h / CELLS_PER_SUPPORT, d)
        self.fluid_search = NeighbourSearch(self.geometry, self.h)
        self.wall_search = NeighbourSearch(self.geometry, self.h)
        inside, order, start = self.fluid_search.sort(xb)
        self.boundary_x = np.ascontiguousarray(xb[inside][order])
        self._boundary_start = start
        nbr, count = self.wall_search.neighbours(self.boundary_x, self.boundary_x, start)
        gamma = boundary.wall_scale(
            d, self.diameter, self.h, layers, self.material.mass / self.material.rest_density
        )
        self.boundary_volume = gamma * boundary.boundary_volumes(
            self.boundary_x, nbr, count, 1.0 / self.h, self.material.sigma
        )

    # ------------------------------------------------------------------ stepping

    @property
    def particle_count(self) -> int:
        return int(self.x.shape[0])

    def _sort_and_find_neighbours(self):
        inside, order, start = self.fluid_search.sort(self.x)
        if not inside.all():
            lost = int((~inside).sum())
            self.stats.particles_lost += lost
            self.x, self.v, self.ids = self.x[inside], self.v[inside], self.ids[inside]
            self.a = self.a[inside]
            self.rho, self.p = self.rho[inside], self.p[inside]
        x_sorted = np.empty_like(self.x)
        v_sorted = np.empty_like(self.v)
        gather_rows(self.x, order, x_sorted)
        gather_rows(self.v, order, v_sorted)
        self.x, self.v, self.ids = x_sorted, v_sorted, self.ids[order]
        if self.dfsph is not None:
            for name in self.dfsph.carried():
                values = getattr(self.dfsph, name)
                if values.shape[0] == inside.shape[0]:
                    setattr(self.dfsph, name, values[inside][order])
        nbr, count = self.fluid_search.neighbours(self.x, self.x, start)
        bnbr, bcount = self.wall_search.neighbours(self.x, self.boundary_x, self._boundary_start)
        return nbr, count, bnbr, bcount

    def step(self, max_dt: float | None = None) -> float:
        """Advance by one adaptive time step (at most ``max_dt``); returns the step taken."""
        timer = time.perf_counter
        t0 = timer()
        nbr, count, bnbr, bcount = self._sort_and_find_neighbours()
        self._phase("neighbours", t0)
        mat = self.material._replace(gravity=self.gravity_at(self.time))
        xb, vb = self.boundary_x, self.boundary_volume
        if self.dfsph is None:
            dt = self._step_wcsph(mat, nbr, count, xb, vb, bnbr, bcount, max_dt)
        else:
            dt = self._step_dfsph(mat, nbr, count, xb, vb, bnbr, bcount, max_dt)
        self.time += dt
        self.steps += 1
        self.last_dt = dt
        tally = self._since_frame
        tally[0] += 1
        tally[1] += self.iterations[0]
        tally[2] += self.iterations[1]
        tally[3] += self.density_error
        return dt

    def _phase(self, name: str, since: float) -> float:
        now = time.perf_counter()
        self.stats.phase_time[name] += now - since
        return now

    def _time_step(self, mat, sound_speed: float, max_dt: float | None) -> float:
        v_max, a_max = max_norms(self.v, self.a)
        self._check_motion(v_max, a_max)
        s = self.scene.simulation
        dt = stable_time_step(
            self.diameter,
            sound_speed,
            v_max,
            a_max,
            max(mat.viscosity, mat.wall_viscosity),
            s.cfl,
            s.max_time_step,
        )
        if max_dt is not None:  # reach max_dt in equal steps: no sliver step before a frame
            dt = max_dt / math.ceil(max_dt / dt - 1e-9)
        return dt

    def _step_wcsph(self, mat, nbr, count, xb, vb, bnbr, bcount, max_dt) -> float:
        t = time.perf_counter()
        wcsph.density_and_pressure(self.x, nbr, count, xb, vb, bnbr, bcount, mat, self.rho, self.p)
        t = self._phase("density", t)
        self.density_error = self._check_density()
        wcsph.accelerations(
            self.x, self.v, self.rho, self.p, nbr, count, xb, vb, bnbr, bcount, mat, True, self.a
        )
        t = self._phase("forces", t)
        dt = self._time_step(mat, self.sound_speed, max_dt)
        symplectic_euler(self.x, self.v, self.a, dt)
        self._phase("integrate", t)
        return dt

    def _step_dfsph(self, mat, nbr, count, xb, vb, bnbr, bcount, max_dt) -> float:
        """Bender & Koschier 2017, Algorithm 2 (see kapka.sph.dfsph)."""
        solver = self.dfsph
        neighbours = (nbr, count, xb, vb, bnbr, bcount)
        t = time.perf_counter()
        solver.prepare(self.x, nbr, count, xb, vb, bnbr, bcount)
        self.rho[:] = solver.rho_ratio * mat.rest_density
        t = self._phase("density", t)
        self._check_density()
        divergence_iterations = 0
        if self.scene.dfsph.divergence_solver and self.last_dt > 0:
            divergence_iterations = solver.solve_divergence(
                self.x, self.v, neighbours, self.last_dt
            )
        t = self._phase("pressure solve", t)
        wcsph.accelerations(
            self.x, self.v, self.rho, self.p, nbr, count, xb, vb, bnbr, bcount, mat, False, self.a
        )
        t = self._phase("forces", t)
        dt = self._time_step(mat, 0.0, max_dt)
        if self._dfsph_dt_limit is not None:
            dt = min(dt, self._dfsph_dt_limit)
        v_start, kappa_start = self.v.copy(), solver.kappa_density.copy()
        while True:
            self.v += dt * self.a
            density_iterations = solver.solve_density(self.x, self.v, neighbours, dt)
            converged = solver.density_error <= 2 * solver.max_error
            if converged or dt < 1e-3 * self.scene.simulation.max_time_step:
                break
            # The density solver ran out of iterations: reject the step and halve it
            # (pressure could not spread through the fluid within one step of this size).
            self.v[:] = v_start
            solver.kappa_density[:] = kappa_start
            dt *= 0.5
        # after a rejection the step grows back by at most 1.5x a step, until the cap passes
        # simulation.max_time_step; otherwise the CFL step alone decides
        if not converged or self._dfsph_dt_limit is not None:
            limit = 1.5 * dt
            grown = converged and limit > self.scene.simulation.max_time_step
            self._dfsph_dt_limit = None if grown else limit
        self.p[:] = mat.rest_density * (solver.kappa_density + solver.kappa_divergence)
        t = self._phase("pressure solve", t)
        self.x += dt * self.v
        self._phase("integrate", t)
        self.iterations = (density_iterations, divergence_iterations)
        self.density_error = solver.density_error
        return dt

    def pressure(self, density: np.ndarray) -> np.ndarray:
        """The WCSPH equation of state (clamped at zero) applied to an array of densities."""
        mat = self.material
        ratio = np.asarray(density, np.float64) / mat.rest_density
        return mat.stiffness * np.maximum(ratio**mat.exponent - 1.0, 0.0)

    def gravity_at(self, t: float) -> float:
        """Gravity at time t: full, or ramped as g (1 - cos(pi t / T)) / 2 for t < T
        (T = simulation.gravity_ramp), as in Adami et al. 2012's hydrostatic tank."""
        ramp = self.scene.simulation.gravity_ramp
        if t >= ramp:
            return self.scene.gravity
        return self.scene.gravity * 0.5 * (1.0 - math.cos(math.pi * t / ramp))

    def _check_density(self) -> float:
        """Track the compression; stop on NaN or an average above the scene's bound."""
        if self.particle_count == 0:
            return 0.0
        rho0 = self.material.rest_density
        excess = np.maximum(self.rho - rho0, 0.0)
        mean_error = float(excess.mean()) / rho0
        stats = self.stats
        stats.max_mean_density_error = max(stats.max_mean_density_error, mean_error)
        stats.max_density_error = max(stats.max_density_error, float(excess.max()) / rho0)
        if not math.isfinite(mean_error):
            self._blowup("a density became infinite or NaN", "the time step is too large")
        bound = self.scene.simulation.max_density_error
        if mean_error > bound:
            cause = (
                f"fluid.stiffness = {self.scene.fluid.stiffness:g} Pa is too low for this "
                "flow; try k >= rho0 (10 v_max)^2"
                if self.dfsph is None
                else DFSPH_UNSTABLE
            )
            self._blowup(
                f"average compression {100 * mean_error:.1f}% exceeds "
                f"simulation.max_density_error = {100 * bound:g}%",
                cause,
            )
        return mean_error

    def _speed_limit(self) -> float:
        """The speed no particle of a sound run reaches. WCSPH: ten times its speed of sound
        sqrt(k gamma / rho0). DFSPH, which has no speed of sound (it ignores the stiffness):
        ten times the fastest start plus a fall through the container's height,
        sqrt(v0^2 + 2 g H), and at least 10 m/s."""
        if self.dfsph is None:
            return 10.0 * self.sound_speed
        scene = self.scene
        v0 = max((math.hypot(*b.velocity) for b in scene.blocks if b.velocity), default=0.0)
        height = scene.container.max[1] - scene.container.min[1]
        return 10.0 * max(math.sqrt(v0**2 + 2.0 * scene.gravity * height), 1.0)

    def _check_motion(self, v_max: float, a_max: float) -> None:
        if not (math.isfinite(v_max) and math.isfinite(a_max)):
            self._blowup(
                "a velocity or acceleration became infinite or NaN",
                "the time step is too large (lower simulation.cfl or simulation.max_time_step)",
            )
        if v_max <= self.speed_limit:
            return
        if self.dfsph is None:
            self._blowup(
                f"the fastest particle moves at {v_max:.3g} m/s, ten times the speed "
                f"of sound {self.sound_speed:.3g} m/s",
                "fluid.stiffness is too low or the time step too large",
            )
        self._blowup(
            f"the fastest particle moves at {v_max:.3g} m/s, ten times what a fall through "
            "the container reaches",
            DFSPH_UNSTABLE,
        )

    def _blowup(self, what: str, cause: str) -> None:
        raise SimulationBlowup(
            f"simulation became unstable at step {self.steps}, "
            f"t = {self.time:.4g} s: {what}; likely cause: {cause}"
        )

    # ------------------------------------------------------------------ output

    def frame(self, index: int = 0) -> Frame:
        """A copy of the current state in particle-id order, with the solver figures
        averaged over the steps since the last output frame."""
        order = np.argsort(self.ids, kind="stable")
        d = self.dimension
        steps = max(self._since_frame[0], 1)
        iterations, divergence, error = (total / steps for total in self._since_frame[1:])
        return Frame(
            index=index,
            time=self.time,
            step=self.steps,
            ids=self.ids[order],
            position=self.x[order, :d],
            velocity=self.v[order, :d],
            density=self.rho[order].copy(),
            pressure=self.p[order].copy(),
            iterations=iterations,
            divergence_iterations=divergence,
            density_error=error,
            probes=self.probe_values() if self.scene.probes else None,
        )

    def probe_values(self) -> np.ndarray:
        """The scene's probes now: pressure (Pa) or free-surface height (m), in order."""
        inside, order, start = self.fluid_search.sort(self.x)
        x = np.ascontiguousarray(self.x[inside][order])
        p = np.ascontiguousarray(self.p[inside][order])
        volume = self.material.mass / self.material.rest_density
        args = (volume, 1.0 / self.h, self.material.sigma)
        c = self.scene.container
        values = np.empty(len(self.scene.probes))
        for k, probe in enumerate(self.scene.probes):
            if probe.kind == "pressure":
                points = np.zeros((1, 3), np.float32)
                points[0, : self.dimension] = probe.at
            else:
                points = probes.height_samples(probe.at, c.min[1], c.max[1], self.diameter / 4)
            nbr, count = self.fluid_search.neighbours(points, x, start)
            weight = np.empty(len(points))
            weighted = np.empty(len(points))
            probes.kernel_sums(points, x, p, nbr, count, *args, weight, weighted)
            if probe.kind == "pressure":
                values[k] = weighted[0] / weight[0] if weight[0] > 0 else 0.0
            else:
                values[k] = probes.surface_height(points[:, 1].astype(float), weight)
        return values

    def frame_times(self) -> np.ndarray:
        s = self.scene.simulation
        count = int(math.floor(s.duration * s.output_rate + 1e-9)) + 1
        return np.arange(count) / s.output_rate

    def run(
        self,
        on_frame: Callable[[Frame, Simulation], None] | None = None,
        on_step: Callable[[Simulation], None] | None = None,
        should_stop: Callable[[], bool] | None = None,
    ) -> RunStats:
        """Simulate the scene's duration, calling ``on_frame`` at every output frame and
        ``on_step`` after every time step (for progress displays).

        Frame 0 is the initial state (its densities from a first density pass). Stops early,
        with ``stats.status = "stopped"``, when ``should_stop()`` returns true. A blow-up raises
        :class:`SimulationBlowup` after the frames before it were handed out.
        """
        stats = self.stats
        start = time.perf_counter()
        try:
            if self.steps == 0:
                self.compute_initial_density()
            for index, target in enumerate(self.frame_times()):
                while self.time < target - 1e-12 * max(1.0, target):
                    self.step(max_dt=target - self.time)
                    if on_step is not None:
                        on_step(self)
                    if should_stop is not None and should_stop():
                        stats.status = "stopped"
                        return stats
                if abs(self.time - target) < 1e-9 * max(1.0, target):
                    self.time = float(target)
                stats.frames = index + 1
                stats.particles = self.particle_count
                stats.steps = self.steps
                stats.simulated_time = self.time
                stats.wall_time = time.perf_counter() - start
                frame = self.frame(index)
                self._since_frame = [0, 0.0, 0.0, 0.0]
                if on_frame is not None:
                    on_frame(frame, self)
            stats.status = "completed"
            return stats
        except SimulationBlowup as exc:
            stats.status, stats.message = "failed", str(exc)
            raise
        except KeyboardInterrupt:
            stats.status = "stopped"
            raise
        finally:
            stats.steps = self.steps
            stats.particles = self.particle_count
            stats.simulated_time = self.time
            stats.wall_time = time.perf_counter() - start

    def compute_initial_density(self) -> None:
        """Sort, find neighbours and compute densities and pressures of the current state."""
        nbr, count, bnbr, bcount = self._sort_and_find_neighbours()
        wcsph.density_and_pressure(
            self.x,
            nbr,
            count,
            self.boundary_x,
            self.boundary_volume,
            bnbr,
            bcount,
            self.material,
            self.rho,
            self.p,
        )
