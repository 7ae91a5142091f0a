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

from . import meshes
from .bodies import BodyWalls, body_contains, make_body
from .inlets import in_outlets, openings
from .scene import Scene
from .sph import probes
from .sph.boundary import BOUNDARIES
from .sph.boundary.akinci2012 import Akinci2012
from .sph.boundary.combined import Combined
from .sph.boundary.sampling import count_in_solids, inside_box, obstacle_corners
from .sph.fields import FRAME_FIELDS, PARTICLE_FIELDS, Field
from .sph.grid import CELLS_PER_SUPPORT, GridGeometry, NeighbourSearch, gather_rows, near_points
from .sph.kernels import kernel_constant, kernel_w
from .sph.material import Material
from .sph.periodic import inverse, periods, wrap_positions
from .sph.solvers import SOLVERS
from .sph.surface_tension import SURFACE_TENSIONS
from .sph.targets import empty
from .sph.time_step import max_norms, stable_time_step
from .sph.verlet import VerletLists
from .sph.viscosity import lattice_normalization

PHASES = ("neighbours", "density", "forces", "pressure solve", "integrate")


class SimulationBlowup(RuntimeError):
    """The run became unstable; the message names the step, time and likely cause."""


@dataclass
class Frame:
    """One output frame: every per-particle field (``particles``, in particle-id order, vectors
    with d components) and the per-frame figures (``values``: the average density error and
    the solver's diagnostics over the steps since the previous frame). Each is also an
    attribute: ``frame.position``, ``frame.density_error``; ``frame.ids`` is the ``id`` field.
    ``state`` holds what a continuation needs beyond them (:meth:`Simulation.continue_from`).
    """

    index: int
    time: float
    step: int
    particles: dict[str, np.ndarray]
    values: dict[str, float] = field(default_factory=dict)
    probes: np.ndarray | None = None  # one value per scene probe (Pa or m)
    state: dict | None = None  # state fields (kapka.sph.fields) and the solver's, by name
    bodies: np.ndarray | None = None  # (k, 7): each body's centre of mass and orientation

    def __getattr__(self, name: str):
        fields = self.__dict__
        for table in ("particles", "values"):
            if name in fields.get(table, ()):
                return fields[table][name]
        raise AttributeError(f"frame has no field {name!r}")

    @property
    def ids(self) -> np.ndarray:
        return self.particles["id"]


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
    particles_in: int = 0  # emitted by the inlets
    particles_out: int = 0  # removed by the outlets
    wall_crossings: int = 0  # particle-steps a fluid particle ended inside a solid
    wall_contacts: int = 0  # particle-steps the walls' contact stopped a particle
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


def mechanical_energy(x, v, mass: float, gravity, floor) -> float:
    """Kinetic plus gravitational energy (J) of equal particles, the potential measured from
    ``floor`` (a point of the container's lowest level), with d = 3 components (z = 0 in 2D)."""
    kinetic = 0.5 * mass * float(np.square(v, dtype=np.float64).sum())
    height = (np.asarray(x, np.float64) - floor) @ np.asarray(gravity, np.float64)
    return kinetic - mass * float(height.sum())


def lowest_corner(lower, upper, gravity) -> np.ndarray:
    """The corner of the box [lower, upper] (3 components) lowest along ``gravity``."""
    return np.where(np.asarray(gravity) > 0.0, upper, lower).astype(np.float64)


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
    return 1.0 / sum(kernel_w(float(ri), 1.0 / h, sigma) for ri in r)


