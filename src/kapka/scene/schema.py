"""The scene schema: every field of a simulation, declared once.

Each field has its default, unit, allowed range and a one-line description; the loader, the
``--set`` overrides, the manual and the GUI form all read that same declaration
(:func:`schema`). The solvers' own tables (``[dfsph]``, ...) come from their modules through
the solver registry, the boundary methods from theirs.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, get_args, get_origin, get_type_hints

import tomli_w

from ..sph.boundary import BOUNDARIES
from ..sph.setting import setting
from ..sph.solvers import SOLVERS
from ..sph.surface_tension import SURFACE_TENSIONS


class SceneError(ValueError):
    """A scene that cannot be simulated; the message is one line naming file and field."""


def solver_sections() -> dict[str, type]:
    """The scene tables of the registered solvers that have settings: {name: dataclass}."""
    return {name: s.Settings for name, s in SOLVERS.items() if s.Settings is not None}


@dataclass
class Box:
    """An axis-aligned box given by its lower and upper corner."""

    min: list[float] = setting([0.0, 0.0, 0.0], "m", "lower corner")
    max: list[float] = setting([1.0, 1.0, 1.0], "m", "upper corner")


@dataclass
class MeshPlacement:
    """A mesh file placed in the scene (kapka.meshes): scaled, rotated, then moved."""

    mesh: str | None = setting(
        None, "", "an OBJ, STL or PLY file, or a built-in mesh: cylinder, ramp, blob"
    )
    scale: float = setting(1.0, "", "the mesh's scale factor", low=0.0, low_open=True)
    rotate: list[float] = setting(
        [0.0, 0.0, 0.0], "deg", "rotation about x, then y, then z (after scaling)"
    )
    translate: list[float] = setting([0.0, 0.0, 0.0], "m", "shift (after rotating)")


@dataclass
class Container(Box, MeshPlacement):
    """The box that holds the fluid: walls on every face but those of its periodic axes, and
    a mesh's wall inside it (a cylinder, a bowl) where ``mesh`` is given."""

    periodic: list[str] = setting(
        [],
        "",
        'axes along which the fluid wraps around instead of meeting a wall, e.g. ["x"]',
        choices=("x", "y", "z"),
    )


@dataclass
class FluidBlock(MeshPlacement):
    """A block of fluid particles on a regular lattice of the fluid's spacing: a box, the
    ellipsoid inscribed in the box, or the inside of a closed mesh."""

    min: list[float] = setting([0.0, 0.0, 0.0], "m", "lower corner of the block")
    max: list[float] | None = setting(None, "m", "upper corner (or give count instead)")
    count: list[int] | None = setting(None, "", "particles along each axis (instead of max)")
    shape: str = setting(
        "box", "", "box, or the ellipsoid (an ellipse in 2D) inscribed in the box",
        choices=("box", "ellipsoid"),
    )  # fmt: skip
    velocity: list[float] | None = setting(None, "m/s", "initial velocity (default at rest)")


@dataclass
class Obstacle(MeshPlacement):
    """A solid inside the container: a box (min, max) or a closed mesh."""

    min: list[float] | None = setting(None, "m", "lower corner of a box")
    max: list[float] | None = setting(None, "m", "upper corner of a box")


@dataclass
class Body(MeshPlacement):
    """A rigid body moving with the fluid (kapka.bodies): a box, a sphere or a closed mesh."""

    shape: str = setting("box", "", "box or sphere (a disc in 2D), unless mesh is given",
                         choices=("box", "sphere"))  # fmt: skip
    centre: list[float] = setting([0.5, 0.5, 0.5], "m", "centre of a box or sphere")
    size: list[float] = setting(
        [0.1, 0.1, 0.1], "m", "a box's sides, or a sphere's diameter (one value)"
    )
    density: float | None = setting(None, "kg/m^3", "density (or give mass)", low=0.0,
                                    low_open=True)  # fmt: skip
    mass: float | None = setting(None, "kg", "mass (kg per metre of depth in 2D)", low=0.0,
                                 low_open=True)  # fmt: skip
    velocity: list[float] | None = setting(None, "m/s", "initial velocity (default at rest)")


