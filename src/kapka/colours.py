"""Colour maps and colour ranges shared by the GUI and the renderer."""

from __future__ import annotations

import math

import numpy as np

# viridis at 0, 0.1, ..., 1 (matplotlib's colour map, sampled)
VIRIDIS = np.array(
    [
        (68, 1, 84),
        (72, 36, 117),
        (65, 68, 135),
        (53, 95, 141),
        (42, 120, 142),
        (33, 145, 140),
        (34, 168, 132),
        (68, 191, 112),
        (122, 209, 81),
        (189, 223, 38),
        (253, 231, 37),
    ],
    float,
)
COLOUR_BY = ("speed", "density", "none")
UNITS = {"speed": "m/s", "density": "kg/m^3"}
WATER = (40, 110, 200)  # the colour of particles coloured by nothing
DENSITY_SPAN = 0.05  # the density scale spans rest density -5 % .. +5 %


def colour_map(values: np.ndarray, low: float, high: float) -> np.ndarray:
    """uint8 RGB colours of ``values`` on viridis over [low, high]."""
    t = np.clip((values - low) / (high - low), 0.0, 1.0) if high > low else np.zeros(len(values))
    x = t * (len(VIRIDIS) - 1)
    i = np.minimum(x.astype(int), len(VIRIDIS) - 2)
    f = (x - i)[:, None]
    return ((1 - f) * VIRIDIS[i] + f * VIRIDIS[i + 1]).astype(np.uint8)


def default_range(scene, colour_by: str) -> tuple[float, float]:
    """The fixed colour range of a scene's runs, the same before, during and after the run:
    speed from 0 to the fastest speed the scene sets up (a fall through the container,
    sqrt(2 |g| H), or its blocks', bodies' and inlets' velocities; 1 m/s if none), density
    rest density +- DENSITY_SPAN."""
    if colour_by == "density":
        rho0 = scene.fluid.rest_density
        return rho0 * (1 - DENSITY_SPAN), rho0 * (1 + DENSITY_SPAN)
    given = [item.velocity for item in [*scene.blocks, *scene.bodies] if item.velocity]
    given += [inlet.velocity for inlet in scene.inlets]
    speeds = [math.sqrt(2 * scene.gravity_size * scene.fall_height())]
    speeds += [math.hypot(*v) for v in given]
    return 0.0, max(speeds) or 1.0