def initial_fluid(scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """Positions and velocities (n, 3) of the fluid particles a run of ``scene`` starts from:
    its blocks' lattices, less what lies inside the solids."""
    d, spacing = scene.dimension, scene.spacing
    blocks, velocities = [], []
    for block in scene.blocks:
        if block.mesh is not None:
            points = meshes.fill(meshes.placed(block, True), spacing)
        else:
            lower, upper = scene.block_corners(block)
            points = lattice(lower, upper, spacing, block.count)
            if block.shape == "ellipsoid":
                centre, half = (np.add(lower, upper) / 2, np.subtract(upper, lower) / 2)
                points = points[(((points[:, :d] - centre) / half) ** 2).sum(axis=1) <= 1.0]
        blocks.append(points)
        vel = np.zeros_like(points)
        vel[:, :d] = block.velocity or [0.0] * d
        velocities.append(vel)
    x = np.concatenate(blocks) if blocks else np.zeros((0, 3), np.float32)
    v = np.concatenate(velocities) if blocks else np.zeros((0, 3), np.float32)
    keep = np.ones(x.shape[0], bool)
    for obstacle in scene.boxes:
        keep &= ~inside_box(x, obstacle.min, obstacle.max, margin=0.25 * spacing)
    for obstacle in scene.solid_meshes:
        keep &= ~meshes.inside(meshes.placed(obstacle, True), x)
    if scene.container.mesh is not None:  # a closed container mesh holds the fluid
        container = meshes.placed(scene.container, False)
        if container.is_watertight:
            keep &= meshes.inside(container, x)
    return x[keep], v[keep]


class Simulation:
    """A running simulation of one scene: the particles, the loop and the checks; the
    scene's solver (``simulation.solver``) does each step's physics."""

    # whether a recorder writes its frames in a thread of its own (recording.WriterThread):
    # not on the CPU, whose steps keep both the cores and the interpreter busy
    writes_behind = False

    def __init__(self, scene: Scene):
        self.scene = scene
        f = scene.fluid
        d = scene.dimension
        self.dimension = d
        self.h = scene.support_radius
        diameter = 2.0 * f.particle_radius
        self.diameter = diameter
        volume = particle_volume(d, diameter, self.h)
        self.tension_model = SURFACE_TENSIONS[f.surface_tension_model]
        strength = self.tension_model.strength
        # the model's coefficient (kapka.sph.surface_tension), 0 without surface tension
        self.tension = 0.0
        if f.surface_tension > 0.0:
            mass = f.rest_density * volume
            self.tension = strength(f.surface_tension, d, diameter, self.h, mass, volume)
        self.lattice_neighbours = lattice_neighbours(d, diameter, self.h)
        self.gravity_vector = scene.gravity_vector
        c = scene.container
        self.period = periods(c, c.periodic, d)
        period, inverse_period = self.period, inverse(self.period)
        self.material = Material(
            mass=f.rest_density * volume,
            rest_density=f.rest_density,
            stiffness=f.stiffness,
            exponent=f.tait_exponent if f.eos == "tait" else 1.0,
            viscosity=f.viscosity * lattice_normalization(d, diameter, self.h),
            artificial_viscosity=0.0,  # set by a solver that uses it
            wall_viscosity=scene.walls.viscosity,
            gravity_x=self.gravity_vector[0],
            gravity_y=self.gravity_vector[1],
            gravity_z=self.gravity_vector[2],
            h=self.h,
            sigma=kernel_constant(d, self.h),
            dimension=d,
            periodic=bool(period.any()),
            period_x=period[0],
            period_y=period[1],
            period_z=period[2],
            inverse_period_x=inverse_period[0],
            inverse_period_y=inverse_period[1],
            inverse_period_z=inverse_period[2],
        )
        self._init_fluid()
        self.initial_count = self.particle_count
        self.openings = openings(scene)  # the inlets (kapka.inlets)
        self.next_id = self.particle_count  # the id of the next particle an inlet emits
        self.inflow_energy = 0.0  # J the inlets' particles brought into the fluid
        # the time each particle leaves its inlet's layers, moving with the fluid from then
        self.release = np.zeros(self.particle_count)
        self.outflow_energy = 0.0  # J the outlets' particles took out
        box_min, box_max = (np.array([*v, 0.0, 0.0][:3], float) for v in (c.min, c.max))
        self.box_min = box_min
        periodic = self.period > 0
        # gravity along a periodic axis drives the flow: its work is counted, not a height
        self.head_gravity = np.where(periodic, 0.0, self.gravity_vector)
        self.body_work = 0.0  # J done by gravity along the periodic axes so far
        self.floor = lowest_corner(box_min, box_max, self.head_gravity)
        self._solids = (
            np.where(periodic, -np.inf, box_min),
            np.where(periodic, np.inf, box_max),
            obstacle_corners(scene.boxes),
            d,
        )
        self.initial_energy: float | None = None  # set with the first densities
        reach = np.where(periodic[:d], 0.0, scene.walls.layers * diameter + self.h)
        lower = np.asarray(c.min, float) - reach
        upper = np.asarray(c.max, float) + reach
        self.geometry = GridGeometry.covering(lower, upper, self.h / CELLS_PER_SUPPORT, d)
        self.fluid_search = NeighbourSearch(self.geometry, self.h, period=self.period)
        self.boundary = BOUNDARIES[scene.walls.method](
            scene, self.geometry, self.material, diameter
        )
        has_meshes = scene.container.mesh is not None or scene.solid_meshes
        if has_meshes and not self.boundary.samples_meshes:  # the meshes as particles
            particles = Akinci2012(scene, self.geometry, self.material, diameter, boxes=False)
            self.boundary = Combined(self.boundary, particles)
        layers = scene.walls.layers
        self.bodies = [make_body(b, d, scene.spacing, layers) for b in scene.bodies]
        self.body_walls = None
        if self.bodies:  # their particles join the walls (kapka.bodies)
            self.body_walls = BodyWalls(self.bodies, self.geometry, self.material, diameter, layers)
            self.boundary = Combined(self.boundary, self.body_walls)
        solver = SOLVERS[scene.simulation.solver]
        self.solver = solver(self, scene.solver_settings(solver.name))
        # the fluid's own lists, kept over steps by the solver's skin (kapka.sph.verlet);
        # fluid_search finds the probes' neighbours
        self.lists = VerletLists(lower, upper, d, self.h, solver.neighbour_skin, self.period)
        if has_meshes:  # the fluid keeps its distance from the meshes
            self._clear_of_meshes(meshes.CLEARANCE * diameter)
        if self.bodies:  # and from the bodies, out of which it is taken
            self._clear_of_bodies(0.99 * diameter)
        self.speed_limit, self._speed_limit_meaning = self.solver.speed_limit()
        self.nbr = np.empty((0, 1), np.int32)  # fluid neighbours of this step
        self.count = np.zeros(0, np.int32)
        self._since_frame = self._empty_tally()  # steps and solver sums since the last frame
        self.time = 0.0
        self.start_time = 0.0  # the time of frame 0: later for a branch of another run
        self.next_frame = 0  # index of the next output frame (frame_times)
        self.elapsed_before = 0.0  # wall-clock seconds of the run before it was resumed
        self._branch_pressure: tuple | None = None  # a branch's (ids, recorded pressure)
        self.steps = 0
        self.stats = RunStats(
            particles=self.particle_count, boundary_particles=self.boundary.x.shape[0]
        )
        self.last_dt = 0.0

    # ------------------------------------------------------------------ set-up

    def _init_fluid(self) -> None:
        x, v = initial_fluid(self.scene)
        self.x = np.ascontiguousarray(x)
        self.v = np.ascontiguousarray(v)
        self.ids = np.arange(self.x.shape[0], dtype=np.int32)
        n = self.x.shape[0]
        self.a = np.zeros((n, 3), np.float32)
        self.rho = np.zeros(n, np.float32)
        self.p = np.zeros(n, np.float32)

    # ------------------------------------------------------------------ stepping

    @property
    def particle_count(self) -> int:
        return int(self.x.shape[0])

    @property
    def boundary_x(self) -> np.ndarray:
        """Positions of the boundary particles (n_b, 3)."""
        return self.boundary.x

    @property
    def density_error(self) -> float:
        """Average density error the last step achieved."""
        return self.solver.density_error

    def find_neighbours(self) -> None:
        """Sort the particles by grid cell (removing any that left the domain; the solver's
        carried arrays follow) and find the fluid and wall neighbours of every particle; while
        the last sort's lists still hold (kapka.sph.verlet), prune them instead."""
        self.stats.wall_crossings += self.particles_in_solids()
        if self.scene.outlets:
            self._outflow()
        if self.lists.current(self.x):
            self.nbr, self.count = self.lists.prune(self.x, self.material)
        else:
            self._sort_and_search()
        self.boundary.find_neighbours(self.x)

    def _sort_and_search(self) -> None:
        """The full search of :meth:`find_neighbours`: sort, reorder, list the fluid pairs."""
        inside, order, start = self.lists.sort(self.x)
        if not inside.all():
            self.stats.particles_lost += int((~inside).sum())
            self._check_lost()
            self._keep(inside)
        x_sorted = np.empty_like(self.x)
        v_sorted = np.empty_like(self.v)
        gather_rows(self.x, order, x_sorted)
        gather_rows(self.v, order, v_sorted)
        self.x, self.v, self.ids = x_sorted, v_sorted, self.ids[order]
        self.release = self.release[order]
        for name in self.solver.carried:
            values = getattr(self.solver, name)
            if values.shape[0] == order.shape[0]:
                setattr(self.solver, name, values[order])
        self.nbr, self.count = self.lists.build(self.x, start, self.material)

    def _outflow(self) -> None:
        """Remove the particles inside an outlet, counting them and their energy as gone."""
        out = in_outlets(self.x, self.scene)
        if out.any():
            self.stats.particles_out += int(out.sum())
            self.outflow_energy += mechanical_energy(
                self.x[out], self.v[out], self.material.mass, self.head_gravity, self.floor
            )
            self._keep(~out)

    def _clear_of_meshes(self, distance: float) -> None:
        """Remove the fluid particles closer than ``distance`` to a mesh's surface."""
        keep = np.ones(self.particle_count, bool)
        for mesh in meshes.solids(self.scene):
            keep &= ~meshes.near_surface(mesh, self.x, distance)
        self._start_with(keep)

    def _clear_of_bodies(self, distance: float) -> None:
        """Remove the fluid particles inside a body or closer than ``distance`` to one of
        its particles."""
        keep = ~near_points(self.x, self.body_walls.x, distance)
        for body, item in zip(self.bodies, self.scene.bodies, strict=True):
            keep &= ~body_contains(body, item, self.x, self.dimension)
        self._start_with(keep)

    def _start_with(self, keep: np.ndarray) -> None:
        """Begin with the particles of the mask ``keep`` only, numbered afresh."""
        self._keep(keep)
        self.initial_count = self.next_id = self.particle_count
        self.ids = np.arange(self.particle_count, dtype=np.int32)

    def _move_bodies(self, x, v, dt: float, mat: Material) -> None:
        """Each body under the fluid's forces of the step (from the fluid's state at its
        start, ``x`` and ``v``) and gravity, kept in the container; their particles follow."""
        force, torque = self.body_walls.reactions(x, v, self.rho, self.p, mat)
        gravity = np.array([mat.gravity_x, mat.gravity_y, mat.gravity_z])
        lower, upper = self._solids[0], self._solids[1]
        for k, body in enumerate(self.bodies):
            body.push(force[k], torque[k], gravity, dt)
            body.keep_in(lower, upper, 0.5 * self.diameter, self.dimension)
        self.body_walls.move()

    def _keep(self, keep: np.ndarray) -> None:
        """Remove the particles not in the mask ``keep`` (the solver's carried arrays too)."""
        n = keep.shape[0]
        self.x, self.v, self.ids = self.x[keep], self.v[keep], self.ids[keep]
        self.a, self.rho, self.p = self.a[keep], self.rho[keep], self.p[keep]
        self.release = self.release[keep]
        for name in self.solver.carried:
            values = getattr(self.solver, name)
            if values.shape[0] == n:
                setattr(self.solver, name, values[keep])

    def _emit(self, since: float) -> None:
        """Append the layers the inlets emitted in (since, now] (kapka.inlets), at rest density
        and zero pressure, the solver's carried arrays growing with zeros. A layer starts one
        support radius h behind the opening and moves at its inlet's velocity, whatever the
        forces on it, until it passes the opening (as DualSPHysics' inlet buffer): the fluid
        ahead cannot push the next layer onto it, and leaves the opening at its velocity."""
        new_x, new_v, release = [], [], []
        fresh = self.steps == 1 and self.start_time == 0.0  # the first step of a new run
        for opening in self.openings:
            for t_k in opening.layers(since, self.time, fresh):
                travelled = opening.speed * (self.time - t_k) - self.h
                new_x.append(opening.points + travelled * opening.normal)
                new_v.append(np.broadcast_to(opening.speed * opening.normal, opening.points.shape))
                release.append(np.full(len(opening.points), t_k + self.h / opening.speed))
        if not new_x:
            return
        x = np.concatenate(new_x).astype(np.float32)
        v = np.concatenate(new_v).astype(np.float32)
        self._append(x, v, np.concatenate(release))
        self.next_id += x.shape[0]
        self.stats.particles_in += x.shape[0]

    def _append(self, x: np.ndarray, v: np.ndarray, release: np.ndarray) -> None:
        """Append new particles (positions, velocities, release times) numbered from
        next_id, at rest density and zero pressure; the solver's carried arrays grow with
        zeros."""
        self.release = np.concatenate([self.release, release])
        m, mat = x.shape[0], self.material
        self.x, self.v = np.concatenate([self.x, x]), np.concatenate([self.v, v])
        self.ids = np.concatenate(
            [self.ids, np.arange(self.next_id, self.next_id + m, dtype=np.int32)]
        )
        self.a = np.concatenate([self.a, np.zeros((m, 3), np.float32)])
        self.rho = np.concatenate([self.rho, np.full(m, mat.rest_density, np.float32)])
        self.p = np.concatenate([self.p, np.zeros(m, np.float32)])
        for name in self.solver.carried:
            values = getattr(self.solver, name)
            if values.shape[0] == self.particle_count - m:
                setattr(self.solver, name, np.concatenate([values, np.zeros(m, values.dtype)]))

    def _held(self) -> tuple:
        """The particles the inlets still hold: (indices, positions, velocities) now."""
        held = np.nonzero(self.release > self.time)[0]
        return held, self.x[held], self.v[held]

    def _move_held(self, held: tuple, dt: float) -> None:
        """The held particles (:meth:`_held`, before the step) moved on at their velocity."""
        index, x, v = held
        self.x[index], self.v[index] = x + dt * v, v

    def _release(self, since: float) -> None:
        """Count the energy of the particles their inlets let go of in (since, now] as
        brought into the fluid."""
        freed = (self.release > since) & (self.release <= self.time)
        if freed.any():
            self.inflow_energy += mechanical_energy(
                self.x[freed], self.v[freed], self.material.mass, self.head_gravity, self.floor
            )

    def held_energy(self) -> float:
        """Kinetic and gravitational energy (J) of the layers the inlets still move."""
        held = self.release > self.time
        mat = self.material
        return mechanical_energy(
            self.x[held], self.v[held], mat.mass, self.head_gravity, self.floor
        )

    def particles_in_solids(self) -> int:
        """Fluid particles outside the container or inside an obstacle now."""
        return int(count_in_solids(self.x, *self._solids))

    def step(self, max_dt: float | None = None) -> float:
        """Advance by one adaptive time step (at most ``max_dt``); returns the step taken."""
        t0 = time.perf_counter()
        self.find_neighbours()
        self.phase("neighbours", t0)
        mat = self.material.with_gravity(self.gravity_at(self.time))
        if self.openings:  # the inlets' layers move on their own (kapka.inlets)
            held = self._held()
        if self.bodies:
            x_start, v_start = self.x.copy(), self.v.copy()
        dt = self.solver.step(mat, max_dt)
        if self.bodies:
            self._move_bodies(x_start, v_start, dt, mat)
        if self.openings:
            self._move_held(held, dt)
        self.stats.wall_contacts += self.boundary.keep_inside(self.x, self.v)
        if self.material.periodic:  # back through the opposite face; gravity's work along it
            wrap_positions(self.x, self.box_min, self.period)
            drive = np.where(self.period > 0, (mat.gravity_x, mat.gravity_y, mat.gravity_z), 0)
            self.body_work += dt * mat.mass * float(self.velocity_sum() @ drive)
        before = self.time
        self.time += dt
        self.steps += 1
        self.last_dt = dt
        if self.openings:
            self._release(before)
            self._emit(before)
        tally = self._since_frame
        tally["steps"] += 1
        for name, value in self.solver.diagnostics.items():
            tally[name] += value
        tally["density_error"] += self.solver.density_error
        return dt

    def phase(self, name: str, since: float) -> float:
        """Add the time since ``since`` to phase ``name`` of the run's statistics; returns now."""
        now = time.perf_counter()
        self.stats.phase_time[name] += now - since
        return now

    def time_step(self, sound_speed: float, max_dt: float | None) -> float:
        """The stable step for the current motion (checked for a blow-up first), reaching
        ``max_dt`` in equal steps when given. Incompressible solvers pass sound_speed 0."""
        v_max, a_max = self.motion()
        self._check_motion(v_max, a_max)
        s = self.scene.simulation
        mat = self.material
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

    def gravity_at(self, t: float) -> tuple[float, float, float]:
        """Gravity at time t: full, or ramped as g (1 - cos(pi t / T)) / 2 for t < T
        (T = simulation.gravity_ramp), as in Adami et al. 2012's hydrostatic tank."""
        ramp = self.scene.simulation.gravity_ramp
        if t >= ramp:
            return self.gravity_vector
        return tuple(g * 0.5 * (1.0 - math.cos(math.pi * t / ramp)) for g in self.gravity_vector)

    def check_density(self) -> float:
        """Track the compression of ``rho``; stop on NaN or an average above the scene's
        bound. Returns the average compression (rho - rho0)+ / rho0."""
        if self.particle_count == 0:
            return 0.0
        rho0 = self.material.rest_density
        mean_excess, max_excess = self.compression()
        mean_error = mean_excess / rho0
        stats = self.stats
        stats.max_mean_density_error = max(stats.max_mean_density_error, mean_error)
        stats.max_density_error = max(stats.max_density_error, max_excess / rho0)
        if not math.isfinite(mean_error):
            self._blowup("a density became infinite or NaN", "the time step is too large")
        bound = self.scene.simulation.max_density_error
        if mean_error > bound:
            self._blowup(
                f"average compression {100 * mean_error:.1f}% exceeds "
                f"simulation.max_density_error = {100 * bound:g}%",
                self.solver.likely_cause("compression"),
            )
        return mean_error

    def velocity_sum(self) -> np.ndarray:
        """sum_i v_i (3,), in float64."""
        return self.v.sum(axis=0, dtype=np.float64)

    def compression(self) -> tuple[float, float]:
        """Mean and largest (rho_i - rho0)+ (kg/m^3) of the fluid particles now."""
        excess = np.maximum(self.rho - self.material.rest_density, 0.0)
        return float(excess.mean()), float(excess.max())

    def motion(self) -> tuple[float, float]:
        """Largest |v| and |a| now (NaN if any is not finite)."""
        return max_norms(self.v, self.a)

    def energy(self) -> float:
        """The fluid's energy (J): kinetic, gravitational under the full gravity (from the
        container's floor), the solver's compression energy, the surface tension's
        (kapka.sph.surface_tension) and the adhesion's to the walls
        (kapka.sph.boundary.adhesion), less the work gravity did along periodic axes."""
        mat = self.material
        total = mechanical_energy(self.x, self.v, mat.mass, self.head_gravity, self.floor)
        total -= self.body_work
        total += self.solver.internal_energy()
        return total + self.tension_energy() + self.boundary.adhesion_energy(self.x)

    def tension_energy(self) -> float:
        """The surface tension's potential energy (J) of the current neighbours, 0 without
        surface tension or before the first neighbour search."""
        if not self.tension or self.count.shape[0] != self.particle_count:
            return 0.0
        work = empty((self.particle_count, 3), np.float64, like=self.x)
        args = (self.nbr, self.count, self.material, self.tension, work)
        return self.tension_model.energy(self.x, self.rho, *args)

    def energy_band(self) -> float:
        """The resolution's uncertainty of the energy (J): the whole fluid one particle
        diameter D higher, or creeping at D per second."""
        mass = self.material.mass * self.particle_count
        d = self.diameter
        return mass * (self.scene.gravity_size * d + 0.5 * d * d)

    def check_energy(self) -> None:
        """Stop when the fluid's energy, less what the inlets brought in and plus what the
        outlets took out, exceeds its initial value by more than ``simulation.max_energy_gain``
        of it and of the inflow's, plus the resolution's band (the whole fluid one particle
        diameter D higher, or creeping at D per second): a closed tank only loses energy, so a
        gain is a blow-up in the making, such as spray filling the tank."""
        start = self.initial_energy
        now = self.energy() - self.held_energy() - self.inflow_energy + self.outflow_energy
        if start is None:
            self.initial_energy = now
            return
        base = abs(start) + abs(self.inflow_energy)  # the work of the inflows included
        allowed = self.scene.simulation.max_energy_gain * base + self.energy_band()
        if allowed > 0.0 and now - start > allowed:
            self._blowup(
                f"the fluid's energy rose from {start:.4g} J to {now:.4g} J, more than the "
                f"{allowed:.3g} J that simulation.max_energy_gain = "
                f"{self.scene.simulation.max_energy_gain:g} allows",
                self.solver.likely_cause("energy"),
            )

    def _check_lost(self) -> None:
        lost = self.stats.particles_lost
        total = self.initial_count + self.stats.particles_in
        bound = self.scene.simulation.max_lost
        if lost > bound * total:
            self._blowup(
                f"{lost} of {total} particles left the container "
                f"(simulation.max_lost = {100 * bound:g}%)",
                self.solver.likely_cause("speed"),
            )

    def _check_motion(self, v_max: float, a_max: float) -> None:
        if not (math.isfinite(v_max) and math.isfinite(a_max)):
            self._blowup(
                "a velocity or acceleration became infinite or NaN",
                "the time step is too large (lower simulation.cfl or simulation.max_time_step)",
            )
        if v_max > self.speed_limit:
            self._blowup(
                f"the fastest particle moves at {v_max:.3g} m/s, {self._speed_limit_meaning}",
                self.solver.likely_cause("speed"),
            )

    def _blowup(self, what: str, cause: str) -> None:
        raise SimulationBlowup(
            f"simulation became unstable at step {self.steps}, "
            f"t = {self.time:.4g} s: {what}; likely cause: {cause}"
        )

    # ------------------------------------------------------------------ output

    @property
    def particle_fields(self) -> tuple[Field, ...]:
        """The per-particle fields of every frame: the common ones and the solver's."""
        return PARTICLE_FIELDS + self.solver.particle_fields

    @property
    def frame_fields(self) -> tuple[Field, ...]:
        """The per-frame fields: the common ones and the solver's diagnostics."""
        return FRAME_FIELDS + self.solver.frame_fields

    def _empty_tally(self) -> dict[str, float]:
        return {"steps": 0, "density_error": 0.0, **dict.fromkeys(self.solver.diagnostics, 0.0)}

    def frame(self, index: int = 0) -> Frame:
        """A copy of the current state in particle-id order, with the solver figures
        averaged over the steps since the last output frame."""
        order = np.argsort(self.ids, kind="stable")
        d = self.dimension
        tally = self._since_frame
        steps = max(tally["steps"], 1)
        state = {"id": self.ids, "position": self.x[:, :d], "velocity": self.v[:, :d]}
        state |= {"density": self.rho, "pressure": self.p}
        state |= {f.name: getattr(self.solver, f.name) for f in self.solver.particle_fields}
        return Frame(
            index=index,
            time=self.time,
            step=self.steps,
            particles={f.name: state[f.name][order] for f in self.particle_fields},
            values={name: total / steps for name, total in tally.items() if name != "steps"}
            | {"particles_out": self.stats.particles_out},
            probes=self.probe_values() if self.scene.probes else None,
            bodies=np.array([[*b.centre, *b.orientation] for b in self.bodies])
            if self.bodies
            else None,
            state=self.state(order),
        )

    def state(self, order: np.ndarray) -> dict:
        """What a continuation needs beyond the frame: per particle (in id ``order``) its
        place in memory and the solver's carried arrays, and the run's and the solver's
        numbers. The next step searches its neighbours afresh, as a continuation's first
        does, so that the two go on alike."""
        self.lists.expire()
        st = self.stats
        values = {
            "start_time": self.start_time,
            "last_dt": self.last_dt,
            "initial_energy": self.initial_energy or 0.0,
            "body_work": self.body_work,
            "wall_crossings": st.wall_crossings,
            "wall_contacts": st.wall_contacts,
            "max_density_error": st.max_density_error,
            "max_mean_density_error": st.max_mean_density_error,
            "next_id": self.next_id,
            "particles_in": st.particles_in,
            "inflow_energy": self.inflow_energy,
            "outflow_energy": self.outflow_energy,
            **self.solver.state(),
        }
        rank = np.arange(self.particle_count, dtype=np.int32)
        arrays = {"rank": rank}
        if self.scene.inlets:
            arrays["release"] = self.release
        for name in self.solver.carried:
            carried = getattr(self.solver, name)
            if carried.shape[0] != self.particle_count:  # not made yet: it starts at zero
                carried = np.zeros(self.particle_count, np.float32)
            arrays[name] = carried
        if self.bodies:
            values["bodies"] = np.array([[*b.velocity, *b.spin] for b in self.bodies])
        return values | {name: a[order] for name, a in arrays.items()}

    def continue_from(self, frame: Frame, resume: bool) -> None:
        """Take a recorded frame as this run's state.

        ``resume``: the recorded run goes on after it, as if it had not been interrupted: its
        particles in their memory order, the solver's warm start, the step, the energy
        budget and the counters as they were (the frame's ``state``), so that the steps
        that follow repeat those of the uninterrupted run. Otherwise a new run (a branch,
        possibly of a changed scene) starts from the frame's particles at its time, with its
        own frame 0 there; the solver starts from the frame's pressure.
        """
        state = frame.state or {}
        d, n = self.dimension, len(frame.ids)
        order = np.argsort(state["rank"]) if "rank" in state else np.arange(n)
        x = np.zeros((n, 3), np.float32)
        v = np.zeros((n, 3), np.float32)
        x[:, :d] = frame.position[order]
        v[:, :d] = frame.velocity[order]
        self.x, self.v = x, v
        self.ids = np.ascontiguousarray(frame.ids[order], dtype=np.int32)
        self.a = np.zeros((n, 3), np.float32)
        self.rho = np.ascontiguousarray(frame.density[order], dtype=np.float32)
        self.p = np.ascontiguousarray(frame.pressure[order], dtype=np.float32)
        self.release = state["release"][order] if "release" in state else np.zeros(n)
        self.time = self.start_time = frame.time
        if self.bodies and frame.bodies is not None and len(frame.bodies) == len(self.bodies):
            motion = state.get("bodies", np.zeros((len(self.bodies), 6)))
            for body, pose, moving in zip(self.bodies, frame.bodies, motion, strict=True):
                body.centre, body.orientation = pose[:3].copy(), pose[3:].copy()
                body.velocity, body.spin = moving[:3].copy(), moving[3:].copy()
            self.body_walls.move()
        if not resume:
            self.initial_count = n
            self.next_id = int(frame.ids.max()) + 1 if n else 0
            self.stats.particles = n
            self._branch_pressure = (frame.ids, frame.pressure)  # in id order
            return
        for name in self.solver.carried:
            if name in state:
                setattr(self.solver, name, np.ascontiguousarray(state[name][order]))
        self.solver.restore(state)
        st = self.stats
        self.start_time = state["start_time"]
        self.last_dt = state["last_dt"]
        self.initial_energy = state["initial_energy"]
        self.body_work = state["body_work"]
        st.wall_crossings = int(state["wall_crossings"])
        st.wall_contacts = int(state["wall_contacts"])
        st.max_density_error = state["max_density_error"]
        st.max_mean_density_error = state["max_mean_density_error"]
        st.particles_lost = int(state["particles_lost"])
        st.particles_out = int(frame.values.get("particles_out", 0))
        self.next_id = int(state["next_id"])
        st.particles_in = int(state["particles_in"])
        self.inflow_energy = state["inflow_energy"]
        self.outflow_energy = state["outflow_energy"]
        self.elapsed_before = state["wall_time"]
        st.particles = n
        self.steps = st.steps = frame.step
        self.next_frame = st.frames = frame.index + 1

    def probe_values(self) -> np.ndarray:
        """The scene's probes now: pressure (Pa) or free-surface height (m), in order."""
        inside, order, start = self.fluid_search.sort(self.x)
        x = np.ascontiguousarray(self.x[inside][order])
        p = np.ascontiguousarray(self.p[inside][order])
        rho = np.ascontiguousarray(self.rho[inside][order])
        mat = self.material.with_gravity(self.gravity_at(self.time))
        c = self.scene.container
        values = np.empty(len(self.scene.probes))
        for k, probe in enumerate(self.scene.probes):
            if probe.kind == "pressure":
                points = np.zeros((1, 3), np.float32)
                points[0, : self.dimension] = probe.at
            else:
                points = probes.height_samples(probe.at, c.min[1], c.max[1], self.diameter / 4)
            nbr, count = self.fluid_search.neighbours(points, x, start)
            weight, weighted, head = (np.empty(len(points)) for _ in range(3))
            probes.kernel_sums(points, x, p, rho, nbr, count, mat, weight, weighted, head)
            if probe.kind == "pressure":
                values[k] = (weighted[0] + head[0]) / weight[0] if weight[0] > 0 else 0.0
            else:
                values[k] = probes.surface_height(points[:, 1].astype(float), weight)
        return values

    def frame_times(self) -> np.ndarray:
        """The times of the run's frames: its start, then every 1 / output_rate after it
        (on the grid from t = 0) up to the duration."""
        s = self.scene.simulation
        count = int(math.floor(s.duration * s.output_rate + 1e-9)) + 1
        grid = np.arange(count) / s.output_rate
        later = grid[grid > self.start_time + 1e-9 * max(1.0, self.start_time)]
        return np.concatenate([[self.start_time], later]) if self.start_time > 0 else grid

    def run(
        self,
        on_frame: Callable[[Frame, Simulation], None] | None = None,
        on_step: Callable[[Simulation], None] | None = None,
        should_stop: Callable[[], bool] | None = None,
    ) -> RunStats:
        """Simulate the scene's duration, calling ``on_frame`` at every output frame and
        ``on_step`` after every time step (for progress displays).

        Frame 0 is the initial state (its densities from a first density pass); a resumed
        run (:meth:`continue_from`) goes on with the frame after its last. Stops early,
        with ``stats.status = "stopped"``, when ``should_stop()`` returns true. A blow-up raises
        :class:`SimulationBlowup` after the frames before it were handed out.
        """
        stats = self.stats
        start = time.perf_counter() - self.elapsed_before
        try:
            if self.next_frame == 0:
                self.compute_initial_density()
                self.check_energy()  # the budget's start
            times = self.frame_times()
            for index in range(self.next_frame, len(times)):
                target = times[index]
                while self.time < target - 1e-12 * max(1.0, target):
                    self.step(max_dt=target - self.time)
                    if on_step is not None:
                        on_step(self)
                    if should_stop is not None and should_stop():
                        stats.status = "stopped"
                        return stats
                if abs(self.time - target) < 1e-9 * max(1.0, target):
                    self.time = float(target)
                self.check_energy()
                stats.frames = index + 1
                stats.particles = self.particle_count
                stats.steps = self.steps
                stats.simulated_time = self.time
                stats.wall_time = time.perf_counter() - start
                frame = self.frame(index)
                self.next_frame = index + 1
                self._since_frame = self._empty_tally()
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
        """Sort, find neighbours and compute densities (and pressures) of the current state;
        a branch keeps its recorded pressure, from which its solver starts."""
        self.find_neighbours()
        self.solver.initial_density(self.material)
        if self._branch_pressure is not None and self.solver.carried:
            ids, recorded = self._branch_pressure
            self.p[:] = recorded[np.searchsorted(ids, self.ids)]
            self.solver.start_from(self.p)
        self._branch_pressure = None
