"""The 3D view both tabs share: the fluid as points (or its surface), the scene's solids and
openings, and the colour scale with its legend."""

from __future__ import annotations

import threading
from collections.abc import Callable

import numpy as np
import viser

from ..bodies import body_shape, initial_pose
from ..colours import COLOUR_BY, UNITS, VIRIDIS, WATER, colour_map, default_range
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


class ColourScale:
    """What the particles' colours mean: the quantity and its fixed range, the same for every
    frame of a run or recording (colours.default_range unless typed in), and the legend."""

    def __init__(self, gui: viser.GuiApi, redraw: Callable[[], None]):
        self.redraw = redraw
        self.scene: Scene | None = None
        self._setting = False  # set_range is setting the fields
        self.legend = gui.add_html("")
        with gui.add_folder("Colour scale", expand_by_default=False):
            self.quantity = gui.add_dropdown("Colour by", COLOUR_BY, initial_value="speed")
            self.low = gui.add_number("From", 0.0, hint="The value drawn darkest")
            self.high = gui.add_number("To", 1.0, hint="The value drawn brightest")
            self.reset = gui.add_button("Scene's default range", icon="refresh")
            self.fit = gui.add_button(
                "Fit to the recording", hint="1st to 99th percentile over its frames"
            )
        self.fit.disabled = True
        self.legend.content = self._legend_html()
        self.quantity.on_update(lambda _: self.use_default())
        self.reset.on_click(lambda _: self.use_default())
        for field in (self.low, self.high):
            field.on_update(lambda _: self._typed())

    @property
    def colour_by(self) -> str:
        return self.quantity.value

    def range(self) -> tuple[float, float]:
        return float(self.low.value), max(float(self.high.value), float(self.low.value) + 1e-9)

    def set_scene(self, scene: Scene) -> None:
        """Follow a new scene: its default range, unless it is the one shown before (so that
        a typed range stays while the scene is edited)."""
        same = self.scene is not None and all(
            default_range(self.scene, q) == default_range(scene, q) for q in UNITS
        )
        self.scene = scene
        if not same:
            self.use_default()

    def use_default(self) -> None:
        """The scene's default range for the chosen quantity (a new scene, run or recording)."""
        if self.scene is not None and self.colour_by in UNITS:
            self.set_range(*default_range(self.scene, self.colour_by))
        else:
            self._changed()

    def set_range(self, low: float, high: float) -> None:
        self._setting = True
        try:
            digits = int(2 - np.floor(np.log10(max(abs(high - low), 1e-9))))  # 3 significant
            for number in (self.low, self.high):
                number.step, number.precision = 10.0**-digits, max(digits, 0)
            self.low.value, self.high.value = float(low), float(high)
        finally:
            self._setting = False
        self._changed()

    def _typed(self) -> None:
        if not self._setting:
            self._changed()

    def _changed(self) -> None:
        """Show the new scale: the legend and the particles' colours."""
        self.legend.content = self._legend_html()
        self.redraw()

    def colours(self, velocity: np.ndarray, density: np.ndarray) -> np.ndarray:
        """uint8 RGB per particle on viridis over the range, or the water colour."""
        if self.colour_by not in UNITS:
            return np.full((len(velocity), 3), WATER, np.uint8)
        values = np.linalg.norm(velocity, axis=1) if self.colour_by == "speed" else density
        return colour_map(values, *self.range())

    def _legend_html(self) -> str:
        if self.colour_by not in UNITS:
            return "<div class='kapka-legend' style='font-size:0.8em;color:#666'>colour: none</div>"
        low, high = self.range()
        stops = ", ".join(f"rgb({r:.0f},{g:.0f},{b:.0f})" for r, g, b in VIRIDIS)
        return (
            "<div class='kapka-legend' style='font-size:0.8em'>"
            f"<div>colour: {self.colour_by} [{UNITS[self.colour_by]}]</div>"
            f"<div style='height:10px;background:linear-gradient(to right,{stops})'></div>"
            "<div style='display:flex;justify-content:space-between'>"
            f"<span>{low:.4g}</span><span>{high:.4g}</span></div></div>"
        )


