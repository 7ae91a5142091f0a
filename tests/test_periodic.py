"""Periodic axes (kapka.sph.periodic): the neighbour search across the seam, a fluid at rest
that has no seam, particles that come back through the opposite face, and Poiseuille flow."""

import numpy as np
import pytest

import kapka
from kapka.scene import SceneError
from kapka.sph.grid import CELLS_PER_SUPPORT, GridGeometry, NeighbourSearch
from kapka.sph.periodic import wrap_positions
from kapka.validate import poiseuille_velocity


def brute_force_pairs(x, period, h):
    """Every pair (i, j) closer than h across the nearest image."""
    d = x[:, None, :].astype(np.float64) - x[None, :, :]
    safe = np.where(period > 0, period, 1.0)
    d -= np.where(period > 0, period * np.rint(d / safe), 0.0)
    return {tuple(p) for p in np.argwhere((d**2).sum(axis=2) < h * h)}


@pytest.mark.parametrize("dimension", [2, 3])
@pytest.mark.parametrize("length", [1.0, 1.07])  # a whole number of cells, and not
def test_periodic_search_finds_the_neighbours_across_the_seam(dimension, length):
    rng = np.random.default_rng(3)
    h = 0.2
    upper = np.array([length, 0.8, 0.9])[:dimension]
    x = np.zeros((400, 3), np.float32)
    x[:, :dimension] = rng.uniform(0, upper, (400, dimension))
    period = np.zeros(3)
    period[0] = length  # periodic along x only: y and z are bounded
    geometry = GridGeometry.covering(np.zeros(dimension), upper, h / CELLS_PER_SUPPORT, dimension)
    search = NeighbourSearch(geometry, h, period=period)
    inside, order, start = search.sort(x)
    xs = np.ascontiguousarray(x[order])
    nbr, count = search.neighbours(xs, xs, start)
    found = {(i, int(j)) for i in range(len(xs)) for j in nbr[i, : count[i]]}
    expected = brute_force_pairs(xs, period, h)
    assert len(found) == int(count.sum())  # no neighbour listed twice
    assert found == expected
    assert any(abs(xs[i, 0] - xs[j, 0]) > h for i, j in expected)  # some pairs span the seam


def test_wrapped_positions_land_inside_the_period():
    x = np.array([[-0.25, 0.5, 0.0], [1.0, 0.2, 0.0], [2.75, 0.1, 0.0], [0.5, 0.5, 0.0]])
    x = x.astype(np.float32)
    wrap_positions(x, np.zeros(3), np.array([1.0, 0.0, 0.0]))
    np.testing.assert_allclose(x[:, 0], [0.75, 0.0, 0.75, 0.5])
    np.testing.assert_allclose(x[:, 1], [0.5, 0.2, 0.1, 0.5])  # a bounded axis untouched


def channel(solver, **overrides):
    return kapka.load_scene("poiseuille_2d", {"simulation.solver": solver, **overrides})


@pytest.mark.parametrize("solver", ["wcsph", "dfsph"])
def test_a_fluid_filling_a_periodic_channel_has_no_seam(solver):
    """Without the driving force a lattice filling the channel is at rest density everywhere,
    the particles at the seam as much as in the middle, and stays put."""
    sim = kapka.Simulation(channel(solver, gravity=[0.0, 0.0], **{"fluid.particle_radius": 5e-5}))
    sim.compute_initial_density()
    rho0 = sim.material.rest_density
    assert np.abs(sim.rho / rho0 - 1).max() < 1e-3
    x0 = sim.frame().position.copy()
    for _ in range(50):
        sim.step()
    assert sim.particle_count == sim.initial_count
    assert np.abs(sim.frame().position - x0).max() < 1e-3 * sim.diameter


def test_particles_leave_through_one_face_and_come_back_through_the_other():
    free_slip = {"blocks.0.velocity": [0.05, 0.0], "walls.viscosity": 0.0}
    sim = kapka.Simulation(channel("wcsph", gravity=[0.0, 0.0], **free_slip))
    length = sim.period[0]
    before = sim.v.astype(np.float64).sum(axis=0)
    travelled = 0.0
    while travelled < 1.5 * length:
        travelled += 0.05 * sim.step()
    x = sim.x[:, 0]
    assert sim.particle_count == sim.initial_count
    assert (x >= 0).all() and (x < length).all()
    after = sim.v.astype(np.float64).sum(axis=0)  # the seam takes no momentum along x
    np.testing.assert_allclose(after, before, rtol=1e-4, atol=1e-6 * np.abs(before).max())


def test_poiseuille_profile_matches_the_analytic_series():
    """Morris et al. 1997: from rest to the steady parabola, at 10 layers across; within 2% of
    u_max at every output frame (the validation report runs every solver at 10, 20 and 40)."""
    scene = channel("wcsph", **{"fluid.particle_radius": 5e-5})
    width, nu, force = 1e-3, scene.fluid.viscosity, scene.gravity_vector[0]
    u_max = force * width**2 / (8 * nu)
    errors = []

    def on_frame(frame, sim):
        exact = poiseuille_velocity(frame.position[:, 1], frame.time, width, nu, force)
        errors.append(np.abs(frame.velocity[:, 0] - exact).max() / u_max)

    stats = kapka.simulate(scene, on_frame=on_frame)
    assert stats.particles_lost == 0
    assert max(errors) < 0.02


def test_periodic_axis_errors_name_the_field():
    with pytest.raises(SceneError, match="container.periodic: a 2D scene has no z axis"):
        channel("wcsph", **{"container.periodic": ["z"]})
    with pytest.raises(SceneError, match="less than the .* a periodic axis needs"):
        channel("wcsph", **{"container.max": [2e-4, 1e-3], "blocks.0.max": [2e-4, 1e-3]})
    with pytest.raises(SceneError, match="periodic axes need walls.method = koschier2017"):
        channel("wcsph", **{"walls.method": "akinci2012"})
    with pytest.raises(SceneError, match="is not one of x, y, z"):
        channel("wcsph", **{"container.periodic": ["w"]})
