"""Colour maps shared by the GUI and the renderer (no dependencies beyond NumPy)."""

from __future__ import annotations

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


def colour_map(values: np.ndarray, low: float, high: float) -> np.ndarray:
    """uint8 RGB colours of ``values`` on viridis over [low, high]."""
    t = np.clip((values - low) / (high - low), 0.0, 1.0) if high > low else np.zeros(len(values))
    x = t * (len(VIRIDIS) - 1)
    i = np.minimum(x.astype(int), len(VIRIDIS) - 2)
    f = (x - i)[:, None]
    return ((1 - f) * VIRIDIS[i] + f * VIRIDIS[i + 1]).astype(np.uint8)
