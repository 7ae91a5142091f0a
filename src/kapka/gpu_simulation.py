"""A simulation whose particles live on an NVIDIA GPU (``--device cuda``).

The scene, the set-up, the solver and its step are the CPU's (:class:`~kapka.simulation.
Simulation`); only the arrays differ. The particle arrays and the boundary's tables are
device arrays, so every loop the solver calls runs as a CUDA kernel of the same body
(kapka.sph.targets), the neighbour search is kapka.sph.gpu_grid's, and the sums a step
needs (the largest speed and acceleration, the compression, the velocities along a periodic
axis, the surface energy) are CUDA reductions. The set-up runs on the host; the state comes
back to the host once per output frame (into pinned buffers, reused from frame to frame), for
the energy budget, the probes and the recorder, which writes it in a thread of its own while
the next steps run (recording.WriterThread).

What runs on the GPU so far: the solvers of ``GPU_SOLVERS`` (WCSPH with its density
diffusion too), surface tension, periodic axes, inlets and outlets (their layers made on the
host, appended, held, let go and taken on the device: kapka.inlets' loops), both wall methods
and mesh walls (the boundary particles sorted once into the GPU's grid; a density map and
mesh particles added up by kapka.sph.boundary.combined's loops). A scene with rigid bodies
is refused with one line before anything runs (:func:`gpu_problem`).
"""

from __future__ import annotations

import contextlib
import copy
import functools
import math

import numpy as np

from .inlets import flagged_energy, move_held, outlet_boxes, outlet_flags, released_in
from .scene import Scene
from .simulation import Simulation
from .sph.grid import gather_rows, gather_values
from .sph.targets import GpuUnavailable, cuda, flatnonzero, on_device

GPU_SOLVERS = ("wcsph", "dfsph", "iisph")
PARTICLE_ARRAYS = ("x", "v", "a", "rho", "p", "ids", "release")


def gpu_problem(scene: Scene) -> str | None:
    """Why ``scene`` cannot run on the GPU yet, or None."""
    checks = (
        (scene.simulation.solver in GPU_SOLVERS, f"simulation.solver = {scene.simulation.solver}"),
        (not scene.bodies, "rigid bodies"),
        (
            scene.simulation.solver != "dfsph"
            or scene.solver_settings("dfsph").linear_solver == "jacobi",
            "dfsph.linear_solver = mprgp",
        ),
    )
    for fine, what in checks:
        if not fine:
            supported = ", ".join(GPU_SOLVERS)
            return (
                f"--device cuda does not run {what} yet (the GPU runs {supported} with "
                "either wall method, mesh walls, inlets and outlets)"
            )
    return None


def gpu_refusal(scene: Scene) -> str | None:
    """Why ``scene`` cannot run on this machine's GPU (no GPU, or a part it does not run
    yet), or None."""
    try:
        cuda()
    except GpuUnavailable as exc:
        return str(exc)
    return gpu_problem(scene)


