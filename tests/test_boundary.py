"""The boundary methods: Akinci's wall sampling, volumes and wall scale, and what every method
must do (densities at rest, sums pointing into the wall, the wall's push and friction)."""

import numpy as np
import pytest

import kapka
from kapka.sph.boundary import BOUNDARIES
from kapka.sph.boundary.akinci2012 import wall_scale
from kapka.sph.boundary.sampling import container_walls, solid_box


@pytest.mark.parametrize("dimension", [2, 3])
@pytest.mark.parametrize("layers", [1, 2, 3])
def test_container_walls_fill_the_layers_outside_every_face_once(dimension, layers):
    spacing, n = 0.1, 10  # a unit box, ten lattice cells along each axis
    points = container_walls([0.0] * dimension, [1.0] * dimension, spacing, layers)
    xs = points[:, :dimension]
    assert len(xs) == (n + 2 * layers) ** dimension - n**dimension
    assert len(np.unique(np.round(xs / spacing, 3), axis=0)) == len(xs)  # no point twice
    outside = ((xs < 0) | (xs > 1)).any(axis=1)
    assert outside.all()
    assert xs.min() > -layers * spacing and xs.max() < 1 + layers * spacing
    if dimension == 2:
        assert (points[:, 2] == 0).all()


@pytest.mark.parametrize("dimension", [2, 3])
def test_solid_box_is_a_shell_of_its_layers(dimension):
    spacing, n, layers = 0.1, 6, 2
    points = solid_box([0.0] * dimension, [0.6] * dimension, spacing, layers)[:, :dimension]
    assert len(points) == n**dimension - (n - 2 * layers) ** dimension
    assert ((points > 0) & (points < 0.6)).all()


def resting_layer(dimension, method="akinci2012"):
    """A fluid 8 layers deep on the floor of a wide container, without gravity."""
    d = dimension
    return kapka.load_scene(
        "hydrostatic",
        {
            "walls.method": method,
            "dimension": d,
            "gravity": 0.0,
            "container.min": [0.0] * d,
            "container.max": [0.4] * d,
            "blocks": [{"min": [0.0] * d, "max": [0.4, 0.08, 0.4][:d]}],
            "fluid.particle_radius": 0.005,
        },
    )


@pytest.mark.parametrize(("dimension", "excess"), [(2, 0.030), (3, 0.026)])
def test_fluid_on_a_flat_wall_starts_at_its_rest_density(dimension, excess):
    """The computed wall scale makes the bottom row, far from the side walls, sit at rho0;
    Akinci's volumes alone (scale 1) over-weight the wall by 3.0% (2D) or 2.6% (3D)."""
    sim = kapka.Simulation(resting_layer(dimension))
    sim.compute_initial_density()
    rho0, s = sim.material.rest_density, sim.diameter
    x = sim.x[:, :dimension]
    lateral = np.delete(np.arange(dimension), 1)
    far = (np.abs(x[:, lateral] - 0.2) < 0.2 - 2 * sim.h).all(axis=1)
    bottom = far & (x[:, 1] < s)
    assert bottom.sum() > 3
    np.testing.assert_allclose(sim.rho[bottom], rho0, rtol=2e-5)
    wall = np.empty(sim.particle_count)
    sim.boundary.volume_sums(sim.x, wall)
    gamma = wall_scale(dimension, s, sim.h, sim.scene.walls.layers, sim.material.mass / rho0)
    unscaled = sim.rho[bottom] + rho0 * wall[bottom] * (1 / gamma - 1)
    np.testing.assert_allclose(unscaled / rho0 - 1, excess, atol=0.002)


