"""Inlets and outlets (issue 12): a jet from an inlet falls on its parabola and leaves
through an outlet at the rate it came in."""

import math

import numpy as np
import pytest
from helpers import assert_one_line_error, kapka_cli, whole_and_resumed

import kapka
from kapka.inlets import openings
from kapka.simulation import particle_volume

X0, Y0, U = 0.03, 0.3, 1.0  # the opening's centre and the jet's speed


def _jet(solver="dfsph", **more):
    """A 2D horizontal jet, 17 particles wide, falling into an outlet along the floor."""
    return kapka.load_scene(
        "dam_break_2d",
        {
            "blocks": [],
            "container.max": [0.6, 0.4],
            "simulation.solver": solver,
            "simulation.duration": 0.5,
            "simulation.output_rate": 100,
            "inlets": [{"centre": [X0, Y0], "width": 0.02, "velocity": [U, 0.0]}],
            "outlets": [{"min": [0.0, 0.0], "max": [0.6, 0.03]}],
            **more,
        },
    )


@pytest.fixture(scope="module")
def jet(tmp_path_factory):
    path = tmp_path_factory.mktemp("jet") / "jet.nk"
    scene = _jet()
    stats = kapka.simulate(scene, path)
    return scene, stats, path


def test_outflow_equals_the_inflow_once_steady(jet):
    scene, stats, path = jet
    assert stats.status == "completed" and stats.particles_lost == 0
    opening = openings(scene)[0]
    assert opening.flow_rate == pytest.approx(17 * scene.spacing * U)
    with kapka.Recording.open(path) as rec:
        t, out = rec.times, rec.frame_table("particles_out")
        counts = rec.frame_table("count")
    steady = t >= 0.3  # the jet reached the outlet at t = 0.24 s
    rate = np.polyfit(t[steady], out[steady], 1)[0]  # particles per second
    volume = particle_volume(2, scene.spacing, scene.support_radius)
    assert rate * volume == pytest.approx(opening.flow_rate, rel=0.02)  # the 2%
    assert np.ptp(counts[steady]) < 0.02 * counts[steady].mean()  # the fluid in the box holds


def test_the_jet_falls_on_a_parabola(jet):
    scene, _, path = jet
    with kapka.Recording.open(path) as rec:
        frame = rec.frame(int(np.argmin(np.abs(rec.times - 0.2))))
    x, y = frame.position[:, 0].astype(float), frame.position[:, 1].astype(float)
    g, d = scene.gravity_size, scene.spacing
    edges = np.arange(X0 + d, 0.2, 10 * d)  # from the opening to where the jet is 0.14 m lower
    which = np.digitize(x, edges)
    centre = np.array([y[which == k].mean() for k in range(1, len(edges))])
    middle = np.array([x[which == k].mean() for k in range(1, len(edges))])
    parabola = Y0 - g * (middle - X0) ** 2 / (2 * U**2)
    assert np.abs(centre - parabola).max() < d  # the one particle spacing


def test_an_inlet_emits_its_layers_on_time():
    scene = kapka.load_scene(
        "cube",
        {
            "gravity": 0.0,
            "blocks": [],
            "simulation.duration": 0.05,
            "simulation.solver": "iisph",
            "inlets": [
                {"shape": "disc", "centre": [0.5, 0.5, 0.5], "width": 0.1, "velocity": [0, 0, 2.0]},
                {"centre": [0.2, 0.5, 0.5], "width": 0.06, "height": 0.1, "velocity": [1, 0, 0],
                 "stop": 0.03},
            ],
        },
    )  # fmt: skip
    disc, rectangle = openings(scene)
    radius = scene.fluid.particle_radius
    assert len(rectangle.points) == 3 * 5  # 0.06 x 0.1 m on the 0.02 m lattice
    assert np.allclose(rectangle.points[:, 0], 0.2)
    offsets = np.linalg.norm(disc.points - [0.5, 0.5, 0.5], axis=1)
    assert offsets.max() <= 0.05 + 1e-9 and len(disc.points) == 21  # the disc on the lattice
    assert np.allclose(disc.points[:, 2], 0.5)
    stats = kapka.simulate(scene)
    layers = math.floor(0.05 / disc.interval + 1e-9) + 1
    stopped = math.ceil(0.03 / rectangle.interval - 1e-9)  # layers before t = 0.03 s
    assert stats.particles == layers * 21 + stopped * 15
    assert radius == 0.01


def test_a_jet_resumed_repeats_the_uninterrupted_run(tmp_path):
    whole, parts = whole_and_resumed(
        _jet("wcsph", **{"simulation.duration": 0.03}), tmp_path, 0.012
    )
    assert len(whole) == len(parts) == 4 and whole[-1].ids.shape[0] > 400
    for a, b in zip(whole, parts, strict=True):
        np.testing.assert_array_equal(a.ids, b.ids)
        np.testing.assert_array_equal(a.position, b.position)


def test_inlet_and_outlet_errors_name_the_field(tmp_path):
    base = ["simulate", "dam_break_2d", "-o", str(tmp_path / "x.nk"), "--set", "blocks=[]"]
    inlet = "inlets=[{{centre=[{}], width=0.02, velocity=[{}]{}}}]"
    for value, fragments in (
        (inlet.format("0.35, 0.05", "1, 0", ""), ("inlets.0", "outside the container")),
        (inlet.format("0.0005, 0.05", "1, 0", ""), ("inlets.0", "support radius behind it")),
        (inlet.format("0.3, 0.05", "0, 0", ""), ("inlets.0.velocity", "zero")),
        (inlet.format("0.2, 0.05", "1, 0", ", shape='disc'"), ("inlets.0.shape", "segment")),
        (inlet.format("0.2, 0.05", "1, 0", ", start=1, stop=0.5"), ("inlets.0.stop",)),
        (inlet.format("0.2, 0.05", "1", ""), ("inlets.0.velocity", "2 components")),
    ):
        assert_one_line_error(kapka_cli(*base, "--set", value), *fragments)
    outlet = kapka_cli(*base[:-2], "--set", "outlets=[{min=[0.1, 0], max=[0, 0.1]}]")
    assert_one_line_error(outlet, "outlets.0", "max must exceed min")
    empty = kapka_cli(*base)
    assert_one_line_error(empty, "no fluid", "[[inlets]]")
