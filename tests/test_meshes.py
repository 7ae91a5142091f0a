"""Geometry from meshes (issue 12): a mesh container holds a fluid at rest at the
hydrostatic pressure, poured water does not get through a mesh obstacle, a mesh fills with
fluid, and a bad mesh is a one-line error."""

import importlib.resources

import numpy as np
import pytest
from helpers import assert_one_line_error, kapka_cli

import kapka
from kapka.meshes import inside, near_surface, placed


def test_fluid_rests_in_a_mesh_cylinder_at_the_hydrostatic_pressure():
    """The built-in cylinder (0.2 m across) as the container's wall, filled 0.15 m deep."""
    radius = 0.005
    scene = kapka.load_scene(
        "hydrostatic",
        {
            "dimension": 3,
            "simulation.solver": "dfsph",
            "fluid.particle_radius": radius,
            "simulation.duration": 2.0,
            "simulation.output_rate": 10,
            "container.min": [-0.15, -0.05, -0.15],
            "container.max": [0.15, 0.4, 0.15],
            "container.mesh": "cylinder",
            "blocks": [{"min": [-0.1, 0.0, -0.1], "max": [0.1, 0.15, 0.1]}],
        },
    )
    frames = []
    stats = kapka.simulate(scene, on_frame=lambda f, s: frames.append(f))
    assert stats.status == "completed" and stats.particles_lost == 0
    last, d = frames[-1], 2 * radius
    x = last.position
    assert np.hypot(x[:, 0], x[:, 2]).max() < 0.1 + 0.45 * d  # none in the wall
    assert x[:, 1].min() > 0.0
    assert np.abs(last.velocity).max() < 0.03  # at rest
    assert last.density_error < 2e-4  # DFSPH's 0.01% (its volume kept)
    surface = np.percentile(x[:, 1], 99.9) + d / 2
    floor = x[:, 1] < d
    exact = 1000 * 9.81 * (surface - x[floor, 1].mean())
    assert last.pressure[floor].mean() == pytest.approx(exact, rel=0.02)  # the 2%


def test_poured_water_does_not_get_through_a_mesh_ramp():
    """The 2 m/s jet presses particles into the wall's first layer: a few of its 3,737 reach
    more than one spacing into the ramp in some frame (1-5, median 3, in 20 runs of each of
    two versions with the viscosity changed by up to 2 parts in a thousand: the count is
    chaotic), none 1.5 spacings (six runs)."""
    scene = kapka.load_scene("ramp", {"simulation.duration": 1.0})
    ramp = placed(scene.obstacles[0], closed=True)
    worst, deepest = [], []

    def on_frame(frame, sim):
        into = inside(ramp, frame.position)
        worst.append(int((into & ~near_surface(ramp, frame.position, scene.spacing)).sum()))
        deepest.append(int((into & ~near_surface(ramp, frame.position, 1.5 * scene.spacing)).sum()))

    stats = kapka.simulate(scene, on_frame=on_frame)
    assert stats.status == "completed" and stats.particles_lost == 0
    assert stats.particles_in > 2000 and stats.particles_out > 500  # it ran down and off
    assert max(deepest) == 0 and max(worst) <= 8, f"{max(worst)} deep, {max(deepest)} deeper"


def test_a_mesh_block_fills_the_mesh_with_fluid():
    scene = kapka.load_scene(
        "droplet",
        {
            "gravity": 0.0,
            "simulation.duration": 0.01,
            "container.min": [-0.1, -0.1, -0.1],
            "container.max": [0.1, 0.1, 0.1],
            "blocks": [
                {"mesh": "blob", "scale": 0.5, "rotate": [0, 0, 90], "translate": [0.02, 0, 0]}
            ],
        },
    )
    blob = placed(scene.blocks[0], closed=True)
    assert blob.bounds[0][0] == pytest.approx(0.02 - 0.0228, abs=1e-3)  # rotated, then moved
    sim = kapka.Simulation(scene)
    assert inside(blob, sim.x).all()
    expected = blob.volume / scene.spacing**3
    assert sim.particle_count == pytest.approx(expected, rel=0.1)


