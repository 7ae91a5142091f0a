"""Inlets and outlets: fluid that enters and leaves a run (scene tables ``[[inlets]]`` and
``[[outlets]]``), as SPlisHSPlasH's emitters and DualSPHysics' inlet and outlet zones do.

An inlet is an opening (a rectangle, in 2D a segment, or a disc) normal to its velocity v.
It emits the points of its opening on the particles' lattice (spacing D) as one layer each
time the fluid has moved one spacing: layer k starts one support radius h behind the opening
at t_k = start + k D / |v| (t_k < stop) and joins the run at the end of the step that passes
it, moved by |v| (t - t_k) along the normal, so that consecutive layers lie D apart and the
emission is a function of time alone (a resumed run emits the same layers). Until it passes
the opening a layer moves at v whatever the forces on it (kapka.simulation.Simulation._emit),
as the fluid in a nozzle: the fluid ahead cannot push it back onto the next layer (which
emitting into the free jet did, pumping energy into it), and it leaves the opening at v. The
volume flow rate is Q = N D^(d-1) |v|, N points to a layer (the opening's area on the
lattice); the mass flow rate is rho0 Q V / D^d, V the particles' volume
(kapka.simulation.particle_volume).

An outlet is a box: a particle whose centre lies inside it at the start of a step leaves the
run, counted as ``particles_out`` apart from the particles lost through walls.

The loops at the end are a GPU run's bookkeeping of both (kapka.gpu_simulation; the CPU's
is NumPy's, in kapka.simulation): which particles an outlet takes, which an inlet holds or
lets go of, their energy, and the held ones' motion.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from .scene import Scene
from .sph.boundary.sampling import inside_box
from .sph.targets import two_targets


@dataclass
class Opening:
    """One inlet on the lattice: its points (N, 3), unit normal, speed and open times."""

    points: np.ndarray
    normal: np.ndarray
    speed: float
    start: float
    stop: float
    spacing: float
    dimension: int

    @property
    def interval(self) -> float:
        """Time between two layers, D / |v| (s)."""
        return self.spacing / self.speed

    def last_layer(self, t: float) -> int:
        """k of the last layer with t_k <= t (-1 before the first)."""
        return max(math.floor((t - self.start) / self.interval + 1e-9), -1)

    def layers(self, since: float, until: float, with_since: bool) -> np.ndarray:
        """Times t_k of the layers emitted in (since, until], and at ``since`` itself when
        ``with_since`` (the start of a new run)."""
        first = max(self.last_layer(since) + (0 if with_since else 1), 0)
        t = self.start + np.arange(first, self.last_layer(until) + 1) * self.interval
        return t[t < self.stop]

    @property
    def flow_rate(self) -> float:
        """Q = N D^(d-1) |v| (m^3/s, m^2/s in 2D)."""
        return self.points.shape[0] * self.spacing ** (self.dimension - 1) * self.speed


def opening_axes(normal: np.ndarray, dimension: int) -> list[np.ndarray]:
    """Unit vectors spanning the opening's plane (one in 2D, two in 3D)."""
    if dimension == 2:
        return [np.array([-normal[1], normal[0], 0.0])]
    helper = np.array([0.0, 1.0, 0.0]) if abs(normal[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    u = np.cross(normal, helper)
    u /= np.linalg.norm(u)
    return [u, np.cross(normal, u)]


def openings(scene: Scene) -> list[Opening]:
    """The scene's inlets on its lattice."""
    d, spacing = scene.dimension, scene.spacing
    out = []
    for inlet in scene.inlets:
        velocity = np.array([*inlet.velocity, 0.0, 0.0][:3], float)
        speed = float(np.linalg.norm(velocity))
        normal = velocity / speed
        axes = opening_axes(normal, d)
        sides = [inlet.width] if d == 2 else [inlet.width, inlet.height or inlet.width]
        counts = [max(1, round(side / spacing)) for side in sides]
        grids = np.meshgrid(*[(np.arange(n) - (n - 1) / 2) * spacing for n in counts])
        offsets = np.stack([g.ravel() for g in grids], axis=1)
        if inlet.shape == "disc":
            radius = inlet.width / 2
            offsets = offsets[np.hypot(*offsets.T) <= radius + 1e-9 * radius]
        centre = np.array([*inlet.centre, 0.0, 0.0][:3], float)
        points = centre + offsets @ np.array(axes)
        stop = math.inf if inlet.stop is None else inlet.stop
        out.append(Opening(points, normal, speed, inlet.start, stop, spacing, d))
    return out


def outline(scene: Scene, index: int, sides: int = 32) -> np.ndarray:
    """The rim of inlet ``index`` as line segments (k, 2, 3), for the GUI and the renderer."""
    inlet, d = scene.inlets[index], scene.dimension
    velocity = np.array([*inlet.velocity, 0.0, 0.0][:3], float)
    axes = opening_axes(velocity / np.linalg.norm(velocity), d)
    centre = np.array([*inlet.centre, 0.0, 0.0][:3], float)
    if d == 2:
        ends = centre + np.outer([-0.5, 0.5], axes[0]) * inlet.width
        return ends[None].astype(np.float32)
    if inlet.shape == "disc":
        angle = np.linspace(0.0, 2.0 * math.pi, sides + 1)
        rim = np.stack([np.cos(angle), np.sin(angle)], axis=1) * inlet.width / 2
    else:
        half = np.array([inlet.width, inlet.height or inlet.width]) / 2
        rim = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1], [-1, -1]]) * half
    points = centre + rim @ np.array(axes)
    return np.stack([points[:-1], points[1:]], axis=1).astype(np.float32)


