"""kapka surface and kapka render: closed meshes of the right volume, pictures of the fluid."""

import numpy as np
import pytest

import kapka

pytest.importorskip("pysplashsurf", reason="the export extra (pysplashsurf) is not installed")
pytest.importorskip("vtkmodules", reason="the export extra (vtk) is not installed")
pytest.importorskip("imageio_ffmpeg", reason="the export extra (imageio-ffmpeg) is not installed")

from helpers import assert_one_line_error, kapka_cli  # noqa: E402

from kapka.export.surface import SurfaceOptions, frame_surface  # noqa: E402
from kapka.recording import Recording  # noqa: E402

RESTING_BOX = """
name = "resting box"
dimension = 3
[simulation]
duration = 0.25
output_rate = 20.0
[fluid]
particle_radius = 0.005
[container]
min = [0.0, 0.0, 0.0]
max = [0.2, 0.3, 0.2]
[[blocks]]  # fills the floor: 20 x 10 x 20 particles
min = [0.0, 0.0, 0.0]
max = [0.2, 0.1, 0.2]
"""
BOX_VOLUME = 0.2 * 0.1 * 0.2


@pytest.fixture(scope="module")
def box_nk(tmp_path_factory):
    folder = tmp_path_factory.mktemp("box")
    (folder / "box.toml").write_text(RESTING_BOX)
    path = folder / "box.nk"
    kapka.simulate(kapka.load_scene(folder / "box.toml"), path)
    return path


@pytest.fixture(scope="module")
def cube_nk(tmp_path_factory):
    """The seed's cube scene, 0.3 s: the block falls and hits the floor."""
    path = tmp_path_factory.mktemp("cube") / "cube.nk"
    kapka.simulate(kapka.load_scene("cube", {"simulation.duration": 0.3}), path)
    return path


def edge_use(triangles):
    """How many triangles use each undirected edge, and each directed edge."""
    directed = np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])
    _, undirected_counts = np.unique(np.sort(directed, axis=1), axis=0, return_counts=True)
    _, directed_counts = np.unique(directed, axis=0, return_counts=True)
    return undirected_counts, directed_counts


def test_surface_of_a_resting_box_is_closed_with_the_box_volume(box_nk):
    with Recording.open(box_nk) as rec:
        assert rec.frame(-1).position.shape[0] == 4000
        mesh = frame_surface(rec, len(rec) - 1, SurfaceOptions())
    undirected, directed = edge_use(mesh.triangles.astype(np.int64))
    assert np.all(undirected == 2)  # closed: every edge between exactly two triangles
    assert np.all(directed == 1)  # consistently oriented: each edge once in each direction
    # divergence theorem: positive for outward-facing triangles; tolerance 10 % (the issue's)
    assert mesh.volume == pytest.approx(BOX_VOLUME, rel=0.10)
    # vertex normals point away from the box's centre
    centre = mesh.vertices.mean(axis=0)
    outward = np.einsum("ij,ij->i", mesh.normals, mesh.vertices - centre)
    assert np.mean(outward > 0) > 0.99


def test_surface_command_writes_meshes_in_each_format(tmp_path, box_nk):
    from plyfile import PlyData
    from pxr import Usd, UsdGeom

    run = kapka_cli(
        "surface", str(box_nk), "-o", str(tmp_path / "s.usdc"), "--with-particles", "--quiet"
    )
    assert run.returncode == 0, run.stderr
    stage = Usd.Stage.Open(str(tmp_path / "s.usdc"))
    with Recording.open(box_nk) as rec:
        count = len(rec)
        last = rec.frame(-1)
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/kapka/surface"))
    assert len(mesh.GetPointsAttr().GetTimeSamples()) == count
    assert set(mesh.GetFaceVertexCountsAttr().Get(count - 1)) == {3}
    points = UsdGeom.Points(stage.GetPrimAtPath("/kapka/fluid"))
    np.testing.assert_array_equal(
        np.array(points.GetPointsAttr().Get(count - 1), np.float32), last.position
    )

    run = kapka_cli("surface", str(box_nk), "--format", "ply", "-o", str(tmp_path / "ply"))
    assert run.returncode == 0, run.stderr
    ply = PlyData.read(str(tmp_path / "ply" / f"box_surface_{count - 1:04d}.ply"))
    faces = np.stack(ply["face"]["vertex_indices"])
    assert faces.shape[1] == 3 and np.all(edge_use(faces.astype(np.int64))[0] == 2)

    run = kapka_cli("surface", str(box_nk), "--format", "obj", "-o", str(tmp_path / "obj"))
    assert run.returncode == 0, run.stderr
    lines = (tmp_path / "obj" / "box_surface_0000.obj").read_text().splitlines()
    vertices = sum(line.startswith("v ") for line in lines)
    normals = sum(line.startswith("vn ") for line in lines)
    assert vertices == normals > 100 and sum(line.startswith("f ") for line in lines) > 100


def fluid_mask(picture):
    """Pixels in colour (viridis) outside the colour legend at the top right: the
    background is white, walls and text are grey."""
    h, w, _ = picture.shape
    picture = picture.astype(int)
    mask = picture.max(axis=2) - picture.min(axis=2) > 40
    mask[: int(0.2 * h), int(0.6 * w) :] = False
    return mask


