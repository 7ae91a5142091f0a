"""Movies and pictures of a recording without a display or GPU: VTK renders off-screen through
Mesa's software OpenGL (EGL), imageio-ffmpeg encodes H.264.

Particles are drawn as shaded spheres (VTK's point sprites, one pixel size for all: the size
of a particle at the focal distance) coloured by speed or density on viridis; ``surface``
draws the pysplashsurf mesh instead. The camera is fixed for the whole movie: it looks at the
container's centre from ``azimuth`` (degrees about the vertical, 0 = from +z) and
``elevation`` (degrees above the horizontal), as close as frames the container, then
``zoom`` (> 1 comes closer). 2D recordings are drawn head-on in parallel projection.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from ..bodies import body_shape, rotation_matrix
from ..colours import UNITS, WATER, colour_map, default_range
from ..files import atomic_output
from ..geometry import box_corners, to_3d
from ..meshes import solids, vertex_normals
from ..recording import Recording
from .frames import (
    ExportError,
    OnFrame,
    check_file,
    particle_diameter,
    read_particles,
)
from .options import SurfaceOptions, View
from .surface import reconstruct
from .vtk_xml import mesh_polydata, particle_polydata

if not os.environ.get("DISPLAY"):  # no X server: straight to EGL, without VTK's X warning
    os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")

# ruff: noqa: E402  (the window class must be chosen before VTK's rendering modules load)
import vtkmodules.vtkInteractionStyle  # noqa: F401  (registers VTK's default factories)
import vtkmodules.vtkRenderingFreeType  # noqa: F401  (text)
import vtkmodules.vtkRenderingOpenGL2  # noqa: F401  (the OpenGL back end)
from vtkmodules.util.numpy_support import numpy_to_vtk, vtk_to_numpy
from vtkmodules.vtkCommonCore import vtkLookupTable, vtkUnsignedCharArray
from vtkmodules.vtkCommonDataModel import vtkImageData, vtkPolyData
from vtkmodules.vtkCommonMath import vtkMatrix4x4
from vtkmodules.vtkFiltersSources import vtkCubeSource, vtkOutlineSource
from vtkmodules.vtkIOImage import vtkPNGWriter
from vtkmodules.vtkRenderingAnnotation import vtkScalarBarActor
from vtkmodules.vtkRenderingCore import (
    vtkActor,
    vtkCoordinate,
    vtkLightKit,
    vtkPolyDataMapper,
    vtkRenderer,
    vtkRenderWindow,
    vtkTextActor,
)

MOVIE_SUFFIXES = (".mp4", ".mov", ".mkv")
MAX_REAL_TIME_FPS = 60.0
VIEW_ANGLE = 30.0  # degrees, vertical field of view
FILL = 0.9  # the container fills this fraction of the picture's width or height
TOP = 0.14  # the band at the top kept for the caption and the colour legend


class Renderer:
    """Draws frames of one recording with a fixed camera into an off-screen window."""

    def __init__(
        self,
        recording: Recording,
        view: View,
        surface_options: SurfaceOptions | None = None,
    ):
        view.check()
        if view.surface and recording.dimension != 3:
            raise ExportError(f"{recording.path}: --surface needs a 3D recording")
        self.recording, self.view = recording, view
        self.surface_options = surface_options or SurfaceOptions()
        if view.surface:
            self.surface_options.check()
        scene = recording.scene
        self.diameter = particle_diameter(recording)
        lower, upper = to_3d(scene.container.min), to_3d(scene.container.max)
        self.renderer = renderer = vtkRenderer()
        renderer.SetBackground(1.0, 1.0, 1.0)
        self.window = window = vtkRenderWindow()
        window.SetOffScreenRendering(True)
        window.SetMultiSamples(0)  # multisampling multiplies the software rasteriser's work
        window.SetSize(view.width, view.height)
        window.AddRenderer(renderer)
        renderer.AddActor(_box_actor(lower, upper, solid=False))
        for box in scene.boxes:
            renderer.AddActor(_box_actor(to_3d(box.min), to_3d(box.max), solid=True))
        for box in scene.outlets:  # drawn as the container: an outlet is open space
            renderer.AddActor(_box_actor(to_3d(box.min), to_3d(box.max), solid=False))
        for mesh in solids(scene):
            renderer.AddActor(_mesh_actor(mesh))
        self.bodies = []  # the bodies' actors, placed every frame
        for item in scene.bodies:
            actor = _mesh_actor(body_shape(item, scene.dimension, scene.spacing))
            actor.GetProperty().SetColor(0.8, 0.5, 0.2)
            actor.GetProperty().SetOpacity(1.0)
            renderer.AddActor(actor)
            self.bodies.append(actor)
        pixels_per_metre = self._place_camera(lower, upper, recording.dimension)
        self.point_size = max(1.0, self.diameter * pixels_per_metre)

        self.polydata = vtkPolyData()  # each frame's points or mesh is copied into it
        self.mapper = vtkPolyDataMapper()
        self.mapper.SetInputData(self.polydata)
        self.actor = vtkActor()
        self.actor.SetMapper(self.mapper)
        if view.surface:
            self._style_surface()
        else:
            self._style_particles()
        renderer.AddActor(self.actor)
        self.caption = _caption(view.height)
        renderer.AddViewProp(self.caption)

    def _style_surface(self) -> None:
        # key, fill and back lights: a lit top. Spheres keep VTK's single headlight, which
        # costs the software rasteriser 40% less per frame at 100k particles.
        vtkLightKit().AddLightsToRenderer(self.renderer)
        look = self.actor.GetProperty()
        look.SetColor(0.45, 0.68, 0.92)
        look.SetSpecular(0.4)
        look.SetSpecularPower(30)
        self.mapper.ScalarVisibilityOff()

    def _style_particles(self) -> None:
        look, mapper, colour_by = self.actor.GetProperty(), self.mapper, self.view.colour_by
        look.SetRenderPointsAsSpheres(True)
        look.SetPointSize(self.point_size)
        look.SetColor(*(c / 255 for c in WATER))
        if colour_by not in UNITS:
            mapper.ScalarVisibilityOff()
            return
        low, high = self.view.value_range or default_range(self.recording.scene, colour_by)
        self.lookup = _viridis(low, high)
        mapper.SetLookupTable(self.lookup)
        mapper.SetScalarRange(low, high)
        mapper.SetScalarModeToUsePointFieldData()
        mapper.SelectColorArray(colour_by)
        mapper.SetColorModeToMapScalars()
        self.renderer.AddViewProp(self._legend())

    def _place_camera(self, lower: np.ndarray, upper: np.ndarray, dimension: int) -> float:
        """Aim the camera at the container, which fills FILL of the picture below the top
        band TOP (caption and legend); returns pixels per metre at the focal point."""
        view, camera = self.view, self.renderer.GetActiveCamera()
        centre = (lower + upper) / 2
        aspect = view.width / view.height
        camera.SetViewUp(0.0, 1.0, 0.0)
        if dimension == 2:
            camera.ParallelProjectionOn()
            size = upper - lower
            half_height = max(size[1] / (1 - TOP), size[0] / aspect) / 2 / FILL / view.zoom
            camera.SetParallelScale(half_height)
            lift = np.array([0.0, TOP * half_height, 0.0])
            camera.SetFocalPoint(*(centre + lift))
            camera.SetPosition(*(centre + lift + [0.0, 0.0, 10 * float(np.max(size))]))
            self.renderer.ResetCameraClippingRange()
            return view.height / (2 * half_height)
        az, el = math.radians(view.azimuth), math.radians(view.elevation)
        direction = np.array(
            [math.sin(az) * math.cos(el), math.sin(el), math.cos(az) * math.cos(el)]
        )
        corners = box_corners(lower, upper)
        distance = _framing_distance(corners - centre, direction, aspect) / view.zoom
        tan_half = math.tan(math.radians(VIEW_ANGLE) / 2)
        up = _camera_axes(direction)[1]
        lift = TOP * tan_half * distance * up  # the box moves down, out of the top band
        camera.SetViewAngle(VIEW_ANGLE)
        camera.SetFocalPoint(*(centre + lift))
        camera.SetPosition(*(centre + lift + distance * direction))
        camera.SetViewUp(0.0, 1.0, 0.0)
        self.renderer.ResetCameraClippingRange()
        return view.height / (2 * distance * tan_half)

    def _legend(self) -> vtkScalarBarActor:
        bar = vtkScalarBarActor()
        bar.SetLookupTable(self.lookup)
        bar.SetTitle(f"{self.view.colour_by} [{UNITS[self.view.colour_by]}]")
        bar.SetOrientationToHorizontal()
        bar.SetNumberOfLabels(5)
        bar.SetLabelFormat("%.3g")
        bar.SetPosition(0.62, 0.84)  # top right: clear of the floor the fluid spreads on
        bar.SetWidth(0.35)
        bar.SetHeight(0.14)
        bar.SetVerticalTitleSeparation(6)
        for text in (bar.GetTitleTextProperty(), bar.GetLabelTextProperty()):
            text.SetColor(0.15, 0.15, 0.15)
            text.ShadowOff()
            text.ItalicOff()
        return bar

    def render(self, index: int) -> np.ndarray:
        """Frame ``index`` as an (height, width, 3) uint8 RGB picture."""
        particles = read_particles(self.recording, index)
        if self.view.surface:
            mesh = reconstruct(particles.position, self.diameter / 2, self.surface_options)
            self._show_mesh(mesh.vertices, mesh.triangles, mesh.normals)
        else:
            self._show_points(particles)
        self.caption.SetInput(f"{self.recording.scene.name}   t = {particles.time:.3f} s")
        poses = self.recording.body_poses(index) if self.bodies else None
        for actor, pose in zip(self.bodies, poses if poses is not None else [], strict=False):
            actor.SetUserMatrix(_pose_matrix(pose))
        self.window.Render()
        return self._read_pixels()

    def _show_points(self, particles) -> None:
        self.polydata.ShallowCopy(particle_polydata(particles))  # speed and density included

    def _show_mesh(self, vertices, triangles, normals) -> None:
        self.polydata.ShallowCopy(mesh_polydata(vertices, triangles, normals))

    def to_pixels(self, points: np.ndarray) -> np.ndarray:
        """(column, row) in the picture of each 3D point (row 0 at the top)."""
        self.renderer.ResetCameraClippingRange()
        coordinate = vtkCoordinate()
        coordinate.SetCoordinateSystemToWorld()
        out = np.empty((len(points), 2))
        for k, p in enumerate(np.asarray(points, float)):
            coordinate.SetValue(*p)
            x, y = coordinate.GetComputedDoubleDisplayValue(self.renderer)
            out[k] = x, self.view.height - 1 - y
        return out

    def _read_pixels(self) -> np.ndarray:
        w, h = self.view.width, self.view.height
        pixels = vtkUnsignedCharArray()
        self.window.GetPixelData(0, 0, w - 1, h - 1, 0, pixels, 0)
        return vtk_to_numpy(pixels).reshape(h, w, 3)[::-1].copy()  # OpenGL rows run upwards

    def save_png(self, picture: np.ndarray, path: Path) -> None:
        h, w, _ = picture.shape
        image = vtkImageData()
        image.SetDimensions(w, h, 1)
        data = numpy_to_vtk(np.ascontiguousarray(picture[::-1]).reshape(-1, 3), deep=True)
        image.GetPointData().SetScalars(data)
        with atomic_output(path) as temp:
            writer = vtkPNGWriter()
            writer.SetFileName(str(temp))
            writer.SetInputData(image)
            writer.Write()
            if writer.GetErrorCode():
                raise OSError(f"{path}: cannot write the picture")

    def close(self) -> None:
        self.window.Finalize()


def _thinning(fps: float) -> int:
    """The smallest k that brings ``fps / k`` to MAX_REAL_TIME_FPS or below, preferring a
    whole-numbered frame rate (500 fps: every 10th frame at 50 fps rather than 55.6)."""
    least = math.ceil(fps / MAX_REAL_TIME_FPS)
    for k in range(least, 2 * least + 1):
        if abs(fps / k - round(fps / k)) < 1e-9:
            return k
    return least


def _camera_axes(direction: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(right, up, forward) unit vectors of a camera that looks along ``-direction``, y up."""
    forward = -direction / np.linalg.norm(direction)
    right = np.cross(forward, [0.0, 1.0, 0.0])
    right /= np.linalg.norm(right)
    return right, np.cross(right, forward), forward