def test_the_inside_test_is_the_winding_number_and_agrees_with_trimesh():
    """Points inside a ball's mesh by winding number (either orientation of its faces) are
    those of trimesh's ray test, away from the surface; trimesh's test had held every
    ray-triangle pair at once (a 20,480-triangle ellipsoid filled at 1.5 mm: 12.6 GB, 37 s;
    now 0.19 GB, 4 s)."""
    import trimesh

    ball = trimesh.creation.icosphere(subdivisions=3)  # 1,280 triangles, radius 1
    points = np.random.default_rng(0).uniform(-1.2, 1.2, (20_000, 3))
    radius = np.linalg.norm(points, axis=1)
    clear = np.abs(radius - 0.99) > 0.02  # the facets lie between r = 0.98 and 1
    result = inside(ball, points)
    np.testing.assert_array_equal(result[clear], ball.contains(points[clear]))
    assert 0.2 < result.mean() < 0.4  # the ball's share of the cube: 4.19 / 13.8
    flipped = trimesh.Trimesh(ball.vertices, ball.faces[:, ::-1], process=False)
    np.testing.assert_array_equal(inside(flipped, points), result)


def test_mesh_errors_are_one_line(tmp_path):
    open_mesh = tmp_path / "open.obj"
    open_mesh.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    (tmp_path / "bad.obj").write_text("this is not a mesh\n")
    base = ["simulate", "cube", "-o", str(tmp_path / "x.nk")]
    for value, fragments in (
        ("obstacles=[{mesh='missing.obj'}]", ("obstacles.0.mesh", "no such mesh file")),
        (f"obstacles=[{{mesh='{open_mesh}'}}]", ("obstacles.0.mesh", "not closed")),
        ("obstacles=[{mesh='ramp.txt'}]", ("OBJ, STL or PLY",)),
        (f"obstacles=[{{mesh='{tmp_path / 'bad.obj'}'}}]", ("obstacles.0.mesh", "bad.obj")),
        ("obstacles=[{min=[0.1, 0, 0.1]}]", ("obstacles.0", "min and max")),
        ("blocks=[{mesh='blob', count=[2, 2, 2]}]", ("blocks.0", "no max, count or shape")),
    ):
        assert_one_line_error(kapka_cli(*base, "--set", value), *fragments)
    flat = kapka_cli("simulate", "dam_break_2d", "--set", "obstacles=[{mesh='ramp'}]")
    assert_one_line_error(flat, "meshes need a 3D scene")
    # an open mesh is fine as the container's wall
    scene = kapka.load_scene(
        "cube", {"container.mesh": str(open_mesh), "simulation.duration": 0.01}
    )
    assert scene.container.mesh == str(open_mesh)


def test_mesh_paths_are_found_beside_the_scene_file(tmp_path):
    """A relative mesh path means the scene file's folder, for every item that takes a mesh,
    and the scene keeps it absolute (so a recording's scene still finds it)."""
    folder = tmp_path / "scenes"
    folder.mkdir()
    (folder / "lump.obj").write_text(
        (importlib.resources.files("kapka.data") / "meshes" / "blob.obj").read_text()
    )
    (folder / "lumps.toml").write_text(
        kapka.scene.builtin_scene_text("cube")
        + '\n[[obstacles]]\nmesh = "lump.obj"\ntranslate = [0.3, 0.1, 0.3]\n'
        + '\n[[bodies]]\nmesh = "lump.obj"\ntranslate = [0.3, 0.5, 0.3]\ndensity = 500.0\n'
    )
    scene = kapka.load_scene(folder / "lumps.toml")
    assert scene.obstacles[0].mesh == scene.bodies[0].mesh == str((folder / "lump.obj").resolve())
    assert [where for where, _, _ in scene.mesh_items()] == ["obstacles.0", "bodies.0"]
