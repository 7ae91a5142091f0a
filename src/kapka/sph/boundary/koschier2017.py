"""Solid walls as a density map (Koschier & Bender 2017, "Density maps for improved SPH
boundary handling"), evaluated exactly for the scene's boxes: no boundary particles.

The wall's share of a fluid particle's density is the kernel integral over the solid,
rho_i = sum_j m_j W_ij + gamma rho0 Psi(x_i),  Psi(x) = int_solid W(x - y) dy  (2017, Eq. 7
with their smoothing function 1 inside the solid), the continuum limit of Akinci's
sum_b V_b W_ib; its gradient gamma grad Psi replaces sum_b V_b grad W_ib in the pressure
terms (gamma: see the end). The solid is the outside
of the container plus the obstacles (clipped to the container, overlaps counted once), a sum
of axis-aligned boxes with signs, and over a box Psi is a signed sum of the kernel's
distribution function at the box's corners (kapka.sph.boundary.kernel_integrals): no grid of
SDF samples, no set-up beyond the tables, and exact up to their trilinear interpolation
(< 1e-4 of rho0).

Where the solvers need more than Psi and grad Psi, each face within reach of a particle acts
as a half-space with the tabulated moments T0 = int grad W (x - y)^T and
N = int 2 s_n (s . grad W) / (|s|^2 + 0.01 h^2) (kapka.sph.boundary.kernel_integrals), scaled
together so that their psi adds up to the exact Psi (a corner is not counted twice):

- WCSPH's wall pressure with the hydrostatic mirror p_b = p_i + rho_i g . (x_b - x_i) of
  kapka.sph.boundary.akinci2012: -rho0 / rho_i^2 gamma (2 p_i grad Psi - xi rho_i T0 g);
- no-slip friction: Morris' Laplacian (kapka.sph.viscosity) against the velocity mirrored
  into the wall, v(y) = -v_i (depth of y behind the real surface) / d_i (Morris et al. 1997,
  Sec. 3.3, in the continuum), so v_i - v(y) = v_i s_n / d_i and the wall adds
  walls.viscosity gamma N v_i / d_i, d_i the particle's distance from the real surface (at
  least half a diameter, a lattice's first row, which keeps the term bounded).

The pressure push stops the fluid, but not a lone splash particle: its density, its own share
plus the wall's half-space, stays below rho0 even on the wall's surface, so its pressure is
zero. A contact stops it instead: a fluid particle whose centre comes closer than half its
radius to a solid (the fluid at rest keeps one radius) is put back at that distance and loses
its velocity into the solid (an inelastic collision, as in Mueller et al. 2003, Sec. 6, and as
SPlisHSPlasH puts back particles that entered its maps), so no particle reaches a wall.

As with the boundary particles, a fluid particle on its lattice next to a flat wall would not
sit at exactly the rest density (the lattice's discrete half-sum is not the continuous one):
the kernel's wall lies a little behind the real one and Psi is scaled so that it does and its
density changes with height as the lattice's would, and a third constant makes WCSPH's
hydrostatic wall pressure exact on the lattice; all come from the kernel and the lattice alone
(:func:`flat_wall_fit`).
"""

from __future__ import annotations

import itertools
from typing import NamedTuple

import numpy as np
from numba import njit, prange

from ..grid import GridGeometry
from ..kernels import kernel_constant, kernel_w
from ..material import Material
from ..targets import empty, flatnonzero, two_targets
from . import adhesion
from .kernel_integrals import NODES, box_tables, half_space_tables
from .sampling import fluid_rows, lattice_rows_moment, lattice_rows_sum, obstacle_corners


