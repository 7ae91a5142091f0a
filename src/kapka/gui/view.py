"""The 3D view both tabs share: the fluid as a point cloud, the container, a colour legend."""

from __future__ import annotations

import threading

import numpy as np
import viser

from ..bodies import body_shape
from ..colours import UNITS, VIRIDIS, WATER, colour_map
from ..geometry import box_corners, to_3d
from ..inlets import outline
from ..meshes import solids
from ..scene import Scene

MAX_POINTS = 100_000  # above this many particles the view shows an even subsample


def subsample(count: int, limit: int = MAX_POINTS) -> slice | np.ndarray:
    """Indices of at most ``limit`` evenly spread particles out of ``count``."""
    if count <= limit:
        return slice(None)
    return np.linspace(0, count - 1, limit).astype(np.int64)


def box_edges(lower, upper) -> np.ndarray:
    """The 12 edges of a box as (12, 2, 3) line segments (2D boxes get z = 0)."""
    corners = box_corners(lower, upper)
    pairs = [(a, b) for a in range(8) for b in range(a + 1, 8) if bin(a ^ b).count("1") == 1]
    return np.array([[corners[a], corners[b]] for a, b in pairs], np.float32)


class FluidView:
    """Owns the point cloud; whichever tab last claimed it draws into it."""

    def __init__(self, server: viser.ViserServer):
        self.server = server
        self.owner = ""
        self._lock = threading.Lock()
        self._cloud = None
        self._point_size = 0.02
        self._bodies: list = []  # the bodies' meshes, placed every frame
        self.reset_colours()
        self.legend = server.gui.add_html(self._legend_html("none", 0, 0))

    def claim(self, owner: str) -> None:
        self.owner = owner

    def reset_colours(self) -> None:
        """Forget the colour ranges seen so far (a new run or recording)."""
        self._ranges: dict[str, tuple[float, float]] = {}

    def show_scene(self, scene: Scene) -> None:
        """Draw the container and obstacles of ``scene``, size the points to its particles and
        start new colour ranges."""
        self.reset_colours()
        self.server.scene.remove_by_name("/meshes")
        self.server.scene.remove_by_name("/bodies")
        edges = [box_edges(scene.container.min, scene.container.max)]
        edges += [box_edges(o.min, o.max) for o in scene.boxes]
        self.server.scene.add_line_segments(
            "/walls", np.concatenate(edges), colors=(90, 90, 90), line_width=1.5
        )
        for k, mesh in enumerate(solids(scene)):  # mesh obstacles and the container's mesh
            self.server.scene.add_mesh_simple(
                f"/meshes/{k}", mesh.vertices, mesh.faces, color=(150, 150, 150), opacity=0.6
            )
        self._bodies = []
        for k, item in enumerate(scene.bodies):  # placed per frame by show_bodies
            shape = body_shape(item, scene.dimension, scene.spacing)
            self._bodies.append(
                self.server.scene.add_mesh_simple(
                    f"/bodies/{k}", shape.vertices, shape.faces, color=(200, 120, 40)
                )
            )
        openings = [box_edges(o.min, o.max) for o in scene.outlets]
        openings += [outline(scene, i) for i in range(len(scene.inlets))]
        if openings:  # the inlets' rims and the outlets' boxes, in the fluid's blue
            self.server.scene.add_line_segments(
                "/openings", np.concatenate(openings), colors=(40, 110, 200), line_width=2.0
            )
        else:
            self.server.scene.remove_by_name("/openings")
        self._point_size = 2.0 * scene.fluid.particle_radius
        centre = (to_3d(scene.container.min) + to_3d(scene.container.max)) / 2
        size = float(np.max(np.asarray(scene.container.max) - np.asarray(scene.container.min)))
        self.target = centre
        self.camera_offset = (
            np.array([0.9, 0.7, 1.6]) * size
            if scene.dimension == 3
            else np.array([0.0, 0.0, 1.8]) * size
        )
        for client in self.server.get_clients().values():
            self.aim(client)

    def show_bodies(self, owner: str, poses) -> None:
        """Place the scene's bodies at ``poses`` (k, 7: centre, orientation quaternion)."""
        if owner != self.owner or poses is None:
            return
        for handle, pose in zip(self._bodies, poses, strict=False):
            handle.position = tuple(pose[:3])
            handle.wxyz = tuple(pose[3:])

    def aim(self, client: viser.ClientHandle) -> None:
        """Point a client's camera at the scene."""
        if not hasattr(self, "target"):
            return
        client.camera.up_direction = (0.0, 1.0, 0.0)  # y is up in kapka, as in its scenes
        # viser moves look_at along with the position: the position first, then the target
        client.camera.position = self.target + self.camera_offset
        client.camera.look_at = self.target

    def show(
        self,
        owner: str,
        position: np.ndarray,
        velocity: np.ndarray,
        density: np.ndarray,
        colour_by: str = "speed",
    ) -> None:
        """Draw one frame's particles, coloured by speed, density or nothing."""
        if owner != self.owner:
            return
        pick = subsample(len(position))
        points = to_3d(position[pick]).astype(np.float32, copy=False)
        values, low, high = None, 0.0, 0.0
        if colour_by in UNITS:
            values = (
                np.linalg.norm(velocity[pick], axis=1)
                if colour_by == "speed"
                else density[pick].astype(float)
            )
            low, high = self._grow_range(colour_by, values)
        colours = (
            np.full((len(points), 3), WATER, np.uint8)
            if values is None
            else colour_map(values, low, high)
        )
        with self._lock:
            if self._cloud is None or len(self._cloud.points) != len(points):
                self._cloud = self.server.scene.add_point_cloud(
                    "/fluid",
                    points=points,
                    colors=colours,
                    point_size=self._point_size,
                    point_shape="circle",
                    precision="float32",
                )
            else:
                self._cloud.points = points
                self._cloud.colors = colours
            self._cloud.point_size = self._point_size
        self.legend.content = self._legend_html(colour_by, low, high)

    def _grow_range(self, colour_by: str, values: np.ndarray) -> tuple[float, float]:
        """The colour range over all frames shown since the last reset (steady colours)."""
        if not len(values):
            return 0.0, 1.0
        low = 0.0 if colour_by == "speed" else float(values.min())
        high = float(values.max())
        if colour_by in self._ranges:
            old_low, old_high = self._ranges[colour_by]
            low, high = min(low, old_low), max(high, old_high)
        self._ranges[colour_by] = (low, high)
        return low, max(high, low + 1e-6)

    @staticmethod
    def _legend_html(colour_by: str, low: float, high: float) -> str:
        if colour_by == "none" or colour_by not in UNITS:
            return "<div style='font-size:0.8em;color:#666'>colour: none</div>"
        stops = ", ".join(f"rgb({r:.0f},{g:.0f},{b:.0f})" for r, g, b in VIRIDIS)
        return (
            "<div style='font-size:0.8em'>"
            f"<div>colour: {colour_by} [{UNITS[colour_by]}]</div>"
            f"<div style='height:10px;background:linear-gradient(to right,{stops})'></div>"
            "<div style='display:flex;justify-content:space-between'>"
            f"<span>{low:.3g}</span><span>{high:.3g}</span></div></div>"
        )
