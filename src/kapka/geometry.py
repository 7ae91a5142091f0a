"""2D scenes in 3D: the viewer, the exporters and the renderer place them in the plane z = 0."""

from __future__ import annotations

import numpy as np


def to_3d(values) -> np.ndarray:
    """Rows of 2 or 3 coordinates, or one point, in 3D (z = 0 where there was none); a new
    array of the same float type (float64 for lists)."""
    values = np.asarray(values)
    if values.dtype.kind != "f":
        values = values.astype(np.float64)
    out = np.zeros((*values.shape[:-1], 3), values.dtype)
    out[..., : values.shape[-1]] = values
    return out


def box_corners(lower, upper) -> np.ndarray:
    """The 8 corners (8, 3) of the box from ``lower`` to ``upper``; corner k takes the upper
    coordinate along axis a where bit 2 - a of k is set."""
    lo, hi = to_3d(lower), to_3d(upper)
    return np.array(
        [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    )