class Koschier2017:
    """The container and obstacles as signed boxes, with the kernel's integral tables."""

    title = "the solids' kernel integral, a density map, Koschier & Bender 2017"
    label = "density map"  # in benchmark rows
    samples_meshes = False  # boxes only: kapka.sph.boundary.combined adds mesh particles

    def __init__(self, scene, geometry: GridGeometry, material: Material, diameter: float):
        d = material.dimension
        self.h = material.h
        self.dimension = d
        volume = material.mass / material.rest_density
        self.fit = flat_wall_fit(d, diameter, self.h, volume)
        self.diameter = diameter
        self.contact = 0.25 * diameter  # the contact's distance: half a particle radius
        offset = self.fit.offset
        c = scene.container
        self.container = (_xyz(c.min, -np.inf), _xyz(c.max, np.inf))
        for axis in c.periodic:  # no faces along a periodic axis
            a = "xyz".index(axis)
            self.container[0][a], self.container[1][a] = -np.inf, np.inf
        self.obstacles = obstacle_corners(scene.boxes)
        # the solids as the kernel sees them: every surface ``offset`` behind the real one,
        # except where an obstacle stands on the container's walls
        lower, upper = self.container[0] - offset, self.container[1] + offset
        boxes = [(lower, upper, -1.0)]  # Psi = 1 - (the kernel's integral over the inside)
        solids = []
        for lo, hi in self.obstacles:
            lo = np.where(lo <= self.container[0], lower, lo + offset)
            hi = np.where(hi >= self.container[1], upper, hi - offset)
            if np.all(hi > lo):
                solids.append((lo, hi))
        for k, (lo, hi) in enumerate(solids):
            boxes.append((lo, hi, 1.0))
            for lo2, hi2 in solids[:k]:  # a pair's overlap once only
                a, b = np.maximum(lo, lo2), np.minimum(hi, hi2)
                if np.all(b > a):
                    boxes.append((a, b, -1.0))
        # the boxes whose reach is the boundary's: every other one (overlaps, edges,
        # corners) lies inside them
        self.reach_lower = np.array([lower] + [lo for lo, _ in solids])
        self.reach_upper = np.array([upper] + [hi for _, hi in solids])
        F, G = box_tables(d)
        shape = F.shape + (1,) * (3 - d)  # 2D tables as (n, n, 1)
        self.F = np.ascontiguousarray(F.reshape(shape), np.float32)
        self.G = np.ascontiguousarray(G.reshape(shape), np.float32)
        self._adhesion_to(scene.walls.adhesion, boxes, material.mass)
        corners = CornerFit(d, diameter, self.h, volume, self.fit, self.F, self.G)
        boxes += corners.boxes(lower, upper)
        self.box_lower = np.array([b[0] for b in boxes])
        self.box_upper = np.array([b[1] for b in boxes])
        self.box_sign = np.array([b[2] for b in boxes])
        self.faces = _faces(lower, upper, solids, d, self.h)
        self.half = half_space_tables(d)
        self.x = np.zeros((0, 3), np.float32)  # no boundary particles
        self.count = np.zeros(0, np.int32)
        self.near = np.zeros(0, np.int64)

    def find_neighbours(self, x: np.ndarray) -> None:
        """Which fluid particles have a solid within reach (count 1) and which not (0)."""
        if self.count.shape[0] != x.shape[0]:
            self.count = empty(x.shape[0], np.int32, like=x)
        within_reach(x, self.reach_lower, self.reach_upper, self.h, self.count)
        self.near = flatnonzero(self.count)

    def _adhesion_to(self, work: float, solids: list, mass: float) -> None:
        """The adhesion (kapka.sph.boundary.adhesion) to the solid's boxes ``solids`` (no
        corner weights: those make the density right, the potential is exact without)."""
        d = self.dimension
        self.adhesion = adhesion.continuum_strength(
            work, d, self.diameter, self.h, mass, self.fit.offset
        )
        self.mass = mass
        tables = (np.zeros((1, 1, 1)),) * 2  # none without adhesion
        if self.adhesion:  # 2D tables as (n, n, 1)
            tables = (T.reshape(T.shape + (1,) * (3 - d)) for T in adhesion.box_tables(d))
        self.adhesion_F, self.adhesion_G = (np.ascontiguousarray(T, np.float32) for T in tables)
        self.solid_lower = np.array([b[0] for b in solids])
        self.solid_upper = np.array([b[1] for b in solids])
        self.solid_sign = np.array([b[2] for b in solids])

    def keep_inside(self, x: np.ndarray, v: np.ndarray) -> int:
        """The contact of the module docstring; returns how many particles it stopped."""
        lower, upper = self.container
        return project_out(x, v, lower, upper, self.obstacles, self.dimension, self.contact)

    def volume_sums(self, x: np.ndarray, out: np.ndarray) -> None:
        """out_i = gamma Psi(x_i) (float64), written where count_i > 0 only."""
        grad = np.empty((0, 3))
        psi_sums(x, self.near, *self._boxes, self.fit.gamma, False, out, grad)

    def volume_and_gradient_sums(self, x: np.ndarray, out: np.ndarray, grad: np.ndarray) -> None:
        """out_i = gamma Psi(x_i) and grad_i = gamma grad Psi(x_i) (float64), written where
        count_i > 0 only."""
        psi_sums(x, self.near, *self._boxes, self.fit.gamma, True, out, grad)

    def forces(self, x, v, rho, p, mat: Material, out) -> None:
        """out_i = the wall's pressure push and friction (float64), written where count_i > 0
        only."""
        fit = self.fit
        args = (self.near, *self._boxes, fit.gamma, fit.xi, self.faces, self.half, fit.offset)
        args += (0.5 * self.diameter, *self._solids, self.adhesion)
        wall_forces(x, v, rho, p, *args, mat, out)

    def adhesion_energy(self, x: np.ndarray) -> float:
        """The adhesion's potential energy -m c sum_i Psi_phi(x_i) (J;
        kapka.sph.boundary.adhesion), 0 without."""
        if self.adhesion == 0.0 or self.near.shape[0] == 0:
            return 0.0
        total = solid_sums(x, self.near, *self._solids, 1.0 / self.h, self.dimension)
        return -self.adhesion * self.mass * total

    @property
    def _solids(self) -> tuple:
        """The solid's boxes and phi's tables, for psi_at."""
        solids = (self.solid_lower, self.solid_upper, self.solid_sign)
        return *solids, self.adhesion_F, self.adhesion_G

    @property
    def _boxes(self) -> tuple:
        """The arguments of psi_at after the point."""
        boxes = (self.box_lower, self.box_upper, self.box_sign)
        return (*boxes, 1.0 / self.h, self.F, self.G, self.dimension)


