"""Two boundary methods acting together: the density map's boxes (kapka.sph.boundary.
koschier2017) and the boundary particles of a scene's meshes (kapka.sph.boundary.akinci2012,
kapka.meshes), which no box integral describes. Each part writes its sums where its own
``count`` is positive; the whole adds them there."""

from __future__ import annotations

import numpy as np


class Combined:
    """``boxes`` and ``particles``, two boundary methods, as one (the package's interface)."""

    def __init__(self, boxes, particles):
        self.parts = (boxes, particles)
        self.title, self.label = boxes.title, f"{boxes.label} + mesh particles"
        self.x = particles.x
        self.count = np.zeros(0, np.int32)
        self.near = np.zeros(0, np.int64)

    def find_neighbours(self, x: np.ndarray) -> None:
        for part in self.parts:
            part.find_neighbours(x)
        self.count = self.parts[0].count + self.parts[1].count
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
        """The first part's sums into ``outs``, the second's added where it has any."""
        boxes, particles = self.parts
        call(boxes, outs)
        extra = [np.empty_like(out) for out in outs]
        call(particles, extra)
        rows = particles.near
        alone = boxes.count[rows] == 0
        for out, more in zip(outs, extra, strict=True):
            out[rows[alone]] = more[rows[alone]]
            out[rows[~alone]] += more[rows[~alone]]