def _framing_distance(corners: np.ndarray, direction: np.ndarray, aspect: float) -> float:
    """The camera distance along ``direction`` at which the box corners (relative to the focal
    point) just fill FILL of the picture's width or of its height below the top band
    (bisection: the box shrinks in the picture as the camera backs off)."""
    right, up, forward = _camera_axes(direction)
    x, y, depth = corners @ right, corners @ up, corners @ forward
    tan_half = math.tan(math.radians(VIEW_ANGLE) / 2) * FILL

    def fits(distance: float) -> bool:
        ahead = distance + depth
        if np.any(ahead <= 0):
            return False
        return bool(
            np.all(np.abs(y) / ahead <= tan_half * (1 - TOP))
            and np.all(np.abs(x) / ahead <= tan_half * aspect)
        )

    near, far = 1e-6, 1.0
    while not fits(far):
        far *= 2
    for _ in range(50):
        middle = (near + far) / 2
        near, far = (near, middle) if fits(middle) else (middle, far)
    return far


def _box_actor(lower: np.ndarray, upper: np.ndarray, solid: bool) -> vtkActor:
    """A grey box: solid (an obstacle) or its twelve edges (the container)."""
    box = vtkCubeSource() if solid else vtkOutlineSource()
    box.SetBounds(lower[0], upper[0], lower[1], upper[1], lower[2], upper[2])
    mapper = vtkPolyDataMapper()
    mapper.SetInputConnection(box.GetOutputPort())
    actor = vtkActor()
    actor.SetMapper(mapper)
    actor.GetProperty().SetColor(*((0.6,) * 3 if solid else (0.35,) * 3))
    actor.GetProperty().SetLineWidth(2.0)
    return actor


