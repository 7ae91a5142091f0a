"""Rigid bodies (issue 12, Akinci et al. 2012): a light box floats half submerged and comes
to rest, a heavy one sinks, and fluid and body trade momentum without losing any."""

import numpy as np
import pytest
from helpers import assert_one_line_error, kapka_cli, whole_and_resumed

import kapka

SIDES = (0.096, 0.048)  # 12 x 6 particles of 8 mm: wide enough to float upright


def _tank(density, **more):
    """The 2D resting column, 0.15 m deep, with a box of ``density`` at its surface."""
    return kapka.load_scene(
        "hydrostatic",
        {
            "fluid.particle_radius": 0.004,
            "simulation.duration": 2.5,
            "simulation.output_rate": 10,
            "simulation.gravity_ramp": 0.5,
            "container.max": [0.4, 0.3],
            "blocks": [{"min": [0, 0], "max": [0.4, 0.152]}],
            "bodies": [{"centre": [0.2, 0.152], "size": list(SIDES), "density": density}],
            "probes": [{"kind": "height", "at": [x, 0.0]} for x in (0.04, 0.36)],
            **more,
        },
    )


def test_a_box_half_as_dense_as_water_floats_half_submerged_at_rest():
    scene = _tank(500.0)
    frames, sim = [], kapka.Simulation(scene)
    stats = kapka.simulate(scene, simulation=sim, on_frame=lambda f, s: frames.append(f))
    assert stats.status == "completed" and stats.particles_lost == 0
    body = sim.bodies[0]
    assert body.mass == pytest.approx(500.0 * SIDES[0] * SIDES[1])
    settled = [f for f in frames if f.time >= 1.5]  # a second after gravity's ramp
    level = np.mean([f.probes for f in settled])  # both ends of the tank: the seiche averaged
    bottom = np.mean([f.bodies[0, 1] for f in settled]) - SIDES[1] / 2
    assert (level - bottom) / SIDES[1] == pytest.approx(0.5, rel=0.05)  # the 5%
    heights = [f.bodies[0, 1] for f in settled]
    assert np.ptp(heights) < 0.1 * scene.spacing  # at rest: it moves by under a tenth of D
    assert abs(settled[-1].bodies[0, 0] - 0.2) < scene.spacing  # where it was put


def test_a_box_twice_as_dense_as_water_sinks_to_the_floor():
    scene = _tank(2000.0, **{"simulation.duration": 2.0})
    sim = kapka.Simulation(scene)
    assert kapka.simulate(scene, simulation=sim).status == "completed"
    body = sim.bodies[0]
    bottom = body.centre[1] - SIDES[1] / 2
    assert bottom < scene.spacing  # on the floor, below a film of under one spacing
    assert abs(body.velocity[1]) < 0.01


def test_fluid_and_body_trade_momentum_and_lose_none():
    """Without gravity a block of fluid runs into a body at rest, far from every wall."""
    scene = kapka.load_scene(
        "hydrostatic",
        {
            "gravity": 0.0,
            "fluid.viscosity": 0.0,  # Morris' Laplacian trades momentum only at equal rho
            "fluid.particle_radius": 0.004,
            "simulation.duration": 0.12,
            "simulation.output_rate": 50,
            "container.max": [0.6, 0.4],
            "blocks": [{"min": [0.1, 0.15], "max": [0.2, 0.25], "velocity": [0.5, 0.0]}],
            "bodies": [{"shape": "sphere", "centre": [0.26, 0.2], "size": [0.05], "density": 800}],
        },
    )
    sim = kapka.Simulation(scene)
    mass = sim.material.mass
    momenta = []

    def on_frame(frame, s):
        fluid = mass * frame.velocity.astype(float).sum(axis=0)
        momenta.append(fluid + s.bodies[0].mass * s.bodies[0].velocity[:2])

    kapka.simulate(scene, simulation=sim, on_frame=on_frame)
    start = momenta[0]
    assert sim.bodies[0].velocity[0] > 0.05  # the body was pushed
    for p in momenta:
        np.testing.assert_allclose(p, start, atol=1e-5 * abs(start[0]))  # float32 round-off