class WallFit(NamedTuple):
    """The constants that make the continuous wall act on a fluid lattice at rest next to a
    flat wall as the lattice's own continuation would (:func:`flat_wall_fit`)."""

    offset: float  # depth delta of the kernel's wall surface behind the real one (m)
    gamma: float  # scale of Psi
    xi: float  # scale of WCSPH's hydrostatic mirror term


def flat_wall_fit(dimension: int, diameter: float, h: float, volume: float) -> WallFit:
    """Three conditions on the first row y_1 = D/2 of a fluid lattice at rest on a flat wall
    (V = ``volume``, sums over the lattice's fluid points j):

    - it sits at exactly rho0: gamma psi((y_1 + delta) / h) = 1 - V sum_j W_1j;
    - its density changes with its height as the lattice's would, so that a constant pressure
      pushes it by nothing: gamma grad Psi = -V sum_j grad W_1j;
    - a hydrostatic pressure p = p_1 + rho0 g . (x - x_1) pushes it by exactly -g:
      xi T0 = -I - V sum_j grad W_1j (x_1 - x_j)^T along the normal.

    For h = 2 D: delta = 0.23 D, gamma = 1.6 and xi = 0.94 (2D and 3D); the second row is
    then within 0.02% of rho0.
    """
    q, half = np.linspace(0.0, 1.0, NODES + 1), half_space_tables(dimension)
    F = box_tables(dimension)[0]
    line = F[(-1,) * (dimension - 1) + (slice(None),)]  # F(1, u), as psi_at interpolates it

    def table(row, y):
        if row == 0:  # psi(y) = 1 - F(1, y / h)
            return 1.0 - float(np.interp(y / h, np.linspace(-1.0, 1.0, NODES + 1), line))
        return float(np.interp(y / h, q, half[row], right=0.0))

    def slope(y):  # d psi / dy
        step = 1e-4 * h
        return (table(0, y + step) - table(0, y - step)) / (2 * step)

    rows = fluid_rows(diameter, h)
    need = 1.0 - volume * lattice_rows_sum(dimension, diameter, h, rows, rows[0])
    rate = -volume * lattice_rows_moment(dimension, diameter, h, rows, rows[0], 1)

    def mismatch(y):  # psi / psi' against the lattice's ratio; rises with y
        return table(0, y) / slope(y) - need / rate

    low, high = 0.05 * h, 0.95 * h  # the first row's distance from the kernel's wall
    for _ in range(60):  # bisection
        middle = 0.5 * (low + high)
        if mismatch(middle) < 0.0:
            low = middle
        else:
            high = middle
    first = 0.5 * (low + high)
    gamma = need / table(0, first)
    moment = volume * lattice_rows_moment(dimension, diameter, h, rows, rows[0], 2)
    xi = (-1.0 - moment) / (gamma * table(1, first))
    return WallFit(first - rows[0], gamma, xi)


