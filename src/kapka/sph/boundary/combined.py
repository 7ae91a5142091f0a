"""Boundary methods acting together: the density map's boxes (kapka.sph.boundary.
koschier2017), the boundary particles of a scene's meshes (kapka.sph.boundary.akinci2012,
kapka.meshes), which no box integral describes, and those of its rigid bodies
(kapka.bodies). Each part writes its sums where its own ``count`` is positive; the whole adds
them there."""

from __future__ import annotations

import numpy as np


class Combined:
    """Several boundary methods as one (the package's interface); ``x`` holds the particles
    of the parts that stay where they are (a moving part has ``moves`` true)."""

    def __init__(self, *parts):
        self.parts = parts
        self.title, self.label = parts[0].title, " + ".join(p.label for p in parts)
        self.x = np.concatenate(
            [np.zeros((0, 3), np.float32)] + [p.x for p in parts if not getattr(p, "moves", False)]
        )
        self.count = np.zeros(0, np.int32)
        self.near = np.zeros(0, np.int64)

    def find_neighbours(self, x: np.ndarray) -> None:
        for part in self.parts:
            part.find_neighbours(x)
        self.count = sum(part.count for part in self.parts)
        self.near = np.flatnonzero(self.count)

    def keep_inside(self, x: np.ndarray, v: np.ndarray) -> int:
        return sum(part.keep_inside(x, v) for part in self.parts)

    def volume_sums(self, x: np.ndarray, out: np.ndarray) -> None:
        self._add(lambda part, arrays: part.volume_sums(x, *arrays), (out,))

    def volume_and_gradient_sums(self, x: np.ndarray, out: np.ndarray, grad: np.ndarray) -> None:
        self._add(lambda part, arrays: part.volume_and_gradient_sums(x, *arrays), (out, grad))

    def forces(self, x, v, rho, p, mat, out) -> None:
        self._add(lambda part, arrays: part.forces(x, v, rho, p, mat, *arrays), (out,))

    def _add(self, call, outs) -> None:
        """Every part's sums added into ``outs`` where it has any (zero where none has)."""
        for out in outs:
            out[self.near] = 0.0
        extra = [np.empty_like(out) for out in outs]
        for part in self.parts:
            call(part, extra)
            rows = part.near
            for out, more in zip(outs, extra, strict=True):
                out[rows] += more[rows]