def in_outlets(x: np.ndarray, scene: Scene) -> np.ndarray:
    """Which of the positions (n, 3) lie inside an outlet."""
    inside = np.zeros(x.shape[0], bool)
    for box in scene.outlets:
        inside |= inside_box(x, box.min, box.max)
    return inside


def outlet_boxes(scene: Scene) -> np.ndarray:
    """The outlets as their corners (k, 2, 3); a 2D box spans every z."""
    boxes = np.empty((len(scene.outlets), 2, 3))
    boxes[:, 0], boxes[:, 1] = -np.inf, np.inf
    for k, box in enumerate(scene.outlets):
        boxes[k, 0, : scene.dimension], boxes[k, 1, : scene.dimension] = box.min, box.max
    return boxes


@njit(cache=True, inline="always")
def outlet_flags_of(i, x, boxes, keep, taken):
    """taken[i] = 1 if particle i lies inside an outlet box (as :func:`in_outlets`), else 0,
    keep[i] the opposite; returns taken[i]."""
    taken[i] = 0
    for k in range(boxes.shape[0]):
        inside = True
        for a in range(3):
            inside = inside and boxes[k, 0, a] < x[i, a] < boxes[k, 1, a]
        if inside:
            taken[i] = 1
    keep[i] = 1 - taken[i]
    return taken[i]


@two_targets(outlet_flags_of, total="int64")
@njit(cache=True, parallel=True)
def outlet_flags(x, boxes, keep, taken):
    """:func:`outlet_flags_of` of every particle; the number the outlets take."""
    count = 0
    for i in prange(x.shape[0]):
        count += outlet_flags_of(i, x, boxes, keep, taken)
    return count


@njit(cache=True, inline="always")
def released_in_of(i, release, since, until, flags):
    """flags[i] = 1 if particle i's release time lies in (since, until]; returns it."""
    flags[i] = 1 if since < release[i] <= until else 0
    return flags[i]


@two_targets(released_in_of, total="int64")
@njit(cache=True, parallel=True)
def released_in(release, since, until, flags):
    """:func:`released_in_of` of every particle; how many are flagged."""
    count = 0
    for i in prange(release.shape[0]):
        count += released_in_of(i, release, since, until, flags)
    return count


@njit(cache=True, inline="always")
def flagged_energy_of(i, x, v, flags, mass, gravity, floor):
    """Kinetic plus gravitational energy (J) of particle i if flagged (as
    kapka.simulation.mechanical_energy: in float64, the potential from ``floor``)."""
    if flags[i] == 0:
        return 0.0
    energy = 0.0
    for a in range(3):
        energy += 0.5 * mass * float(v[i, a]) ** 2 - mass * (float(x[i, a]) - floor[a]) * gravity[a]
    return energy


@two_targets(flagged_energy_of, total="float64")
@njit(cache=True, parallel=True)
def flagged_energy(x, v, flags, mass, gravity, floor):
    """The energy of the flagged particles (:func:`flagged_energy_of`)."""
    energy = 0.0
    for i in prange(x.shape[0]):
        energy += flagged_energy_of(i, x, v, flags, mass, gravity, floor)
    return energy


@njit(cache=True, inline="always")
def move_held_of(i, x, v, held, x_held, v_held, dt):
    """Held particle held[i] at x_held[i] + dt v_held[i] (in float32, as NumPy computes it),
    its velocity v_held[i]."""
    for a in range(3):
        x[held[i], a] = x_held[i, a] + np.float32(dt) * v_held[i, a]
        v[held[i], a] = v_held[i, a]


@two_targets(move_held_of, trips=lambda x, v, held, *rest: held.shape[0])
@njit(cache=True, parallel=True)
def move_held(x, v, held, x_held, v_held, dt):
    """:func:`move_held_of` of every held particle."""
    for i in prange(held.shape[0]):
        move_held_of(i, x, v, held, x_held, v_held, dt)