class FluidView:
    """Owns the point cloud; whichever tab last claimed it draws into it."""

    def __init__(self, server: viser.ViserServer):
        self.server = server
        self.owner = ""
        self._lock = threading.Lock()
        self._cloud = None
        self._surface = None
        self._point_size = 0.02
        self._bounds: tuple | None = None  # the container the camera was last aimed at
        self._bodies: list = []  # the bodies' meshes, placed every frame
        self._last: tuple | None = None  # the last particles drawn, for a redraw
        self._listeners: list[Callable[[str], None]] = []
        self.colour = ColourScale(server.gui, self.redraw)

    def claim(self, owner: str) -> None:
        """Give the view to a tab; the listeners hear when it changes hands."""
        if owner != self.owner:
            self.owner = owner
            for listener in self._listeners:
                listener(owner)

    def on_claim(self, listener: Callable[[str], None]) -> None:
        self._listeners.append(listener)

    def show_scene(self, scene: Scene) -> None:
        """Draw the container, obstacles, meshes, bodies and openings of ``scene``, size the
        points to its particles and follow its colour range; the camera is aimed anew
        only when the container changed, so starting a run does not move the view."""
        scene_api = self.server.scene
        scene_api.remove_by_name("/meshes")
        scene_api.remove_by_name("/bodies")
        edges = [box_edges(scene.container.min, scene.container.max)]
        edges += [box_edges(o.min, o.max) for o in scene.boxes]
        scene_api.add_line_segments(
            "/walls", np.concatenate(edges), colors=(90, 90, 90), line_width=1.5
        )
        for k, mesh in enumerate(solids(scene)):  # mesh obstacles and the container's mesh
            scene_api.add_mesh_simple(
                f"/meshes/{k}", mesh.vertices, mesh.faces, color=(150, 150, 150), opacity=0.6
            )
        self._bodies = []
        for k, item in enumerate(scene.bodies):  # placed per frame by show_bodies
            shape = body_shape(item, scene.dimension, scene.spacing)
            handle = scene_api.add_mesh_simple(
                f"/bodies/{k}", shape.vertices, shape.faces, color=(200, 120, 40)
            )
            centre, orientation = initial_pose(item)
            handle.position, handle.wxyz = tuple(centre), tuple(orientation)
            self._bodies.append(handle)
        openings = [box_edges(o.min, o.max) for o in scene.outlets]
        openings += [outline(scene, i) for i in range(len(scene.inlets))]
        if openings:  # the inlets' rims and the outlets' boxes, in the fluid's blue
            scene_api.add_line_segments(
                "/openings", np.concatenate(openings), colors=(40, 110, 200), line_width=2.0
            )
        else:
            scene_api.remove_by_name("/openings")
        self._point_size = 2.0 * scene.fluid.particle_radius
        self.colour.set_scene(scene)
        bounds = (scene.dimension, tuple(scene.container.min), tuple(scene.container.max))
        if bounds != self._bounds:
            self._bounds = bounds
            centre = (to_3d(scene.container.min) + to_3d(scene.container.max)) / 2
            lower, upper = np.asarray(scene.container.min), np.asarray(scene.container.max)
            size = float(np.max(upper - lower))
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
        self, owner: str, position: np.ndarray, velocity: np.ndarray, density: np.ndarray
    ) -> None:
        """Draw one frame's particles in the colour scale's colours."""
        if owner != self.owner:
            return
        pick = subsample(len(position))
        points = to_3d(position[pick]).astype(np.float32, copy=False)
        colours = self.colour.colours(velocity[pick], density[pick])
        with self._lock:
            self._last = (owner, position, velocity, density)
            if self._surface is not None:
                self._surface.remove()
                self._surface = None
            if self._cloud is None or len(self._cloud.points) != len(points):
                self._cloud = self.server.scene.add_point_cloud(
                    "/fluid",
                    points=points,
                    colors=colours,
                    point_size=self._point_size,
                    point_shape="circle",
                    precision="float16",  # half the bytes a frame; 1 part in 2000 of the extent
                )
            else:
                self._cloud.points = points
                self._cloud.colors = colours
            self._cloud.point_size = self._point_size
        # send now: viser otherwise gathers messages for 1/60 s, and of two frames' points in
        # one gathering only the second reaches the page
        self.server.flush()

    def show_surface(self, owner: str, vertices: np.ndarray, triangles: np.ndarray) -> None:
        """Draw the fluid as a surface mesh instead of points."""
        if owner != self.owner:
            return
        with self._lock:
            if self._cloud is not None:
                self._cloud.remove()
                self._cloud = None
            self._surface = self.server.scene.add_mesh_simple(
                "/surface", vertices, triangles, color=WATER, opacity=0.85
            )

    def redraw(self) -> None:
        """Draw the last particles again (the colour scale changed)."""
        if self._last is not None and self._cloud is not None:
            self.show(*self._last)
