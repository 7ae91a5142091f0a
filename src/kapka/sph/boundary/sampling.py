"""Boundary particles on the fluid's lattice: the container's walls and solid boxes.

Shared by every boundary method that samples its solids with particles.
"""

import numpy as np


def _axis_coords(lo: float, hi: float, spacing: float, layers: int) -> tuple[np.ndarray, int]:
    """Lattice coordinates inside [lo, hi] plus ``layers`` outside each end; count inside."""
    n = max(1, round((hi - lo) / spacing))
    step = (hi - lo) / n
    inside = lo + (np.arange(n) + 0.5) * step
    below = lo - (np.arange(layers)[::-1] + 0.5) * spacing
    above = hi + (np.arange(layers) + 0.5) * spacing
    return np.concatenate([below, inside, above]), n


def container_walls(lower, upper, spacing: float, layers: int) -> np.ndarray:
    """Particles filling ``layers`` lattice layers outside every face of the box [lower, upper].

    Each axis a contributes the two slabs beyond its faces; along axes before a the slab spans
    only the box, along axes after a also the walls, so edges and corners are sampled once.
    """
    d = len(lower)
    axes = [_axis_coords(lower[a], upper[a], spacing, layers) for a in range(d)]
    parts = []
    for a in range(d):
        coords = []
        for b, (c, n) in enumerate(axes):
            if b == a:
                coords.append(np.concatenate([c[:layers], c[layers + n :]]))
            elif b < a:
                coords.append(c[layers : layers + n])
            else:
                coords.append(c)
        mesh = np.meshgrid(*coords, indexing="ij")
        parts.append(np.stack([m.ravel() for m in mesh], axis=1))
    return _as_xyz(np.concatenate(parts))


def solid_box(lower, upper, spacing: float, layers: int) -> np.ndarray:
    """Particles in the outer ``layers`` lattice layers inside the box [lower, upper] (a shell)."""
    d = len(lower)
    coords, counts = zip(
        *(_axis_coords(lower[a], upper[a], spacing, 0) for a in range(d)), strict=True
    )
    mesh = np.meshgrid(*coords, indexing="ij")
    index = np.meshgrid(*(np.arange(n) for n in counts), indexing="ij")
    shell = np.zeros(mesh[0].shape, bool)
    for a in range(d):
        shell |= (index[a] < layers) | (index[a] >= counts[a] - layers)
    return _as_xyz(np.stack([m[shell] for m in mesh], axis=1))


def inside_box(x: np.ndarray, lower, upper, margin: float = 0.0) -> np.ndarray:
    """Mask of the points (n, 3) that lie inside the box grown by ``margin``."""
    d = len(lower)
    mask = np.ones(x.shape[0], bool)
    for a in range(d):
        mask &= (x[:, a] > lower[a] - margin) & (x[:, a] < upper[a] + margin)
    return mask


def _as_xyz(points: np.ndarray) -> np.ndarray:
    out = np.zeros((points.shape[0], 3), np.float32)
    out[:, : points.shape[1]] = points
    return out