class CornerFit:
    """Weights of the container's edges and corners in Psi, so that the particle of a fluid
    lattice at rest next to two walls (an edge; a corner in 2D) or three (a 3D corner) sits at
    rho0 as one next to one wall does (:func:`flat_wall_fit`).

    Psi of the container counts the solid behind two walls once, as the kernel's integral; the
    lattice's missing points there are a sum, and the flat walls' fit does not make the two
    agree: the edge particle started 0.73% dense, the 3D corner one 2.1% (h = 2 D). Adding the
    edge's quadrant {x_a < lo_a, x_b < lo_b} as a box of weight w_edge (and the corner's octant
    with w_corner, fitted after the edges) makes both exact; the second rows are within 0.02%.
    """

    def __init__(self, dimension, diameter, h, volume, fit: WallFit, F, G):
        self.dimension, self.d, self.h = dimension, diameter, h
        self.volume, self.fit, self.F, self.G = volume, fit, F, G
        near = np.full(3, 0.5 * diameter)  # the lattice point next to the walls at 0
        offset = np.full(3, -fit.offset)
        edge = [(np.full(3, -np.inf), np.array([offset[0], offset[1], np.inf]))]
        self.edge_weight = self._weight([], edge, 2, near)
        self.corner_weight = 0.0
        if dimension == 3:
            edges = [
                (np.full(3, -np.inf), np.where(np.arange(3) == skip, np.inf, offset))
                for skip in range(3)
            ]
            fitted = [(lo, hi, self.edge_weight) for lo, hi in edges]
            octant = [(np.full(3, -np.inf), offset)]
            self.corner_weight = self._weight(fitted, octant, 3, near)

    def boxes(self, lower, upper) -> list[tuple]:
        """The weighted boxes of every edge and corner of the container [lower, upper] (the
        kernel's walls), behind its faces; an axis without faces (periodic) has none."""
        out = []
        walled = [a for a in range(self.dimension) if np.isfinite(lower[a])]
        for axes, weight in ((2, self.edge_weight), (3, self.corner_weight)):
            for chosen in itertools.combinations(walled, axes):
                for sides in itertools.product((0, 1), repeat=axes):
                    lo, hi = np.full(3, -np.inf), np.full(3, np.inf)
                    for a, side in zip(chosen, sides, strict=True):
                        if side == 0:
                            hi[a] = lower[a]
                        else:
                            lo[a] = upper[a]
                    out.append((lo, hi, weight))
        return out

    def _weight(self, fitted, added, axes, point) -> float:
        """The weight of the box ``added`` that makes the lattice point ``point`` next to
        ``axes`` walls at 0 sit at rho0, with the boxes ``fitted`` (lo, hi, weight) in."""
        d, h = self.dimension, self.h
        inv_h = 1.0 / h
        reach = int(np.ceil(h / self.d)) + 1
        walls = np.arange(d) < axes
        coords = [np.arange(0, reach + 1) + 0.5 if wall else np.arange(-reach, reach + 1)
                  for wall in walls]  # fmt: skip
        grid = np.stack(np.meshgrid(*coords, indexing="ij"), -1).reshape(-1, d) * self.d
        x = np.zeros(3)
        x[:d] = np.where(walls, point[:d], 0.0)
        r = np.linalg.norm(grid - x[:d], axis=1)
        sigma = kernel_constant(d, h)
        fluid = self.volume * sum(kernel_w(float(ri), inv_h, sigma) for ri in r)
        inside = np.full(3, -np.inf)
        inside[:d] = np.where(walls, -self.fit.offset, -np.inf)
        psi = 1.0 - self._integral(x, inside, np.full(3, np.inf))
        psi += sum(w * self._integral(x, lo, hi) for lo, hi, w in fitted)
        excess = fluid + self.fit.gamma * psi - 1.0
        part = sum(self._integral(x, lo, hi) for lo, hi in added)
        return -excess / (self.fit.gamma * part)

    def _integral(self, x, lo, hi) -> float:
        return box_integral(
            x[0], x[1], x[2], np.asarray(lo, float), np.asarray(hi, float), 1.0 / self.h,
            self.F, self.G, self.dimension, False,
        )[0]  # fmt: skip