def test_bodies_are_recorded_and_resume_bit_for_bit(tmp_path):
    whole, parts = whole_and_resumed(_tank(500.0, **{"simulation.duration": 0.3}), tmp_path, 0.15)
    assert len(whole) == len(parts) == 4
    for a, b in zip(whole, parts, strict=True):
        np.testing.assert_array_equal(a.bodies, b.bodies)
        np.testing.assert_array_equal(a.position, b.position)
    pose = whole[-1].bodies
    assert pose.shape == (1, 7) and np.linalg.norm(pose[0, 3:]) == pytest.approx(1.0)


def test_body_errors_are_one_line(tmp_path):
    base = ["simulate", "hydrostatic", "-o", str(tmp_path / "x.nk"), "--set"]
    for value, fragments in (
        ("bodies=[{centre=[0.1, 0.3], size=[0.05, 0.05]}]", ("bodies.0", "density or mass")),
        ("bodies=[{centre=[0.19, 0.3], size=[0.05, 0.05], mass=1}]", ("outside the container",)),
        ("bodies=[{centre=[0.1, 0.3], size=[0.05], mass=1}]", ("bodies.0.size", "2 components")),
    ):
        assert_one_line_error(kapka_cli(*base, value), *fragments)
    dfsph = kapka_cli(
        *base, "bodies=[{centre=[0.1, 0.3], size=[0.05, 0.05], mass=1}]", "--set",
        "simulation.solver=dfsph",
    )  # fmt: skip
    assert_one_line_error(dfsph, "simulation.solver = wcsph")


def test_bodies_are_exported_and_drawn(tmp_path):
    """USD: the body's mesh under a transform sampled every frame; PLY: its mesh per frame;
    the renderer: the box in its colour where the recording has it."""
    pytest.importorskip("vtkmodules", reason="the export extra (vtk) is not installed")
    from pxr import Usd, UsdGeom

    path = tmp_path / "f.nk"
    overrides = {"simulation.duration": 0.05, "simulation.output_rate": 40}
    kapka.simulate(kapka.load_scene("float", overrides), path)
    assert (
        kapka_cli("export", str(path), "--format", "usd", "-o", str(tmp_path / "f.usda")).returncode
        == 0
    )
    stage = Usd.Stage.Open(str(tmp_path / "f.usda"))
    xform = UsdGeom.Xformable(stage.GetPrimAtPath("/kapka/body_0"))
    translate = xform.GetOrderedXformOps()[0]
    with kapka.Recording.open(path) as rec:
        poses = [rec.frame(k).bodies[0] for k in range(len(rec))]
    assert len(translate.GetTimeSamples()) == len(poses) == 3
    np.testing.assert_allclose(translate.Get(2), poses[2][:3], rtol=1e-6)
    assert (
        kapka_cli("export", str(path), "--format", "ply", "-o", str(tmp_path / "ply")).returncode
        == 0
    )
    import plyfile

    box = plyfile.PlyData.read(str(tmp_path / "ply" / "f_body0_0002.ply"))
    corners = np.stack([box["vertex"][a] for a in "xy"], axis=1)
    np.testing.assert_allclose(corners.mean(axis=0), poses[2][:2], atol=1e-6)
    assert (
        kapka_cli("render", str(path), "--frame", "2", "-o", str(tmp_path / "f.png")).returncode
        == 0
    )
    from PIL import Image

    image = np.asarray(Image.open(tmp_path / "f.png").convert("RGB")).astype(int)
    orange = (
        (image[..., 0] > 180) & (image[..., 1] > 100) & (image[..., 1] < 150) & (image[..., 2] < 80)
    )
    assert orange.sum() > 200  # the box, drawn


def test_a_body_starts_at_its_placement_turned_by_its_rotation():
    """The pose the simulation starts a body from (and the GUI's preview draws it at)."""
    from kapka.bodies import initial_pose, make_body, quaternion_from_degrees

    turned = {"centre": [0.3, 0.1], "size": [0.04, 0.02], "rotate": [0.0, 0.0, 30.0]}
    scene = kapka.load_scene("float", {"bodies": [{**turned, "density": 500.0}]})
    centre, orientation = initial_pose(scene.bodies[0])
    assert centre.tolist() == [0.3, 0.1, 0.0]
    np.testing.assert_allclose(orientation, quaternion_from_degrees([0.0, 0.0, 30.0]))
    assert orientation[0] == pytest.approx(np.cos(np.radians(15.0)))
    body = make_body(scene.bodies[0], 2, scene.spacing, 2)
    np.testing.assert_array_equal(body.centre, centre)
    np.testing.assert_array_equal(body.orientation, orientation)
