"""The options of surface reconstruction and rendering, declared once: the command line's
``kapka surface`` and ``kapka render`` options are generated from these dataclasses (their
defaults, help and choices), and the Python API takes the same objects."""

from __future__ import annotations

from dataclasses import dataclass

from ..colours import UNITS
from ..sph.setting import setting
from .frames import ExportError


@dataclass
class SurfaceOptions:
    """Reconstruction settings; lengths in particle radii (half the particle spacing)."""

    cube_size: float = setting(0.75, "r", "marching cubes cell edge")
    smoothing_length: float = setting(2.0, "r", "kernel support / 2 (2.0 = kapka's h)")
    iso: float = setting(0.6, "", "iso-surface, fraction of the rest density")
    smoothing_iterations: int = setting(25, "", "weighted Laplacian smoothing of the vertices")
    normal_smoothing_iterations: int = setting(10, "", "smoothing iterations of the normals")
    decimate: bool = setting(False, "", "barnacle decimation and clean-up: fewer triangles")

    def check(self) -> None:
        for name, value, low in (
            ("cube size", self.cube_size, 0.05),
            ("smoothing length", self.smoothing_length, 0.5),
            ("iso", self.iso, 0.01),
        ):
            if not value >= low:
                raise ExportError(f"surface {name} must be at least {low} (got {value})")
        if self.smoothing_iterations < 0 or self.normal_smoothing_iterations < 0:
            raise ExportError("smoothing iterations must be 0 or more")


@dataclass
class View:
    """What the picture shows and how."""

    width: int = setting(1280, "px", "picture width")
    height: int = setting(720, "px", "picture height")
    azimuth: float = setting(30.0, "deg", "camera angle about the vertical")
    elevation: float = setting(20.0, "deg", "camera angle above the horizontal")
    zoom: float = setting(1.0, "", "> 1 comes closer")
    colour_by: str = setting(
        "speed", "", "colour the particles by", choices=("speed", "density", "none")
    )
    value_range: tuple[float, float] | None = None  # colour range; None picks one
    surface: bool = setting(False, "", "render the reconstructed surface mesh instead")

    def check(self) -> None:
        if not (16 <= self.width <= 7680 and 16 <= self.height <= 4320):
            raise ExportError(
                f"picture size {self.width}x{self.height}: width 16 to 7680, height 16 to 4320"
            )
        if self.colour_by not in (*UNITS, "none"):
            raise ExportError(f"--colour {self.colour_by}: choose speed, density or none")
        if not self.zoom > 0:
            raise ExportError(f"--zoom {self.zoom}: must be positive")
        if self.value_range and not self.value_range[1] > self.value_range[0]:
            low, high = self.value_range
            raise ExportError(f"--range {low:g}:{high:g}: HIGH must exceed LOW")
