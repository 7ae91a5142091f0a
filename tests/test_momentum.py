"""Pressure (and viscous, cohesive) forces between fluid particles conserve linear momentum,
for every registered solver."""

import numpy as np
import pytest
from helpers import compressed_blob

import kapka
from kapka.sph.forces import ROW, accelerations, pair_rows
from kapka.sph.solvers import SOLVERS
from kapka.sph.solvers.wcsph import density_and_pressure
from kapka.sph.surface_tension import SURFACE_TENSIONS


@pytest.mark.parametrize("model", [name for name, m in SURFACE_TENSIONS.items() if m.PAIRWISE])
@pytest.mark.parametrize("dimension", [2, 3])
def test_pair_forces_sum_to_zero(dimension, model):
    scene = compressed_blob(dimension)
    scene.fluid.surface_tension_model = model
    sim = kapka.Simulation(scene)
    rng = np.random.default_rng(0)
    sim.x += rng.normal(0, 0.002, sim.x.shape).astype(np.float32) * (np.arange(3) < dimension)
    sim.v += rng.normal(0, 0.1, sim.v.shape).astype(np.float32) * (np.arange(3) < dimension)
    sim.find_neighbours()
    assert sim.boundary.count.sum() == 0  # far from every wall
    mat = sim.material
    no_wall = np.zeros(sim.particle_count)
    far = sim.boundary.count  # all zero
    density_and_pressure(sim.x, sim.nbr, sim.count, no_wall, far, mat, sim.rho, sim.p)
    assert (sim.p > 0).mean() > 0.5
    wall = np.zeros((sim.particle_count, 3))
    tension, work = np.empty((sim.particle_count, 3)), np.empty((sim.particle_count, 3))
    st = (sim.nbr, sim.count, mat, sim.tension, work, tension)
    sim.tension_model.accelerations(sim.x, sim.rho, *st)
    assert sim.tension > 0 and np.abs(tension).max() > 0
    rows = np.empty((sim.particle_count, ROW), np.float32)
    pair_rows(sim.x, sim.v, sim.rho, sim.p, True, rows)
    accelerations(rows, sim.nbr, sim.count, mat, wall, far, tension, sim.a)
    total = np.abs(sim.a.astype(np.float64).sum(axis=0))
    scale = np.abs(sim.a.astype(np.float64)).sum(axis=0).max()
    assert scale > 0
    # float32 round-off of 15-35 pair terms per particle; one asymmetric pair term would
    # leave an error of order 1e-2
    assert total.max() / scale < 1e-4


@pytest.mark.parametrize("solver", list(SOLVERS))
def test_momentum_constant_over_a_run(solver):
    sim = kapka.Simulation(compressed_blob(3, solver))
    before = sim.v.astype(np.float64).sum(axis=0) * sim.material.mass
    pushed = []
    sim.run(on_step=lambda s: pushed.append(np.abs(s.p).max()))
    after = sim.v.astype(np.float64).sum(axis=0) * sim.material.mass
    assert sim.steps > 3 and sim.stats.particles_lost == 0
    assert max(pushed) > 0  # the pressure solver did push
    typical = sim.material.mass * sim.particle_count * 0.3
    assert np.abs(after - before).max() / typical < 1e-4
