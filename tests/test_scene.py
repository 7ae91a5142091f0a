"""Scene loading, overrides and one-line validation errors."""

import pytest

import kapka
from kapka.scene import SceneError, builtin_scenes, load_scene, scene_from_dict, schema


@pytest.mark.parametrize("name", builtin_scenes())
def test_builtin_scenes_load_and_round_trip_through_toml(name):
    import tomllib

    scene = load_scene(name)
    again = scene_from_dict(tomllib.loads(scene.to_toml()))
    assert again == scene


def test_cube_is_the_seeds_14_cubed_particles():
    sim = kapka.Simulation(load_scene("cube"))
    assert sim.particle_count == 14**3


def test_overrides_from_strings_and_dicts():
    scene = load_scene("cube", ["fluid.viscosity=0.5", "fluid.eos=tait", "gravity=0"])
    assert scene.fluid.viscosity == 0.5 and scene.fluid.eos == "tait" and scene.gravity == 0.0
    scene = load_scene("dam_break", {"blocks.0.max": [0.2, 0.3, 0.3]})
    assert scene.blocks[0].max == [0.2, 0.3, 0.3]


def test_every_field_has_unit_and_description():
    fields = schema()
    keys = {f.key for f in fields}
    for seed_parameter in (
        "fluid.viscosity",
        "fluid.stiffness",
        "fluid.surface_tension",
        "fluid.rest_density",
        "simulation.duration",
        "fluid.particle_radius",
        "fluid.spacing",
        "gravity",
    ):
        assert seed_parameter in keys
    assert all(f.doc for f in fields)


def load_scene_text():
    from kapka.scene import builtin_scene_text

    return builtin_scene_text("cube")


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ({"fluid.colour": "blue"}, r"fluid\.colour: unknown key"),
        ({"fluid.viscosity": "thick"}, r"fluid\.viscosity: expected float, got a string"),
        ({"fluid.particle_radius": -0.01}, r"fluid\.particle_radius: must be positive"),
        ({"fluid.spacing": -1.0}, r"fluid\.spacing: must be positive"),
        ({"simulation.duration": 0}, r"simulation\.duration: must be positive"),
        ({"blocks.0.min": [0.5, 0.7, 0.5]}, r"blocks\.0: block .* lies outside the container"),
        ({"dimension": 4}, r"dimension: 4 is not one of 2, 3"),
        ({"container.max": [1.0, 1.0]}, r"container\.max: expected 3 components"),
        ({"fluid.particle_radius": 1e-5, "blocks.0.count": [5000] * 3}, r"particles need about"),
        ({"fluid.eos": "ideal_gas"}, r"fluid\.eos: 'ideal_gas' is not one of linear, tait"),
        ({"gravity": -9.81}, r"gravity: must be at least 0, got -9.81 \(a number is the size"),
        ({"gravity": [0.0, -9.81]}, r"gravity: expected 3 components for a 3D scene, got 2"),
        ({"gravity": [0.0, "down", 0.0]}, r"gravity\[1\]: expected float, got a string"),
        ({"simulation.solver": "sph"}, r"simulation\.solver: 'sph' is not one of wcsph, dfsph"),
        ({"iisph.max_iterations": 1}, r"iisph\.max_iterations: must be at least 2, got 1"),
        ({"iisph.tolerance": 1e-3}, r"iisph\.tolerance: unknown key"),
    ],
)
def test_bad_scene_gives_one_line_naming_file_and_field(override, message):
    with pytest.raises(SceneError, match=message) as info:
        load_scene("cube", override)
    text = str(info.value)
    assert "\n" not in text and text.startswith("scene 'cube': ")


def test_solver_tables_come_from_the_registry_and_round_trip():
    from kapka.sph.solvers import SOLVERS

    scene = load_scene("cube", {"iisph.max_error": 5e-4, "simulation.solver": "iisph"})
    assert scene.solver_settings("iisph").max_error == 5e-4
    assert scene.solver_settings("wcsph").artificial_viscosity == 0.02  # its default
    keys = {f.key for f in schema()}
    for name, solver in SOLVERS.items():
        if solver.Settings is not None:
            assert any(key.startswith(f"{name}.") for key in keys)
    assert set(schema_choices("simulation.solver")) == set(SOLVERS)
    import tomllib

    assert scene_from_dict(tomllib.loads(scene.to_toml())) == scene


