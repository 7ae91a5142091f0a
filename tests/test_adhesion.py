"""Adhesion to the walls (kapka.sph.boundary.adhesion, Akinci et al. 2013): its energy is the
work of adhesion W per wetted area, its force that energy's gradient, for both boundary
methods, and a drop held to a floor by it wets more of the floor the larger W is."""

import numpy as np
import pytest

import kapka
from kapka.scene import SceneError


def resting_block(method, dimension, columns, work=0.1, diameter=0.02, **more):
    """A simulation of a lattice block ``columns`` particles wide and high on the floor of a
    container as wide as it (periodic along the floor for the density map, walled for the
    boundary particles), with the adhesion W = ``work``, and the area the block wets."""
    side = columns * diameter
    periodic = method == "koschier2017"
    scene = kapka.load_scene(
        "droplet",
        {
            "dimension": dimension,
            "fluid.particle_radius": diameter / 2,
            "fluid.surface_tension_model": "akinci2013",
            "walls.method": method,
            "walls.adhesion": work,
            "container.min": [0.0] * dimension,
            "container.max": [side, 1.0, side][:dimension],
            "container.periodic": ["x", "z"][: dimension - 1] if periodic else [],
            "blocks": [{"min": [0.0] * dimension, "count": [columns] * dimension}],
        }
        | more,
    )
    sim = kapka.Simulation(scene)
    sim.find_neighbours()
    floor = side ** (dimension - 1)
    sides = 0.0 if periodic else 2 * (dimension - 1) * side ** (dimension - 2) * side
    return sim, floor + sides


@pytest.mark.parametrize("dimension", [2, 3])
@pytest.mark.parametrize(
    "method, columns, tolerance",
    # a flat wall of the density map is exact but for its tables; the boundary particles'
    # container also has edges, which wet less, so it is a box of walls within 5%
    [("koschier2017", 10, 0.005), ("akinci2012", 16, 0.05)],
)
def test_a_wetted_wall_holds_the_work_of_adhesion_per_area(method, columns, tolerance, dimension):
    sim, area = resting_block(method, dimension, columns)
    energy = sim.boundary.adhesion_energy(sim.x)
    assert energy / area == pytest.approx(-0.1, rel=tolerance)


@pytest.mark.parametrize("dimension", [2, 3])
@pytest.mark.parametrize("method, tolerance", [("koschier2017", 0.03), ("akinci2012", 0.01)])
def test_the_adhesion_is_the_gradient_of_its_energy(method, tolerance, dimension):
    """a_i = -grad_i U / m by central differences, particles jittered by 0.3 D near a floor
    and the walls of a box; the density map's pull is the gradient of its tabulated
    potential to within the tables' interpolation."""
    diameter = 0.02
    sim, _ = resting_block(method, dimension, 10, diameter=diameter, gravity=0.0)
    rng = np.random.default_rng(1)
    sim.x[:, :dimension] += (rng.random((sim.particle_count, dimension)) - 0.5) * 0.3 * diameter
    sim.x[:, 1] = np.maximum(sim.x[:, 1], 0.3 * diameter)
    sim.find_neighbours()
    rho = np.full(sim.particle_count, sim.material.rest_density, np.float32)
    p, v = np.zeros_like(rho), np.zeros_like(sim.v)
    with_pull, without = np.zeros((2, sim.particle_count, 3))
    sim.boundary.forces(sim.x, v, rho, p, sim.material, with_pull)
    sim.boundary.adhesion, strength = 0.0, sim.boundary.adhesion
    sim.boundary.forces(sim.x, v, rho, p, sim.material, without)
    sim.boundary.adhesion = strength
    pull, step, pairs = with_pull - without, 1e-4 * diameter, []
    for i in sim.boundary.near[:40]:
        for axis in range(dimension):
            x = sim.x.astype(np.float64)
            x[i, axis] += step
            up = sim.boundary.adhesion_energy(x)
            x[i, axis] -= 2 * step
            down = sim.boundary.adhesion_energy(x)
            pairs.append((pull[i, axis], -(up - down) / (2 * step * sim.material.mass)))
    pairs = np.array(pairs)
    largest = np.abs(pairs[:, 1]).max()
    assert largest > 0.1  # m/s^2: the walls pull
    assert np.abs(pairs[:, 0] - pairs[:, 1]).max() < tolerance * largest


def floor_contact(work, sigma=0.0728, diameter=0.001, side=16):
    """A 2D square of water, ``side`` particles wide, released on a floor without gravity
    under Akinci's cohesion with the adhesion W = ``work``; after 0.5 s: the half-width of the
    particles touching the floor (m) and the lowest particle's height."""
    scene = kapka.load_scene(
        "droplet",
        {
            "dimension": 2,
            "fluid.particle_radius": diameter / 2,
            "fluid.surface_tension": sigma,
            "fluid.surface_tension_model": "akinci2013",
            "fluid.viscosity": 1e-4,
            "walls.adhesion": work,
            "container.min": [0.0, 0.0],
            "container.max": [0.08, 0.04],
            "blocks": [{"min": [0.04 - side * diameter / 2, 0.0], "count": [side, side]}],
            "simulation.duration": 0.5,
        },
    )
    sim = kapka.Simulation(scene)
    sim.compute_initial_density()
    while sim.time < 0.5:
        sim.step()
    assert sim.particle_count == sim.initial_count
    x = sim.x[:, :2].astype(float)
    base = x[x[:, 1] < x[:, 1].min() + 0.5 * diameter, 0]
    return (base.max() - base.min() + diameter) / 2, x[:, 1].min()


def test_a_drop_wets_more_of_a_floor_the_more_it_adheres():
    """W = sigma / 2, sigma and 2 sigma (Young's 120, 90 and 0 degrees): the drop stays on the
    floor and its wetted width grows with W (its cohesion, an elastic solid's, does not let it
    flow to Young's angle: the manual, "Surface tension"). Measured: 5.7, 7.0 and 10.4 mm."""
    sigma = 0.0728
    widths = []
    for work in (0.5 * sigma, sigma, 2 * sigma):
        width, lowest = floor_contact(work)
        assert lowest < 0.001  # within a diameter of the floor
        widths.append(width)
    assert widths[0] < widths[1] < widths[2]
    assert widths[2] > 1.3 * widths[0]


@pytest.mark.parametrize(
    "overrides, named",
    [
        ({"fluid.surface_tension_model": "morris2000"}, "sheds particles"),
        ({"fluid.surface_tension": 0.0}, "needs a surface tension"),
    ],
)
def test_adhesion_without_a_cohesion_that_holds_the_fluid_is_refused(overrides, named):
    with pytest.raises(SceneError, match=f"walls.adhesion: .*{named}"):
        kapka.load_scene(
            "droplet",
            {"walls.adhesion": 0.1, "fluid.surface_tension_model": "akinci2013"} | overrides,
        )
