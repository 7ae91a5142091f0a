"""Surface tension in N/m (kapka.sph.surface_tension): each model's strength makes the energy
per area of a free surface sigma, measured on periodic slabs of fluid."""

import numpy as np
import pytest

import kapka
from kapka.sph.surface_tension import SURFACE_TENSIONS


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
    assert thin < 0 and thick < thin  # bound, more so the thicker the slab
    assert (2 * thin - thick) / (2 * area) == pytest.approx(0.5, rel=1e-4)