def _xyz(values, fill: float) -> np.ndarray:
    """A d-vector as three components; the missing z of a 2D scene spans everything."""
    out = np.full(3, fill)
    out[: len(values)] = values
    return out


def _faces(lower, upper, solids, d: int, h: float) -> np.ndarray:
    """One row per wall face: axis, position, orientation (+1: the fluid lies on the side of
    larger coordinates), then the range of the other coordinates in which the face acts."""
    rows = []
    unbounded = [-np.inf] * 3 + [np.inf] * 3
    for axis in range(d):
        rows.append([axis, lower[axis], 1.0, *unbounded])
        rows.append([axis, upper[axis], -1.0, *unbounded])
    for lo, hi in solids:
        reach = list(lo - h) + list(hi + h)
        for axis in range(d):
            rows.append([axis, lo[axis], -1.0, *reach])
            rows.append([axis, hi[axis], 1.0, *reach])
    return np.array(rows, np.float64)


# _node and _trilinear are left to LLVM to inline: inlined by Numba into box_integral's four
# call sites they made it compile in 2.1 s instead of 0.9 s, for a speed within 5% (manual
# section 8, "Start to first step")
@njit(cache=True, fastmath=True)
def _node(u, n):
    """Table cell and fraction of u in [-1, 1] on n intervals."""
    f = (u + 1.0) * 0.5 * n
    i = min(max(int(f), 0), n - 1)
    return i, f - i


@njit(cache=True, fastmath=True)
def _trilinear(T, u, v, w, n, flat):
    i, a = _node(u, n)
    j, b = _node(v, n)
    if flat:  # a 2D table stored as (n + 1, n + 1, 1)
        return (T[i, j, 0] * (1 - a) + T[i + 1, j, 0] * a) * (1 - b) + (
            T[i, j + 1, 0] * (1 - a) + T[i + 1, j + 1, 0] * a
        ) * b
    k, c = _node(w, n)
    lower = (T[i, j, k] * (1 - a) + T[i + 1, j, k] * a) * (1 - b) + (
        T[i, j + 1, k] * (1 - a) + T[i + 1, j + 1, k] * a
    ) * b
    upper = (T[i, j, k + 1] * (1 - a) + T[i + 1, j, k + 1] * a) * (1 - b) + (
        T[i, j + 1, k + 1] * (1 - a) + T[i + 1, j + 1, k + 1] * a
    ) * b
    return lower * (1 - c) + upper * c


@njit(cache=True, fastmath=True, inline="always")
def _clamp(u):
    return min(max(u, -1.0), 1.0)


@njit(cache=True, fastmath=True)
def box_integral(x0, x1, x2, lo, hi, inv_h, F, G, dimension, with_gradient):
    """int_box W(x - y) dy and its gradient in x: the signed corner sum of F (and G) over
    s = (x - y) / h in [(x - hi) / h, (x - lo) / h]."""
    n = F.shape[0] - 1
    flat = dimension == 2
    a0, b0 = (x0 - hi[0]) * inv_h, (x0 - lo[0]) * inv_h
    a1, b1 = (x1 - hi[1]) * inv_h, (x1 - lo[1]) * inv_h
    a2, b2 = (x2 - hi[2]) * inv_h, (x2 - lo[2]) * inv_h
    if flat:
        a2, b2 = -1.0, 1.0
    if a0 >= 1.0 or a1 >= 1.0 or a2 >= 1.0 or b0 <= -1.0 or b1 <= -1.0 or b2 <= -1.0:
        return 0.0, 0.0, 0.0, 0.0
    a0, b0, a1, b1 = _clamp(a0), _clamp(b0), _clamp(a1), _clamp(b1)
    a2, b2 = _clamp(a2), _clamp(b2)
    total = 0.0
    g0 = 0.0
    g1 = 0.0
    g2 = 0.0
    for corner in range(4 if flat else 8):
        u, s = (b0, 1.0) if corner & 1 else (a0, -1.0)
        v, t = (b1, 1.0) if corner & 2 else (a1, -1.0)
        w, r = (b2, 1.0) if corner & 4 or flat else (a2, -1.0)
        if u <= -1.0 or v <= -1.0 or w <= -1.0:
            continue  # F and G vanish where any coordinate is -1
        sign = s * t * r
        total += sign * _trilinear(F, u, v, w, n, flat)
        if with_gradient:  # dF/du_k = G(u_k; the others), zero at |u_k| = 1
            if u < 1.0:
                g0 += sign * _trilinear(G, u, v, w, n, flat)
            if v < 1.0:
                g1 += sign * _trilinear(G, v, u, w, n, flat)
            if w < 1.0 and not flat:
                g2 += sign * _trilinear(G, w, u, v, n, flat)
    return total, g0 * inv_h, g1 * inv_h, g2 * inv_h