@dataclass
class Inlet:
    """An opening that emits fluid at a velocity normal to it (kapka.inlets)."""

    shape: str = setting(
        "rectangle", "", "rectangle (a segment in 2D) or disc", choices=("rectangle", "disc")
    )
    centre: list[float] = setting([0.0, 0.0, 0.0], "m", "centre of the opening")
    width: float = setting(
        0.1,
        "m",
        "a rectangle's side (the segment's length in 2D), a disc's diameter",
        low=0.0,
        low_open=True,
    )
    height: float | None = setting(
        None, "m", "a rectangle's other side in 3D (default: width)", low=0.0, low_open=True
    )
    velocity: list[float] = setting(
        [0.0, -1.0, 0.0], "m/s", "velocity of the fluid through the opening, normal to it"
    )
    start: float = setting(0.0, "s", "time the inlet opens", low=0.0)
    stop: float | None = setting(None, "s", "time it closes (default: never)", low=0.0)


@dataclass
class Probe:
    """A measuring point recorded every frame (kapka probes FILE prints them)."""

    kind: str = setting(
        "pressure",
        "",
        "pressure at a point, or height of the free surface on the vertical line through the point",
        choices=("pressure", "height"),
    )
    at: list[float] = setting([0.0, 0.0, 0.0], "m", "the point (its y is ignored by height)")
    name: str = setting("", "", "column name (default kind and number)")


@dataclass
class Fluid:
    """Material of the fluid (the seed's parameters)."""

    rest_density: float = setting(1000.0, "kg/m^3", "rest density rho0", low=0.0, low_open=True)
    stiffness: float = setting(
        1.0e5,
        "Pa",
        "EOS stiffness k, p = k (rho/rho0 - 1); aim for k >= rho0 (10 v_max)^2",
        low=0.0,
        low_open=True,
    )
    eos: str = setting(
        "linear",
        "",
        "equation of state: linear (Desbrun 1996) or tait (Becker 2007)",
        choices=("linear", "tait"),
    )
    tait_exponent: float = setting(7.0, "", "exponent gamma of the Tait EOS", low=1.0)
    viscosity: float = setting(
        1.0e-3, "m^2/s", "kinematic viscosity nu (Morris et al. 1997 Laplacian)", low=0.0, high=1.5
    )
    surface_tension: float = setting(0.0, "N/m", "surface tension sigma (water: 0.0728)", low=0.0)
    surface_tension_model: str = setting(
        "morris2000",
        "",
        "force law of the surface tension: "
        + ", ".join(f"{name} ({m.title})" for name, m in SURFACE_TENSIONS.items()),
        choices=tuple(SURFACE_TENSIONS),
    )
    particle_radius: float = setting(
        0.01, "m", "particle radius r; support radius h = 4 r", low=0.0, low_open=True
    )
    spacing: float | None = setting(
        None, "m", "initial spacing of particles (default 2 r)", low=0.0, low_open=True
    )


@dataclass
class Settings:
    """How long and how finely to simulate, and when to give up."""

    duration: float = setting(2.0, "s", "simulated time", low=0.0, low_open=True)
    output_rate: float = setting(
        60.0, "1/s", "recorded frames per simulated second", low=0.0, low_open=True
    )
    cfl: float = setting(
        0.4, "", "CFL number lambda of the time step", low=0.0, low_open=True, high=1.0
    )
    max_time_step: float = setting(
        0.005, "s", "upper bound of the time step", low=0.0, low_open=True
    )
    max_density_error: float = setting(
        0.1,
        "",
        "stop when the average compression (rho - rho0)/rho0 exceeds this",
        low=0.0,
        low_open=True,
    )
    gravity_ramp: float = setting(
        0.0, "s", "grow gravity smoothly from 0 over this time (settles a fluid at rest)", low=0.0
    )
    max_energy_gain: float = setting(
        0.05,
        "",
        "stop when kinetic plus potential energy exceeds its initial value by this fraction",
        low=0.0,
        low_open=True,
    )
    max_lost: float = setting(
        0.01,
        "",
        "stop when more than this fraction of the particles has left the container",
        low=0.0,
        high=1.0,
    )
    solver: str = setting(
        "wcsph",
        "",
        "pressure solver: " + ", ".join(f"{name} ({s.title})" for name, s in SOLVERS.items()),
        choices=tuple(SOLVERS),
    )
    device: str = setting(
        "cpu",
        "",
        "where the particles are computed: cpu, or cuda (an NVIDIA GPU; pip install 'kapka[gpu]')",
        choices=("cpu", "cuda"),
    )