def _mesh_actor(mesh) -> vtkActor:
    """A mesh obstacle or container wall, grey and half transparent."""
    mapper = vtkPolyDataMapper()
    mapper.SetInputData(mesh_polydata(mesh.vertices, mesh.faces, vertex_normals(mesh)))
    actor = vtkActor()
    actor.SetMapper(mapper)
    actor.GetProperty().SetColor(0.6, 0.6, 0.6)
    actor.GetProperty().SetOpacity(0.5)
    return actor


def _pose_matrix(pose: np.ndarray) -> vtkMatrix4x4:
    """The 4 x 4 transform of a body's pose (centre, orientation quaternion)."""
    matrix = np.eye(4)
    matrix[:3, :3] = rotation_matrix(pose[3:])
    matrix[:3, 3] = pose[:3]
    out = vtkMatrix4x4()
    out.DeepCopy(matrix.ravel())
    return out


def _viridis(low: float, high: float) -> vtkLookupTable:
    table = vtkLookupTable()
    table.SetNumberOfTableValues(256)
    table.SetRange(low, high)
    for k, (r, g, b) in enumerate(colour_map(np.linspace(0.0, 1.0, 256), 0.0, 1.0) / 255):
        table.SetTableValue(k, r, g, b, 1.0)
    table.Build()
    return table