@njit(cache=True, fastmath=True)
def psi_at(x0, x1, x2, lower, upper, sign, inv_h, F, G, dimension, with_gradient):
    """Psi and grad Psi at one point: 1 minus the integral over the container's inside (box
    0, sign -1), plus the obstacles' (sign +1) and minus their overlaps' (-1)."""
    y0, y1, y2 = np.float64(x0), np.float64(x1), np.float64(x2)  # box_integral compiles once
    h = 1.0 / inv_h
    psi = 1.0
    g0 = 0.0
    g1 = 0.0
    g2 = 0.0
    for k in range(sign.shape[0]):
        # most boxes are out of reach: testing that here rather than in box_integral made
        # the 100k dam break's Psi 4.3x faster (1.15 against 5.0 ms, 2 cores)
        if y0 - upper[k, 0] >= h or lower[k, 0] - y0 >= h:
            continue
        if y1 - upper[k, 1] >= h or lower[k, 1] - y1 >= h:
            continue
        if dimension == 3 and (y2 - upper[k, 2] >= h or lower[k, 2] - y2 >= h):
            continue
        part, p0, p1, p2 = box_integral(
            y0, y1, y2, lower[k], upper[k], inv_h, F, G, dimension, with_gradient
        )
        psi += sign[k] * part
        g0 += sign[k] * p0
        g1 += sign[k] * p1
        g2 += sign[k] * p2
    return psi, g0, g1, g2


@njit(cache=True, fastmath=True, inline="always")
def psi_sum_of(
    m, x, near, lower, upper, sign, inv_h, F, G, dimension, gamma, with_gradient, out, grad
):  # fmt: skip
    """out_i = gamma Psi(x_i) (and grad_i = gamma grad Psi(x_i)) for i = near[m]."""
    i = near[m]
    psi, g0, g1, g2 = psi_at(
        x[i, 0], x[i, 1], x[i, 2], lower, upper, sign, inv_h, F, G, dimension, with_gradient
    )
    out[i] = gamma * psi
    if with_gradient:
        grad[i, 0] = gamma * g0
        grad[i, 1] = gamma * g1
        grad[i, 2] = gamma * g2


@two_targets(psi_sum_of, trips=lambda x, near, *rest: near.shape[0])
@njit(cache=True, parallel=True, fastmath=True)
def psi_sums(x, near, lower, upper, sign, inv_h, F, G, dimension, gamma, with_gradient, out, grad):
    """gamma Psi (and its gradient) for the particles ``near``."""
    for m in prange(near.shape[0]):
        psi_sum_of(
            m, x, near, lower, upper, sign, inv_h, F, G, dimension, gamma, with_gradient, out,
            grad
        )  # fmt: skip


@njit(cache=True, inline="always")
def reach_of(i, x, lower, upper, h, count):
    """count_i = 1 where some box meets the kernel support of x_i without containing it."""
    near = 0
    for k in range(lower.shape[0]):
        meets = True
        inside = True
        for a in range(3):
            meets = meets and x[i, a] - upper[k, a] < h and lower[k, a] - x[i, a] < h
            inside = inside and x[i, a] - lower[k, a] >= h and upper[k, a] - x[i, a] >= h
        if meets and not inside:
            near = 1
    count[i] = near