@dataclass
class Walls:
    """How the container and the obstacles act on the fluid (kapka.sph.boundary)."""

    method: str = setting(
        "koschier2017",
        "",
        "boundary method: " + ", ".join(f"{name} ({b.title})" for name, b in BOUNDARIES.items()),
        choices=tuple(BOUNDARIES),
    )
    layers: int = setting(
        2, "", "layers of boundary particles in a wall (akinci2012)", low=1, high=4
    )
    viscosity: float = setting(0.0, "m^2/s", "wall friction (0 = free slip)", low=0.0, high=1.5)
    adhesion: float = setting(
        0.0,
        "N/m",
        "work of adhesion to the walls (Akinci et al. 2013), sigma (1 + cos theta) for the "
        "contact angle theta; 0 = none",
        low=0.0,
        high=1.0,
    )


@dataclass
class Scene:
    """A whole simulation: fluid, container, obstacles and settings."""

    name: str = setting("untitled", "", "name of the scene")
    description: str = setting("", "", "one line about the scene")
    dimension: int = setting(3, "", "2 or 3", choices=(2, 3))
    gravity: float | list[float] = setting(
        9.81, "m/s^2", "gravity: its size along -y (0 switches it off), or a vector"
    )
    simulation: Settings = field(default_factory=Settings)
    fluid: Fluid = field(default_factory=Fluid)
    walls: Walls = field(default_factory=Walls)
    container: Container = field(default_factory=Container)
    blocks: list[FluidBlock] = field(default_factory=list)
    obstacles: list[Obstacle] = field(default_factory=list)
    bodies: list[Body] = field(default_factory=list)
    inlets: list[Inlet] = field(default_factory=list)
    outlets: list[Box] = field(default_factory=list)  # particles entering one are removed
    probes: list[Probe] = field(default_factory=list)
    # the solvers' tables ([dfsph], ...), filled from the registry
    solvers: dict[str, Any] = field(
        default_factory=lambda: {name: cls() for name, cls in solver_sections().items()}
    )
    source: str = field(default="<scene>", compare=False, repr=False)

    def solver_settings(self, name: str):
        """The settings of solver ``name`` (None for a solver without any)."""
        return self.solvers.get(name)

    @property
    def gravity_vector(self) -> tuple[float, float, float]:
        """Gravity as a 3D vector (z = 0 in 2D): (0, -g, 0) for a number g."""
        if isinstance(self.gravity, list):
            return tuple(float(g) for g in [*self.gravity, 0.0, 0.0][:3])
        return (0.0, -self.gravity, 0.0)

    @property
    def gravity_size(self) -> float:
        """|g| (m/s^2)."""
        return math.sqrt(sum(g * g for g in self.gravity_vector))

    def fall_height(self) -> float:
        """The container's extent along gravity (m): the height a fall through it spans; 0
        without gravity."""
        size = self.gravity_size
        if size == 0:
            return 0.0
        c = self.container
        return sum(
            abs(g / size) * (hi - lo)
            for g, lo, hi in zip(self.gravity_vector[: self.dimension], c.min, c.max, strict=True)
        )

    @property
    def boxes(self) -> list[Obstacle]:
        """The obstacles that are boxes."""
        return [o for o in self.obstacles if o.mesh is None]

    @property
    def solid_meshes(self) -> list[Obstacle]:
        """The obstacles that are meshes."""
        return [o for o in self.obstacles if o.mesh is not None]

    def mesh_items(self) -> list[tuple[str, MeshPlacement, bool]]:
        """Every item placed from a mesh file: (its key, the item, whether its mesh must be
        closed: all but the container's)."""
        items = [("container", self.container, False)]
        for key in ("obstacles", "blocks", "bodies"):
            items += [(f"{key}.{i}", item, True) for i, item in enumerate(getattr(self, key))]
        return [(where, item, closed) for where, item, closed in items if item.mesh is not None]

    def probe_names(self) -> list[str]:
        """Column names of the probes: their name, else kind and number."""
        return [p.name or f"{p.kind}_{i}" for i, p in enumerate(self.probes)]

    @property
    def spacing(self) -> float:
        return self.fluid.spacing or 2.0 * self.fluid.particle_radius

    @property
    def support_radius(self) -> float:
        return 4.0 * self.fluid.particle_radius

    def block_corners(self, block: FluidBlock) -> tuple[list[float], list[float]]:
        """Lower and upper corner of a block (from max, or from count x spacing)."""
        if block.max is not None:
            return block.min, block.max
        return block.min, [
            lo + n * self.spacing for lo, n in zip(block.min, block.count, strict=True)
        ]

    def fluid_particle_estimate(self) -> int:
        total = 0
        for block in self.blocks:
            if block.mesh is not None:  # at most its container's worth
                continue
            lower, upper = self.block_corners(block)
            cells = math.prod(
                max(1, math.floor((hi - lo) / self.spacing + 1e-6))
                for lo, hi in zip(lower, upper, strict=True)
            )
            # an ellipse fills pi / 4 of its box, an ellipsoid pi / 6
            share = 1.0 if block.shape == "box" else math.pi / (4 if self.dimension == 2 else 6)
            total += math.ceil(share * cells)
        return total

    def to_dict(self) -> dict:
        """The scene as TOML data: the solvers' tables at the top level, no None values."""
        data = dataclasses.asdict(self)
        data.pop("source")
        data |= data.pop("solvers")
        return _drop_none(data)

    def to_toml(self) -> str:
        return tomli_w.dumps(self.to_dict())