def schema_choices(key):
    return next(f.choices for f in schema() if f.key == key)


def test_gravity_is_a_size_along_minus_y_or_a_vector():
    assert load_scene("cube").gravity_vector == (0.0, -9.81, 0.0)
    assert load_scene("cube", {"gravity": [1.0, -9.0, 0.5]}).gravity_vector == (1.0, -9.0, 0.5)
    flat = load_scene("dam_break_2d", {"gravity": [2, -9]})
    assert flat.gravity_vector == (2.0, -9.0, 0.0)
    cube = load_scene("cube")  # a 0.6 x 0.8 x 0.6 m box
    assert (cube.gravity_size, cube.fall_height()) == (9.81, 0.8)
    tilted = load_scene("cube", {"gravity": [3.0, -4.0, 0.0]})
    assert tilted.gravity_size == pytest.approx(5.0)
    assert tilted.fall_height() == pytest.approx(0.6 * 0.6 + 0.8 * 0.8)
    assert load_scene("droplet").fall_height() == 0.0  # no gravity


def test_bad_toml_file_names_the_file(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text("[fluid\nviscosity = 1\n")
    with pytest.raises(SceneError, match=r"broken\.toml: not valid TOML"):
        load_scene(str(path))
    with pytest.raises(SceneError, match=r"missing\.toml: no such scene file"):
        load_scene(str(tmp_path / "missing.toml"))


def test_scene_file_errors_name_the_file(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text(load_scene_text().replace("viscosity = 0.002", "viscosity = -3.0"))
    with pytest.raises(SceneError, match=r"mine\.toml: fluid\.viscosity: must be at least 0"):
        load_scene(path)


def test_bad_override_syntax():
    with pytest.raises(SceneError, match="expected KEY=VALUE"):
        load_scene("cube", ["fluid.viscosity"])
    with pytest.raises(SceneError, match="not an index below 1"):
        load_scene("cube", ["blocks.3.min=[0,0,0]"])


def test_obstacles_displace_fluid_and_become_walls():
    plain = kapka.Simulation(load_scene("dam_break_2d"))
    scene = load_scene("dam_break_2d", {"obstacles": [{"min": [0.02, 0.0], "max": [0.04, 0.03]}]})
    sim = kapka.Simulation(scene)
    assert sim.particle_count < plain.particle_count
    for s in (sim, plain):
        s.find_neighbours()
    assert (sim.boundary.count > 0).sum() > (plain.boundary.count > 0).sum()  # walls act there


@pytest.mark.parametrize("dimension, share", [(2, 0.25), (3, 1 / 6)])
def test_an_ellipsoid_block_fills_the_ellipsoid_inscribed_in_its_box(dimension, share):
    """Semi-axes 0.1, 0.2 (and 0.15) m about (0.3, 0.4, 0.3): every particle inside, and as
    many as the ellipsoid's volume over the particle volume within 2%."""
    import math

    import numpy as np

    half, centre = np.array([0.1, 0.2, 0.15])[:dimension], np.array([0.3, 0.4, 0.3])[:dimension]
    overrides = {
        "dimension": dimension,
        "container.min": [0.0] * dimension,
        "container.max": [0.6, 0.8, 0.6][:dimension],
        "blocks": [{"min": list(centre - half), "max": list(centre + half), "shape": "ellipsoid"}],
    }
    scene = load_scene("cube", overrides)
    sim = kapka.Simulation(scene)
    x = sim.x[:, :dimension]
    assert ((((x - centre) / half) ** 2).sum(axis=1) <= 1.0).all()
    volume = math.pi * share * 2**dimension * np.prod(half)
    assert sim.particle_count == pytest.approx(volume / scene.spacing**dimension, rel=0.02)
    assert scene.fluid_particle_estimate() == pytest.approx(sim.particle_count, rel=0.05)


def test_a_mesh_block_takes_no_shape():
    block = {"mesh": "blob", "shape": "ellipsoid"}
    with pytest.raises(SceneError, match=r"blocks\.0: a mesh block takes no max, count or shape"):
        load_scene("cube", {"blocks": [block]})