@two_targets(reach_of)
@njit(cache=True, parallel=True)
def within_reach(x, lower, upper, h, count):
    """:func:`reach_of` of every particle. No sum of them: as a parallel reduction it
    compiled in 1.02 s instead of 0.61-0.69 s, and the caller lists the particles from
    ``count`` anyway."""
    for i in prange(x.shape[0]):
        reach_of(i, x, lower, upper, h, count)


@njit(cache=True, inline="always")
def project_particle(i, x, v, lower, upper, obstacles, dimension, margin):
    """Move particle i, if closer than ``margin`` to the container's faces [lower, upper] or
    inside an obstacle grown by ``margin``, to that distance from the face (the nearest one of
    an obstacle), dropping its velocity into the solid; returns 1 if it moved, else 0."""
    hit = 0
    for a in range(dimension):
        if x[i, a] < lower[a] + margin:
            x[i, a] = lower[a] + margin
            v[i, a] = max(v[i, a], 0.0)
            hit = 1
        elif x[i, a] > upper[a] - margin:
            x[i, a] = upper[a] - margin
            v[i, a] = min(v[i, a], 0.0)
            hit = 1
    for k in range(obstacles.shape[0]):
        depth = np.inf
        axis = -1
        side = 0.0
        for a in range(dimension):
            below = x[i, a] - (obstacles[k, 0, a] - margin)
            above = obstacles[k, 1, a] + margin - x[i, a]
            if below <= 0.0 or above <= 0.0:
                axis = -1
                break
            if below < depth:
                depth, axis, side = below, a, -1.0
            if above < depth:
                depth, axis, side = above, a, 1.0
        if axis >= 0:
            x[i, axis] = obstacles[k, 0 if side < 0.0 else 1, axis] + side * margin
            v[i, axis] = side * max(side * v[i, axis], 0.0)
            hit = 1
    return hit


@two_targets(project_particle, total="int64")
@njit(cache=True)
def project_out(x, v, lower, upper, obstacles, dimension, margin):
    """:func:`project_particle` for every particle; returns how many it moved. One thread on
    the CPU (kapka.sph.time_step.max_norms: why)."""
    moved = 0
    for i in range(x.shape[0]):
        moved += project_particle(i, x, v, lower, upper, obstacles, dimension, margin)
    return moved


@njit(cache=True, fastmath=True, inline="always")
def _half(table, row, q):
    """Row ``row`` of the half-space tables at distance q = d / h in [0, 1]."""
    n = table.shape[1] - 1
    f = q * n
    k = min(int(f), n - 1)
    t = f - k
    return table[row, k] * (1.0 - t) + table[row, k + 1] * t