class GpuSimulation(Simulation):
    """:class:`~kapka.simulation.Simulation` on the GPU (module docstring)."""

    writes_behind = True  # the host thread mostly waits for the device meanwhile

    def __init__(self, scene: Scene):
        problem = gpu_refusal(scene)
        if problem:
            raise GpuUnavailable(problem)
        super().__init__(scene)
        from .sph.gpu_grid import GpuNeighbourSearch

        self.gpu_search = GpuNeighbourSearch(self.geometry, self.h, period=self.period)
        self._send()
        self._solids = tuple(_to_device(value) for value in self._solids)
        self._boundary_x = self.boundary.x  # for the recorder
        self._host_boundary = _host_copy(self.boundary)  # for the set-up on the host
        _boundary_to_device(self.boundary)
        self._host: dict = {}  # the host copy of the state at self._host_step
        self._pinned: dict = {}  # the page-locked buffers it is copied into
        self._host_step = -1
        self._setting_up = False
        self._host_tension = 0.0
        if scene.outlets:
            self._outlets = _to_device(outlet_boxes(scene))
        self._gravity = _to_device(self.head_gravity.astype(np.float64))
        self._floor = _to_device(np.asarray(self.floor, np.float64))

    @property
    def boundary_x(self) -> np.ndarray:
        return self._boundary_x

    def _send(self) -> None:
        """The particle arrays and the solver's per-particle arrays to the device."""
        for name in PARTICLE_ARRAYS:
            setattr(self, name, _to_device(np.ascontiguousarray(getattr(self, name))))
        for name, value in vars(self.solver).items():
            if isinstance(value, np.ndarray):
                setattr(self.solver, name, _to_device(value))
        self.solver._buffers.clear()

    def _receive(self) -> None:
        """The particle arrays and the solver's per-particle arrays to the host."""
        for owner, names in ((self, PARTICLE_ARRAYS), (self.solver, list(vars(self.solver)))):
            for name in names:
                setattr(owner, name, _to_host(getattr(owner, name)))
        self.solver._buffers.clear()

    def compute_initial_density(self) -> None:
        """On the host, as the CPU does it (the incompressible solvers' hydrostatic start is
        host code), then back to the device."""
        self._receive()
        on_device, self.boundary = self.boundary, self._host_boundary
        self._setting_up = True
        try:
            super().compute_initial_density()
        finally:
            self.boundary = on_device
            self._setting_up = False
        self._send()

    def continue_from(self, frame, resume: bool) -> None:
        super().continue_from(frame, resume)  # sets host arrays
        self._send()

    def find_neighbours(self) -> None:
        """Sort the particles by cell on the GPU, dropping those that left the domain, and
        list their neighbours (kapka.sph.gpu_grid); on the host while setting up."""
        if self._setting_up:
            return super().find_neighbours()
        cu = cuda()
        self.stats.wall_crossings += self.particles_in_solids()
        if self.scene.outlets:
            self._outflow()
        n = self.x.shape[0]
        inside, order, start = self.gpu_search.sort(self.x)
        if inside < n:
            self.stats.particles_lost += n - inside
            self._check_lost()
        order = order[:inside]
        # as on the CPU: positions, velocities, ids and release times follow the sort; the
        # other arrays are computed anew every step and only keep the particles' number
        self.x, self.v = (_gathered(values, order) for values in (self.x, self.v))
        self.ids, self.release = (_gathered(values, order) for values in (self.ids, self.release))
        for name in self.solver.carried:  # the solver's warm start follows too
            values = getattr(self.solver, name)
            if values.shape[0] == n:
                setattr(self.solver, name, _gathered(values, order))
        if inside < n:
            self.a = cu.device_array((inside, 3), np.float32)
            self.rho, self.p = (cu.device_array(inside, np.float32) for _ in range(2))
        self.nbr, self.count = self.gpu_search.neighbours(self.x, start, _queries(inside))
        self.boundary.find_neighbours(self.x)

    def _outflow(self) -> None:
        """The CPU's (Simulation._outflow), on the device: flag, count, add up, compact;
        on the host while setting up."""
        if self._setting_up:
            return super()._outflow()
        keep, taken = (cuda().device_array(self.x.shape[0], np.uint8) for _ in range(2))
        count = outlet_flags(self.x, self._outlets, keep, taken)
        if count:
            self.stats.particles_out += count
            self.outflow_energy += self._energy_of(taken)
            self._keep_flagged(keep)

    def _energy_of(self, flags) -> float:
        mass = self.material.mass
        return flagged_energy(self.x, self.v, flags, mass, self._gravity, self._floor)

    def _keep_flagged(self, keep) -> None:
        """Only the particles of the device mask ``keep`` (the solver's carried arrays too)."""
        n, order = keep.shape[0], flatnonzero(keep)
        for name in PARTICLE_ARRAYS:
            setattr(self, name, _gathered(getattr(self, name), order))
        for name in self.solver.carried:
            values = getattr(self.solver, name)
            if values.shape[0] == n:
                setattr(self.solver, name, _gathered(values, order))

    def _held(self) -> tuple:
        flags = cuda().device_array(self.x.shape[0], np.uint8)
        released_in(self.release, self.time, math.inf, flags)
        index = flatnonzero(flags)
        return index, _gathered(self.x, index), _gathered(self.v, index)

    def _move_held(self, held: tuple, dt: float) -> None:
        move_held(self.x, self.v, *held, dt)

    def _release(self, since: float) -> None:
        flags = cuda().device_array(self.x.shape[0], np.uint8)
        if released_in(self.release, since, self.time, flags):
            self.inflow_energy += self._energy_of(flags)

    def _append(self, x: np.ndarray, v: np.ndarray, release: np.ndarray) -> None:
        """The CPU's (Simulation._append): the new particles made on the host, appended on
        the device."""
        m, mat = x.shape[0], self.material
        new = {
            "x": x,
            "v": v,
            "release": release,
            "ids": np.arange(self.next_id, self.next_id + m, dtype=np.int32),
            "a": np.zeros((m, 3), np.float32),
            "rho": np.full(m, mat.rest_density, np.float32),
            "p": np.zeros(m, np.float32),
        }
        n = self.x.shape[0]
        for name in PARTICLE_ARRAYS:
            setattr(self, name, _grown(getattr(self, name), new[name]))
        for name in self.solver.carried:
            values = getattr(self.solver, name)
            if values.shape[0] == n:
                setattr(self.solver, name, _grown(values, np.zeros(m, values.dtype)))

    def compression(self) -> tuple[float, float]:
        from .sph.gpu_reductions import compression

        return compression(self.rho, self.material.rest_density)

    def velocity_sum(self) -> np.ndarray:
        from .sph.gpu_reductions import column_sums

        return column_sums(self.v)

    def motion(self) -> tuple[float, float]:
        from .sph.gpu_reductions import max_norms

        return max_norms(self.v, self.a)

    def check_energy(self) -> None:
        with self.on_host():
            super().check_energy()

    def tension_energy(self) -> float:
        """On the device; on the host (no neighbour lists there) the value on_host found."""
        if on_device(self.x):
            return super().tension_energy()
        return self._host_tension

    def frame(self, index: int = 0):
        with self.on_host():
            return super().frame(index)

    @contextlib.contextmanager
    def on_host(self):
        """The particle arrays and the solver's carried ones as host arrays (copied once per
        step) while inside; no neighbour lists."""
        owners = [(self, name) for name in PARTICLE_ARRAYS]
        owners += [(self.solver, name) for name in self.solver.carried]
        if self._host_step != self.steps:
            self._host_tension = self.tension_energy()  # while the lists are on the device
            self._host = {key: self._pinned_copy(key, getattr(*key)) for key in owners}
            self._host_step = self.steps
        on_device = {key: getattr(*key) for key in owners}
        nbr, count = self.nbr, self.count
        try:
            for (owner, name), values in self._host.items():
                setattr(owner, name, values)
            self.nbr, self.count = np.empty((0, 1), np.int32), np.zeros(0, np.int32)
            yield
        finally:
            for (owner, name), values in on_device.items():
                setattr(owner, name, values)
            self.nbr, self.count = nbr, count

    def _pinned_copy(self, key, value):
        """``value`` copied into the page-locked buffer kept for ``key`` (a new one when its
        shape changed): the fastest copy from the device, made once per output frame. What
        the frame takes from it is a copy (Simulation.frame orders it by id)."""
        if not on_device(value):
            return value
        buffer = self._pinned.get(key)
        if buffer is None or buffer.shape != value.shape or buffer.dtype != value.dtype:
            buffer = self._pinned[key] = cuda().pinned_array(value.shape, value.dtype)
        return value.copy_to_host(buffer)