@pytest.mark.parametrize("method", list(BOUNDARIES))
@pytest.mark.parametrize("dimension", [2, 3])
def test_the_first_two_rows_on_a_flat_wall_start_at_the_rest_density(method, dimension):
    """The first row exactly (both methods' fits), the second within 0.03% (the density map
    fits the first row's density and slope; it leaves the second 0.02% over in 2D)."""
    sim = kapka.Simulation(resting_layer(dimension, method))
    sim.compute_initial_density()
    x, s = sim.x[:, :dimension], sim.diameter
    lateral = np.delete(np.arange(dimension), 1)
    far = (np.abs(x[:, lateral] - 0.2) < 0.2 - 2 * sim.h).all(axis=1)
    rho0 = sim.material.rest_density
    for row, tolerance in ((0, 1e-4), (1, 3e-4)):
        layer = far & (x[:, 1] > row * s) & (x[:, 1] < (row + 1) * s)
        assert layer.sum() > 3
        np.testing.assert_allclose(sim.rho[layer], rho0, rtol=tolerance)


@pytest.mark.parametrize("method", list(BOUNDARIES))
def test_boundary_sums_point_into_the_wall_and_reach_only_near_it(method):
    sim = kapka.Simulation(resting_layer(3, method))
    sim.find_neighbours()
    n = sim.particle_count
    volume, gradient = np.zeros(n), np.zeros((n, 3))
    sim.boundary.volume_and_gradient_sums(sim.x, volume, gradient)
    far = (np.abs(sim.x - [0.2, 0.04, 0.2]) < [0.1, 0.02, 0.1]).all(axis=1)
    assert far.any() and (sim.boundary.count[far] == 0).all()  # no wall acts there
    floor = (np.abs(sim.x[:, [0, 2]] - 0.2) < 0.1).all(axis=1) & (sim.x[:, 1] < sim.diameter)
    assert (volume[floor] > 0.1).all()
    assert (gradient[floor, 1] < 0).all()  # grad W_ib points from the wall into the fluid's
    np.testing.assert_allclose(gradient[floor][:, [0, 2]], 0.0, atol=1e-6 * np.abs(gradient).max())
    plain = np.empty(n)
    sim.boundary.volume_sums(sim.x, plain)
    near = sim.boundary.count > 0  # the sums are written where a wall acts
    np.testing.assert_allclose(plain[near], volume[near], rtol=1e-12)


@pytest.mark.parametrize("method", list(BOUNDARIES))
def test_wall_pushes_a_pressed_particle_off_and_friction_opposes_sliding(method):
    """The push of a pressure, friction against sliding; at p = 0, at rest and without
    gravity (no hydrostatic head), nothing."""
    scene = resting_layer(3, method)
    scene.walls.viscosity = 0.01
    sim = kapka.Simulation(scene)
    sim.find_neighbours()
    n = sim.particle_count
    floor = (np.abs(sim.x[:, [0, 2]] - 0.2) < 0.1).all(axis=1) & (sim.x[:, 1] < sim.diameter)
    rho = np.full(n, 1000.0, np.float32)
    p = np.full(n, 500.0, np.float32)
    v = np.zeros((n, 3), np.float32)
    v[:, 0] = 0.5
    push = np.zeros((n, 3))
    sim.boundary.forces(sim.x, v, rho, p, sim.material, push)
    assert (push[floor, 1] > 0).all()
    assert (push[floor, 0] < 0).all()  # friction against the sliding
    still = np.zeros((n, 3))
    sim.boundary.forces(sim.x, np.zeros_like(v), rho, p, sim.material, still)
    np.testing.assert_allclose(still[floor, 0], 0.0, atol=1e-6 * np.abs(still).max())
    none = np.zeros((n, 3))
    sim.boundary.forces(sim.x, np.zeros_like(v), rho, np.zeros_like(p), sim.material, none)
    assert (none == 0).all()


def test_boundary_methods_are_chosen_by_the_scene():
    assert set(BOUNDARIES) == {"akinci2012", "koschier2017"}
    assert kapka.load_scene("cube").walls.method == "koschier2017"
    sim = kapka.Simulation(kapka.load_scene("cube", {"walls.method": "akinci2012"}))
    assert type(sim.boundary).__name__ == "Akinci2012"
    with pytest.raises(kapka.SceneError, match="walls.method: 'nothing' is not one of"):
        kapka.load_scene("cube", {"walls.method": "nothing"})