@njit(cache=True, fastmath=True, inline="always")
def wall_force_of(
    m, x, v, rho, p, near, lower, upper, sign, inv_h, F, G, dimension, gamma, xi, faces, half,
    offset, closest, solid_lower, solid_upper, solid_sign, AF, AG, adhesion, mat, out
):  # fmt: skip
    """The wall's pressure push -rho0 / rho_i^2 gamma (2 p_i grad Psi - xi rho_i T0 g),
    no-slip friction nu_wall gamma sum_faces N / d_i v_i and adhesion c grad Psi_phi
    (kapka.sph.boundary.adhesion; c = ``adhesion``, Psi_phi over the boxes ``solid_*`` with
    the tables AF, AG) of particle i = near[m], d_i = max(distance - ``offset``,
    ``closest``) from a face's real surface, T0 and N summed over the faces within reach and
    scaled so that their psi is Psi."""
    h = mat.h
    friction = mat.wall_viscosity * inv_h  # N / h: N scales as 1 / h
    # the hydrostatic mirror has no head along a periodic axis (kapka.sph.periodic)
    g0 = mat.gravity_x if mat.period_x == 0.0 else 0.0
    g1 = mat.gravity_y if mat.period_y == 0.0 else 0.0
    g2 = mat.gravity_z if mat.period_z == 0.0 else 0.0
    i = near[m]
    x0, x1, x2 = x[i, 0], x[i, 1], x[i, 2]
    v0, v1, v2 = v[i, 0], v[i, 1], v[i, 2]
    gradient = dimension > 0  # True as a plain bool: psi_at compiles once for every caller
    psi, d0, d1, d2 = psi_at(x0, x1, x2, lower, upper, sign, inv_h, F, G, dimension, gradient)
    weight = 0.0  # the faces' half-space psi, to scale their moments to Psi
    t0 = 0.0  # sum of the faces' tangential T0, and of each axis' normal excess
    e0x = 0.0  # each axis' normal excess T0_n - T0_t
    e0y = 0.0
    e0z = 0.0
    slip = 0.0  # sum of the faces' N (tabulated for h = 1) / d_i
    for f in range(faces.shape[0]):
        axis = int(faces[f, 0])
        xa = x0 if axis == 0 else (x1 if axis == 1 else x2)
        dist = faces[f, 2] * (xa - faces[f, 1])
        if dist < 0.0 or dist >= h:
            continue
        if axis != 0 and (x0 < faces[f, 3] or x0 > faces[f, 6]):
            continue
        if axis != 1 and (x1 < faces[f, 4] or x1 > faces[f, 7]):
            continue
        if axis != 2 and (x2 < faces[f, 5] or x2 > faces[f, 8]):
            continue
        q = dist * inv_h
        weight += _half(half, 0, q)
        tangential0 = _half(half, 2, q)
        t0 += tangential0
        excess0 = _half(half, 1, q) - tangential0  # the normal is +-e_axis
        if axis == 0:
            e0x += excess0
        elif axis == 1:
            e0y += excess0
        else:
            e0z += excess0
        slip += _half(half, 3, q) / max(dist - offset, closest)
    scale = gamma * psi / weight if weight > 0.0 else 0.0
    f0 = friction * scale * slip
    a0 = f0 * v0
    a1 = f0 * v1
    a2 = f0 * v2
    c = -mat.rest_density / (rho[i] * rho[i])
    push = 2.0 * p[i] * gamma
    hydro = xi * rho[i] * scale
    a0 += c * (push * d0 - hydro * (t0 + e0x) * g0)
    a1 += c * (push * d1 - hydro * (t0 + e0y) * g1)
    a2 += c * (push * d2 - hydro * (t0 + e0z) * g2)
    if adhesion > 0.0:
        _, u0, u1, u2 = psi_at(
            x0, x1, x2, solid_lower, solid_upper, solid_sign, inv_h, AF, AG, dimension, gradient
        )
        a0 += adhesion * u0
        a1 += adhesion * u1
        a2 += adhesion * u2
    out[i, 0] = a0
    out[i, 1] = a1
    out[i, 2] = a2


@two_targets(wall_force_of, trips=lambda x, v, rho, p, near, *rest: near.shape[0])
@njit(cache=True, parallel=True, fastmath=True)
def wall_forces(
    x, v, rho, p, near, lower, upper, sign, inv_h, F, G, dimension, gamma, xi, faces, half,
    offset, closest, solid_lower, solid_upper, solid_sign, AF, AG, adhesion, mat, out
):  # fmt: skip
    """:func:`wall_force_of` for the particles ``near``."""
    for m in prange(near.shape[0]):
        wall_force_of(
            m, x, v, rho, p, near, lower, upper, sign, inv_h, F, G, dimension, gamma, xi,
            faces, half, offset, closest, solid_lower, solid_upper, solid_sign, AF, AG,
            adhesion, mat, out
        )  # fmt: skip


@njit(cache=True, fastmath=True, inline="always")
def solid_sum_of(m, x, near, lower, upper, sign, F, G, inv_h, dimension):
    """psi_at of particle i = near[m] for the boxes and tables given (no gradient)."""
    i = near[m]
    gradient = dimension < 0  # False as a plain bool: psi_at compiles once for every caller
    x0, x1, x2 = x[i, 0], x[i, 1], x[i, 2]
    return psi_at(x0, x1, x2, lower, upper, sign, inv_h, F, G, dimension, gradient)[0]


@two_targets(solid_sum_of, trips=lambda x, near, *rest: near.shape[0], total="float64")
@njit(cache=True, parallel=True, fastmath=True)
def solid_sums(x, near, lower, upper, sign, F, G, inv_h, dimension):
    """:func:`solid_sum_of` added up over the particles ``near``."""
    total = 0.0
    for m in prange(near.shape[0]):
        total += solid_sum_of(m, x, near, lower, upper, sign, F, G, inv_h, dimension)
    return total
