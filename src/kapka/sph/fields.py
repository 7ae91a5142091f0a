"""Fields: the quantities a run publishes, declared once with their type and unit.

Per-particle fields are the rows of every frame (the recording writer and reader, ``repair``
and every exporter iterate them); per-frame fields are the columns of the frame table. A
solver adds its own (DFSPH its iteration counts) through ``Solver.particle_fields`` and
``Solver.frame_fields``.
"""

from __future__ import annotations

from dataclasses import dataclass

VECTOR = 0  # components of a vector field: the scene's dimension


@dataclass(frozen=True)
class Field:
    """One published quantity: its name in recordings and exports, type, size and unit."""

    name: str
    dtype: str  # a NumPy type name
    components: int  # 1 for a scalar, VECTOR for one entry per dimension
    unit: str
    doc: str

    def shape(self, dimension: int) -> tuple[int, ...]:
        """Shape of one row: () for a scalar, (d,) for a vector."""
        return (dimension,) if self.components == VECTOR else ()


PARTICLE_FIELDS = (
    Field("id", "int32", 1, "", "particle number, the same in every frame"),
    Field("position", "float32", VECTOR, "m", "position"),
    Field("velocity", "float32", VECTOR, "m/s", "velocity"),
    Field("density", "float32", 1, "kg/m^3", "density by summation (fluid and walls)"),
    Field("pressure", "float32", 1, "Pa", "pressure: EOS (WCSPH) or the solver's (DFSPH, IISPH)"),
)

FRAME_FIELDS = (
    Field("time", "float64", 1, "s", "simulated time of the frame"),
    Field("step", "int64", 1, "", "time steps taken before the frame"),
    Field("wall_time", "float64", 1, "s", "wall-clock seconds since the run started"),
    Field("offset", "int64", 1, "", "first row of the frame in the particle arrays"),
    Field("count", "int64", 1, "", "particles in the frame"),
    Field("particles_lost", "int64", 1, "", "particles removed so far (left the domain)"),
    Field("particles_out", "int64", 1, "", "particles the outlets removed so far"),
    Field(
        "density_error", "float64", 1, "", "average (rho - rho0)/rho0 per step since the last frame"
    ),
)

# What a continuation of the run needs beyond the published fields (``kapka simulate
# --resume``): recorded with every frame, in the recording's ``state`` group.
STATE_PARTICLE_FIELDS = (
    Field(
        "rank",
        "int32",
        1,
        "",
        "the particle's place in the simulation's memory order, restored by a continuation "
        "so that its sums run in the same order",
    ),
)

# a scene with inlets: when each particle leaves its inlet's layers (kapka.inlets)
RELEASE_FIELD = Field("release", "float64", 1, "s", "time its inlet lets the particle go (0: free)")

STATE_FRAME_FIELDS = (
    Field("start_time", "float64", 1, "s", "simulated time the run (or its branch) started at"),
    Field("last_dt", "float64", 1, "s", "the last time step before the frame"),
    Field("initial_energy", "float64", 1, "J", "the energy budget's start"),
    Field("body_work", "float64", 1, "J", "work of gravity along periodic axes so far"),
    Field("wall_crossings", "int64", 1, "", "particle-steps a particle ended inside a solid"),
    Field("wall_contacts", "int64", 1, "", "particle-steps the walls' contact stopped a particle"),
    Field("max_density_error", "float64", 1, "", "largest density error so far"),
    Field("max_mean_density_error", "float64", 1, "", "largest average density error so far"),
    Field("next_id", "int64", 1, "", "the id of the next particle an inlet emits"),
    Field("particles_in", "int64", 1, "", "particles the inlets emitted so far"),
    Field("inflow_energy", "float64", 1, "J", "energy the inlets' particles brought in"),
    Field("outflow_energy", "float64", 1, "J", "energy the outlets' particles took out"),
)