def test_rendered_cube_frame_shows_the_fluid_where_it_is(cube_nk):
    from kapka.export.render import Renderer, View

    view = View(width=640, height=360)
    with Recording.open(cube_nk) as rec:
        renderer = Renderer(rec, view)
        for index in (0, len(rec) - 1):  # in the air, then on the floor
            picture = renderer.render(index)
            assert picture.shape == (360, 640, 3)
            mask = fluid_mask(picture)
            assert mask.mean() > 0.01  # not blank
            expected = renderer.to_pixels(np.asarray(rec.frame(index).position))
            rows, cols = np.nonzero(mask)
            margin = renderer.point_size + 2
            assert cols.min() >= expected[:, 0].min() - margin
            assert cols.max() <= expected[:, 0].max() + margin
            assert rows.min() >= expected[:, 1].min() - margin
            assert rows.max() <= expected[:, 1].max() + margin
            inside = expected.round().astype(int)
            inside = inside[(inside[:, 0] >= 0) & (inside[:, 0] < 640)]
            inside = inside[(inside[:, 1] >= 0) & (inside[:, 1] < 360)]
            assert len(inside) == len(expected)  # the camera frames the whole fluid
            # the fluid's centre in the picture is the projected particles' centre
            assert abs(cols.mean() - expected[:, 0].mean()) < 0.05 * 640
            assert abs(rows.mean() - expected[:, 1].mean()) < 0.05 * 360
        renderer.close()


def test_render_command_writes_a_movie_and_a_picture(tmp_path, cube_nk):
    import imageio_ffmpeg
    from PIL import Image

    movie = tmp_path / "cube.mp4"
    run = kapka_cli(
        "render", str(cube_nk), "-o", str(movie), "--width", "320", "--height", "240", "--quiet"
    )
    assert run.returncode == 0, run.stderr
    with Recording.open(cube_nk) as rec:
        count = len(rec)
    reader = imageio_ffmpeg.read_frames(str(movie))
    meta = next(reader)
    assert tuple(meta["size"]) == (320, 240) and meta["fps"] == pytest.approx(60.0)
    frames = [np.frombuffer(f, np.uint8).reshape(240, 320, 3) for f in reader]
    assert len(frames) == count
    assert all(fluid_mask(f).mean() > 0.005 for f in frames)

    shot = tmp_path / "shot.png"
    run = kapka_cli("render", str(cube_nk), "--frame", "5", "-o", str(shot), "--surface")
    assert run.returncode == 0, run.stderr
    picture = np.asarray(Image.open(shot).convert("RGB"))
    assert picture.shape == (720, 1280, 3) and fluid_mask(picture).mean() > 0.01


@pytest.mark.parametrize(
    ("command", "message"),
    [
        (["surface", "{flat}"], "surface meshes need a 3D recording"),
        (["render", "{flat}", "--surface", "--frame", "0"], "--surface needs a 3D recording"),
        (["render", "{box}", "--width", "641", "-o", "m.mp4"], "H.264 needs even sizes"),
        (["render", "{box}", "-o", "m.avi"], "a movie is written as .mp4"),
        (["render", "{box}", "--frame", "0", "-o", "a.jpg"], "a picture is written as .png"),
        (["render", "{box}", "--range", "1:x"], "expected LOW:HIGH"),
        (["surface", "{box}", "--iso", "0"], "surface iso must be at least"),
        (["render", "{box}", "--surface", "--cube-size", "0"], "cube size must be at least"),
    ],
)
def test_bad_render_and_surface_requests_are_one_line_errors(tmp_path, box_nk, command, message):
    flat = tmp_path / "flat.nk"
    if "{flat}" in command:
        scene = kapka.load_scene("dam_break_2d", {"simulation.duration": 0.02})
        kapka.simulate(scene, flat)
    args = [c.format(flat=flat, box=box_nk) for c in command]
    run = kapka_cli(*args, cwd=tmp_path)
    assert run.returncode == 2
    assert_one_line_error(run, message)


def test_fast_2d_recording_renders_in_real_time_at_most_60_fps(tmp_path):
    import imageio_ffmpeg

    flat = tmp_path / "flat.nk"
    kapka.simulate(kapka.load_scene("dam_break_2d", {"simulation.duration": 0.04}), flat)
    with Recording.open(flat) as rec:
        assert rec.scene.simulation.output_rate == 500.0 and len(rec) == 21
    run = kapka_cli("render", str(flat), "--width", "320", "--height", "180", "--quiet")
    assert run.returncode == 0, run.stderr
    assert "3 frames" in run.stdout  # every 10th of 21: frames 0, 10, 20
    reader = imageio_ffmpeg.read_frames(str(tmp_path / "flat.mp4"))
    assert next(reader)["fps"] == pytest.approx(50.0)
    pictures = [np.frombuffer(f, np.uint8).reshape(180, 320, 3) for f in reader]
    assert len(pictures) == 3 and all(fluid_mask(p).mean() > 0.01 for p in pictures)


def test_recording_with_a_gravity_vector_renders(tmp_path):
    """The default speed range is the fall along the gravity vector."""
    tilted = tmp_path / "tilted.nk"
    scene = kapka.load_scene("dam_break_2d", {"simulation.duration": 0.004, "gravity": [3, -4]})
    kapka.simulate(scene, tilted)
    out = tmp_path / "tilted.png"
    run = kapka_cli("render", str(tilted), "--frame", "1", "-o", str(out), "--width", "320")
    assert run.returncode == 0, run.stderr
    assert out.stat().st_size > 0