def _host_copy(boundary):
    """A copy of ``boundary`` (and of its parts) whose arrays stay on the host."""
    out = copy.copy(boundary)
    if hasattr(boundary, "parts"):
        out.parts = tuple(_host_copy(part) for part in boundary.parts)
    return out


def _boundary_to_device(boundary) -> None:
    """The boundary's arrays (and its parts') as device arrays, in place."""
    for name, value in vars(boundary).items():
        setattr(boundary, name, _to_device(value))
    for part in getattr(boundary, "parts", ()):
        _boundary_to_device(part)


def _gathered(values, order):
    """values[order] of a device array, on the device."""
    out = cuda().device_array((order.shape[0], *values.shape[1:]), values.dtype)
    (gather_rows if values.ndim == 2 else gather_values)(values, order, out)
    return out


def _grown(values, more: np.ndarray):
    """The device array ``values`` with the host rows ``more`` after its own."""
    n = values.shape[0]
    out = cuda().device_array((n + more.shape[0], *more.shape[1:]), more.dtype)
    if n:
        out[:n].copy_to_device(values)
    out[n:].copy_to_device(np.ascontiguousarray(more))
    return out


def _to_host(value):
    return value.copy_to_host() if hasattr(value, "copy_to_host") else value


def _to_device(value):
    """A NumPy array (or a tuple of them) as device arrays; anything else as it is."""
    if isinstance(value, np.ndarray) and value.size:
        return cuda().to_device(value)
    if isinstance(value, tuple) and all(isinstance(v, np.ndarray) for v in value):
        return tuple(_to_device(v) for v in value)
    return value


@functools.lru_cache(maxsize=4)
def _queries(n: int):
    return cuda().to_device(np.arange(n, dtype=np.int64))