@dataclass(frozen=True)
class FieldInfo:
    """One scene field as the CLI, the manual and the GUI see it."""

    key: str
    type: str
    default: Any
    unit: str
    doc: str
    low: float | None
    high: float | None
    choices: tuple
    low_open: bool = False  # the value must exceed low, not merely reach it


def schema(cls=Scene, prefix: str = "") -> list[FieldInfo]:
    """Every scalar field of the scene schema with its dotted key, default, unit and doc."""
    out = []
    hints = get_type_hints(cls)
    defaults = cls()
    for f in dataclasses.fields(cls):
        hint = hints[f.name]
        if (
            f.name in ("source", "solvers")
            or get_origin(hint) is list
            and dataclasses.is_dataclass(get_args(hint)[0])
        ):
            continue
        if dataclasses.is_dataclass(hint):
            out += schema(hint, prefix + f.name + ".")
            continue
        m = f.metadata
        type_name = getattr(hint, "__name__", str(hint).replace("typing.", ""))
        out.append(
            FieldInfo(
                prefix + f.name,
                type_name,
                getattr(defaults, f.name),
                m["unit"],
                m["doc"],
                m["low"],
                m["high"],
                m["choices"],
                m["low_open"],
            )
        )
    if cls is Scene:
        for name, section in solver_sections().items():
            out += schema(section, name + ".")
    return out


def _drop_none(value):
    if isinstance(value, dict):
        return {k: _drop_none(v) for k, v in value.items() if v is not None}
    if isinstance(value, list):
        return [_drop_none(v) for v in value]
    return value