def _caption(height: int) -> vtkTextActor:
    """The text at the top left (scene name and time, set per frame)."""
    caption = vtkTextActor()
    size = max(12, height // 36)
    caption.GetTextProperty().SetColor(0.15, 0.15, 0.15)
    caption.GetTextProperty().SetFontSize(size)
    caption.SetPosition(12, height - 12 - 2 * size)
    return caption


def render_picture(
    recording: Recording,
    index: int,
    path: Path,
    view: View,
    *,
    surface_options: SurfaceOptions | None = None,
    force: bool = False,
) -> Path:
    """One frame as a PNG picture."""
    if path.suffix.lower() != ".png":
        raise ExportError(f"{path}: a picture is written as .png")
    check_file(path, force)
    renderer = Renderer(recording, view, surface_options)
    try:
        renderer.save_png(renderer.render(index), path)
    finally:
        renderer.close()
    return path


def render_movie(
    recording: Recording,
    path: Path,
    frames: range,
    view: View,
    *,
    fps: float | None = None,
    surface_options: SurfaceOptions | None = None,
    force: bool = False,
    on_frame: OnFrame | None = None,
) -> Path:
    """The selected frames as an H.264 movie. Without ``fps`` it plays in real time: at the
    recording's frame rate over the frame step, thinned to every k-th frame where that would
    exceed MAX_REAL_TIME_FPS (a 500 fps recording plays at 50 fps, every 10th frame)."""
    import imageio_ffmpeg

    if path.suffix.lower() not in MOVIE_SUFFIXES:
        raise ExportError(f"{path}: a movie is written as {', '.join(MOVIE_SUFFIXES)}")
    if view.width % 2 or view.height % 2:
        raise ExportError(f"picture size {view.width}x{view.height}: H.264 needs even sizes")
    check_file(path, force)
    if fps is None:
        fps = recording.scene.simulation.output_rate / frames.step
        if fps > MAX_REAL_TIME_FPS:
            thin = _thinning(fps)
            frames, fps = frames[::thin], fps / thin
    if not 0 < fps <= 240:
        raise ExportError(f"--fps {fps:g}: choose 1 to 240 frames per second")
    renderer = Renderer(recording, view, surface_options)
    try:
        with atomic_output(path) as temp:
            writer = imageio_ffmpeg.write_frames(
                str(temp),
                (view.width, view.height),
                fps=fps,
                codec="libx264",
                quality=None,
                macro_block_size=2,
                output_params=["-crf", "20", "-preset", "veryfast"],
            )
            writer.send(None)
            try:
                for done, index in enumerate(frames, 1):
                    writer.send(renderer.render(index))
                    if on_frame:
                        on_frame(done, len(frames))
            finally:
                writer.close()
    finally:
        renderer.close()
    return path
