"""Surface tension in N/m (kapka.sph.surface_tension): each model's strength makes the energy
per area of a free surface sigma, measured on periodic slabs of fluid; the continuum surface
force pushes a ball with Laplace's pressure."""

import math

import numpy as np
import pytest
import trimesh

import kapka
from kapka.sph.surface_tension import SURFACE_TENSIONS, morris2000
from kapka.validate import DROP_MODEL


def slab_energy(model, dimension, layers, sigma=0.5, diameter=0.02):
    """The surface tension's energy (J) of a slab ``layers`` particles thick, periodic along
    the other axes, and the area of one of its two faces (m^2, per metre of depth in 2D)."""
    side = 10 * diameter
    lower, upper = [0.0] * dimension, [side, 1.0, side][:dimension]
    lower_block = [0.0, 0.3, 0.0][:dimension]
    upper_block = [side, 0.3 + layers * diameter, side][:dimension]
    scene = kapka.load_scene(
        "droplet",
        {
            "dimension": dimension,
            "fluid.particle_radius": diameter / 2,
            "fluid.surface_tension": sigma,
            "fluid.surface_tension_model": model,
            "container.min": lower,
            "container.max": upper,
            "container.periodic": ["x", "z"][: dimension - 1],
            "blocks": [{"min": lower_block, "max": upper_block}],
        },
    )
    sim = kapka.Simulation(scene)
    sim.find_neighbours()
    work = np.empty((sim.particle_count, 3))
    args = (sim.nbr, sim.count, sim.material, sim.tension, work)
    return sim.tension_model.energy(sim.x, sim.rho, *args), side ** (dimension - 1)


@pytest.mark.parametrize("dimension", [2, 3])
@pytest.mark.parametrize("model", list(SURFACE_TENSIONS))
def test_a_free_surface_costs_sigma_per_area(model, dimension):
    """E(n layers) = n e_bulk + 2 sigma A, so sigma = (2 E(8) - E(16)) / 2 A."""
    thin, area = slab_energy(model, dimension, 8)
    thick, _ = slab_energy(model, dimension, 16)
    if SURFACE_TENSIONS[model].PAIRWISE:
        assert thin < 0 and thick < thin  # bound, more so the thicker the slab
    else:
        assert thick == pytest.approx(thin, rel=1e-6)  # an area's energy only
    assert (2 * thin - thick) / (2 * area) == pytest.approx(0.5, rel=1e-4)


def test_a_scene_without_a_model_gets_the_one_the_droplet_case_validates():
    """A user who sets sigma alone gets the surface tension that rings a drop at Rayleigh's
    period (kapka validate), not a cohesion that rings at 0.35-0.45 of it."""
    scene = kapka.load_scene("cube", {"fluid.surface_tension": 0.0728})
    assert scene.fluid.surface_tension_model == DROP_MODEL
    assert kapka.Simulation(scene).tension_model is morris2000
    with pytest.raises(kapka.SceneError, match="walls.adhesion: needs .*akinci2013"):
        kapka.load_scene("cube", {"fluid.surface_tension": 0.0728, "walls.adhesion": 0.07})


def ball_forces(tmp_path, radius, jitter, sigma=0.0728, diameter=0.002):
    """The continuum surface force on a ball of lattice particles (a mesh block), jittered by
    ``jitter`` diameters: the sum of its inward parts (N), its net force (N) and the ball's
    volume-equivalent radius (m)."""
    ball = trimesh.creation.icosphere(subdivisions=4, radius=radius)
    ball.export(tmp_path / "ball.obj")
    scene = kapka.load_scene(
        "droplet",
        {
            "fluid.particle_radius": diameter / 2,
            "fluid.surface_tension": sigma,
            "fluid.surface_tension_model": "morris2000",
            "blocks": [{"mesh": str(tmp_path / "ball.obj"), "translate": [0.03, 0.03, 0.03]}],
        },
    )
    sim = kapka.Simulation(scene)
    rng = np.random.default_rng(2)
    sim.x += rng.normal(0, jitter * diameter, sim.x.shape).astype(np.float32)
    sim.find_neighbours()
    n = sim.particle_count
    rho = np.full(n, sim.material.rest_density, np.float32)
    work, a = np.empty((n, 3)), np.empty((n, 3))
    morris2000.accelerations(sim.x, rho, sim.nbr, sim.count, sim.material, sim.tension, work, a)
    force = sim.material.mass * a
    outward = sim.x - sim.x.mean(axis=0)
    outward /= np.linalg.norm(outward, axis=1)[:, None]
    equivalent = (3 * n * diameter**3 / (4 * math.pi)) ** (1 / 3)
    return -(force * outward).sum(), force.sum(axis=0), equivalent


@pytest.mark.parametrize("radius", [0.010, 0.016, 0.024])
@pytest.mark.parametrize("jitter", [0.0, 0.1])
def test_curvature_force_is_laplaces_pressure_on_a_ball(tmp_path, radius, jitter):
    """Summed over the ball, the inward force is the Laplace jump 2 sigma / R over its area,
    8 pi sigma R, within 15% for R / D = 5-12 (measured 0.89, 0.94 and 1.02 on the lattice,
    0.87, 0.95 and 1.04 with the particles jittered by a tenth of their spacing); the net
    force is under 2% of it (1.0% measured)."""
    inward, net, equivalent = ball_forces(tmp_path, radius, jitter)
    laplace = 8 * math.pi * 0.0728 * equivalent
    assert inward / laplace == pytest.approx(1.0, abs=0.15)
    assert np.abs(net).max() < 0.02 * inward


@pytest.mark.parametrize("radius", [0.010, 0.024])
def test_curvature_force_is_laplaces_pressure_on_a_disc(radius, sigma=0.0728, diameter=0.002):
    """In 2D, on a disc cut from the lattice and jittered by a tenth of a spacing, the inward
    force is sigma / R over the circumference, 2 pi sigma, within 10% (0.96-0.99 measured)."""
    scene = kapka.load_scene(
        "droplet",
        {
            "dimension": 2,
            "fluid.particle_radius": diameter / 2,
            "fluid.surface_tension": sigma,
            "container.min": [0.0, 0.0],
            "container.max": [0.1, 0.1],
            "blocks": [{"min": [0.02, 0.02], "max": [0.08, 0.08]}],
        },
    )
    assert scene.fluid.surface_tension_model == "morris2000"  # the droplet scene's
    sim = kapka.Simulation(scene)
    sim._start_with(np.linalg.norm(sim.x[:, :2] - 0.05, axis=1) < radius)
    rng = np.random.default_rng(3)
    sim.x[:, :2] += rng.normal(0, 0.1 * diameter, (sim.particle_count, 2)).astype(np.float32)
    sim.find_neighbours()
    n = sim.particle_count
    rho = np.full(n, sim.material.rest_density, np.float32)
    work, a = np.empty((n, 3)), np.empty((n, 3))
    morris2000.accelerations(sim.x, rho, sim.nbr, sim.count, sim.material, sim.tension, work, a)
    outward = sim.x - sim.x.mean(axis=0)
    outward /= np.linalg.norm(outward, axis=1)[:, None]
    inward = -(sim.material.mass * a * outward).sum()
    assert inward / (2 * math.pi * sigma) == pytest.approx(1.0, abs=0.1)
