"""Boundary methods acting together: the density map's boxes (kapka.sph.boundary.
koschier2017), the boundary particles of a scene's meshes (kapka.sph.boundary.akinci2012,
kapka.meshes), which no box integral describes, and those of its rigid bodies
(kapka.bodies). Each part writes its sums where its own ``count`` is positive; the whole adds
them there. On the GPU the same sums run as the two-target loops below."""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from ..targets import flatnonzero, on_device, two_targets, zeros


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
        if on_device(x):
            self.count = zeros(x.shape[0], np.int32, like=x)
            for part in self.parts:
                add_values(self.count, part.count)
        else:
            self.count = sum(part.count for part in self.parts)
        self.near = flatnonzero(self.count)

    def keep_inside(self, x: np.ndarray, v: np.ndarray) -> int:
        return sum(part.keep_inside(x, v) for part in self.parts)

    def volume_sums(self, x: np.ndarray, out: np.ndarray) -> None:
        self._add(lambda part, arrays: part.volume_sums(x, *arrays), (out,))

    def volume_and_gradient_sums(self, x: np.ndarray, out: np.ndarray, grad: np.ndarray) -> None:
        self._add(lambda part, arrays: part.volume_and_gradient_sums(x, *arrays), (out, grad))

    def forces(self, x, v, rho, p, mat, out) -> None:
        self._add(lambda part, arrays: part.forces(x, v, rho, p, mat, *arrays), (out,))

    def adhesion_energy(self, x: np.ndarray) -> float:
        return sum(part.adhesion_energy(x) for part in self.parts)

    def _add(self, call, outs) -> None:
        """Every part's sums added into ``outs`` where it has any (zero where none has)."""
        if on_device(outs[0]):
            return self._add_on_device(call, outs)
        for out in outs:
            out[self.near] = 0.0
        extra = [np.empty_like(out) for out in outs]
        for part in self.parts:
            call(part, extra)
            rows = part.near
            for out, more in zip(outs, extra, strict=True):
                out[rows] += more[rows]

    def _add_on_device(self, call, outs) -> None:
        """:meth:`_add` with device arrays."""
        from numba import cuda

        for out in outs:
            (zero_rows_at if out.ndim == 2 else zero_values_at)(out, self.near)
        extra = [cuda.device_array_like(out) for out in outs]
        for part in self.parts:
            call(part, extra)
            for out, more in zip(outs, extra, strict=True):
                (add_rows_at if out.ndim == 2 else add_values_at)(out, more, part.near)


@njit(cache=True, inline="always")
def add_value(i, out, values):
    out[i] += values[i]


@two_targets(add_value)
@njit(cache=True, parallel=True)
def add_values(out, values):
    """out += values (1D)."""
    for i in prange(out.shape[0]):
        add_value(i, out, values)


@njit(cache=True, inline="always")
def zero_value_at(m, out, rows):
    out[rows[m]] = 0.0


@two_targets(zero_value_at, trips=lambda out, rows: rows.shape[0])
@njit(cache=True, parallel=True)
def zero_values_at(out, rows):
    """out[rows] = 0 (1D)."""
    for m in prange(rows.shape[0]):
        zero_value_at(m, out, rows)


@njit(cache=True, inline="always")
def zero_row_at(m, out, rows):
    for c in range(out.shape[1]):
        out[rows[m], c] = 0.0


@two_targets(zero_row_at, trips=lambda out, rows: rows.shape[0])
@njit(cache=True, parallel=True)
def zero_rows_at(out, rows):
    """out[rows] = 0 (2D)."""
    for m in prange(rows.shape[0]):
        zero_row_at(m, out, rows)


@njit(cache=True, inline="always")
def add_value_at(m, out, more, rows):
    out[rows[m]] += more[rows[m]]


@two_targets(add_value_at, trips=lambda out, more, rows: rows.shape[0])
@njit(cache=True, parallel=True)
def add_values_at(out, more, rows):
    """out[rows] += more[rows] (1D)."""
    for m in prange(rows.shape[0]):
        add_value_at(m, out, more, rows)


@njit(cache=True, inline="always")
def add_row_at(m, out, more, rows):
    for c in range(out.shape[1]):
        out[rows[m], c] += more[rows[m], c]


@two_targets(add_row_at, trips=lambda out, more, rows: rows.shape[0])
@njit(cache=True, parallel=True)
def add_rows_at(out, more, rows):
    """out[rows] += more[rows] (2D)."""
    for m in prange(rows.shape[0]):
        add_row_at(m, out, more, rows)
