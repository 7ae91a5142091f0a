"""The solver interface: a solver owns its time step, the simulation owns everything else.

:class:`~kapka.simulation.Simulation` holds the particles (``x``, ``v``, ``a``, ``rho``,
``p``), sorts them and finds their neighbours (``nbr``, ``count``; the boundary's with
``sim.boundary``), checks the motion and the compression, and hands frames out. Every step it
calls ``solver.step(mat, max_dt)``, which computes densities, forces and pressure, chooses the
step with ``sim.time_step``, integrates, and returns the step taken.

A solver declares, as class attributes:

- ``name`` (the scene's ``simulation.solver``) and ``title`` (its paper);
- ``Settings``: a dataclass of declared settings (:func:`kapka.sph.setting.setting`), read
  from the scene's ``[name]`` table, or None;
- ``frame_fields``: the per-frame figures it reports in ``diagnostics`` (iterations);
- ``particle_fields``: per-particle fields it publishes beyond :data:`PARTICLE_FIELDS`;
- ``carried``: names of its per-particle arrays that must follow the particles when sorted
  (its warm start), recorded with every frame as the state a continuation restores
  (``carried_under`` says which a run with given settings keeps);
- ``state_values``: the per-frame numbers of that state (:meth:`state` and :meth:`restore`);
- ``couples_bodies``: whether a scene with rigid bodies may use it;
- ``neighbour_skin``: the skin of its neighbour lists, a fraction of h (kapka.sph.verlet).
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from ..array_ops import zero_values
from ..fields import Field
from ..forces import ROW, accelerations, pair_rows
from ..material import Material
from ..targets import empty


class Solver:
    """Base of the pressure solvers (see the module docstring for the contract)."""

    name: ClassVar[str]
    title: ClassVar[str]
    Settings: ClassVar[type | None] = None
    frame_fields: ClassVar[tuple[Field, ...]] = ()
    particle_fields: ClassVar[tuple[Field, ...]] = ()
    carried: ClassVar[tuple[str, ...]] = ()
    state_values: ClassVar[tuple[Field, ...]] = ()
    couples_bodies: ClassVar[bool] = False  # moves rigid bodies with the fluid (kapka.bodies)
    neighbour_skin: ClassVar[float] = 0.0  # of the neighbour lists, in h (kapka.sph.verlet)

    def __init__(self, sim, settings=None):
        self.sim = sim
        self.settings = settings
        self.density_error = 0.0  # average density error the last step achieved
        self.diagnostics = {f.name: 0.0 for f in self.frame_fields}  # of the last step
        self._buffers: dict[str, np.ndarray] = {}

    def step(self, mat: Material, max_dt: float | None) -> float:
        """Advance the particles by one step (at most ``max_dt``); return the step taken."""
        raise NotImplementedError

    @classmethod
    def carried_under(cls, settings) -> tuple[str, ...]:
        """The arrays of ``carried`` that a run with ``settings`` keeps: all of them, unless
        a solver keeps one only under some setting (and sets ``self.carried`` to match)."""
        return cls.carried

    @classmethod
    def state_fields(cls, settings=None) -> tuple[Field, ...]:
        """The per-particle state of a continuation: the carried arrays (under ``settings``,
        None: the defaults)."""
        names = cls.carried_under(settings)
        return tuple(
            Field(name, "float32", 1, "", f"{cls.name}'s carried {name}") for name in names
        )

    def state(self) -> dict[str, float]:
        """The numbers of ``state_values`` now."""
        return {}

    def restore(self, values: dict[str, float]) -> None:
        """Take back the numbers :meth:`state` gave."""

    def initial_density(self, mat: Material) -> None:
        """Densities (and pressures) of the state before the first step, for frame 0."""
        raise NotImplementedError

    @classmethod
    def tolerance(cls, settings) -> float | None:
        """The average density error the solver iterates to under ``settings``, or None for
        a solver without one (WCSPH)."""
        return None

    def internal_energy(self) -> float:
        """Energy (J) the solver stores in the fluid's compression; none for an
        incompressible one."""
        return 0.0

    def speed_limit(self) -> tuple[float, str]:
        """A speed no particle of a sound run reaches, and what it is, for the blow-up check."""
        raise NotImplementedError

    def likely_cause(self, trouble: str) -> str:
        """The likely cause of a blow-up: ``trouble`` is "compression", "speed"
        or "energy"."""
        raise NotImplementedError

    def accelerations(self, mat: Material, with_pressure: bool) -> None:
        """``sim.a``: the boundary's push and friction, then the fluid's pressure (if asked),
        viscosity, gravity and surface tension (kapka.sph.forces). Without the pressure the
        walls push with their hydrostatic head alone, the push at p = 0: the fixed part of the
        incompressible solvers' mirrored walls (kapka.sph.solvers.pressure_terms)."""
        sim = self.sim
        wall = self.buffer("wall_force", (sim.particle_count, 3))
        pressure = sim.p
        if not with_pressure:
            pressure = self.buffer("no_pressure", sim.p.shape, sim.p.dtype)
            zero_values(pressure)
        sim.boundary.forces(sim.x, sim.v, sim.rho, pressure, mat, wall)
        tension = self.buffer("tension", (sim.particle_count if sim.tension else 0, 3))
        if sim.tension:
            work = self.buffer("tension_work", tension.shape)
            args = (sim.nbr, sim.count, mat, sim.tension, work, tension)
            sim.tension_model.accelerations(sim.x, sim.rho, *args)
        rows = self.buffer("pair_rows", (sim.particle_count, ROW), np.float32)
        pair_rows(sim.x, sim.v, sim.rho, sim.p, with_pressure, rows)
        accelerations(rows, sim.nbr, sim.count, mat, wall, sim.boundary.count, tension, sim.a)

    def buffer(self, name: str, shape: tuple[int, ...], dtype=np.float64) -> np.ndarray:
        """A scratch array reused between steps (new when the particle count changes)."""
        values = self._buffers.get(name)
        if values is None or values.shape != shape:
            values = self._buffers[name] = empty(shape, dtype, like=self.sim.x)
        return values
