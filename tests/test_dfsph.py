"""The DFSPH kernels (Bender & Koschier 2017) and the pair sums it shares with IISPH."""

import numpy as np
import pytest
from helpers import compressed_blob

import kapka
from kapka.sph.solvers.pressure_terms import apply_kappa, velocity_divergence


def prepared(dimension=3):
    sim = kapka.Simulation(compressed_blob(dimension, "dfsph"))
    sim.find_neighbours()
    sim.solver.prepare()
    return sim, sim.solver.pair_terms


@pytest.mark.parametrize("dimension", [2, 3])
def test_divergence_of_a_uniform_expansion_is_d_times_its_rate(dimension):
    """v = c x: D(rho/rho0)/Dt = -rho/rho0 div v = -d c rho/rho0 inside the fluid."""
    sim, args = prepared(dimension)
    c = 0.5
    v = (c * sim.x).astype(np.float32)
    out = np.empty(sim.particle_count, np.float32)
    velocity_divergence(v, *args, out)
    blob = sim.x[:, :dimension]  # the block spans [0.3, 0.5] along every axis
    inside = ((blob > 0.3 + sim.h) & (blob < 0.5 - sim.h)).all(axis=1)  # full neighbourhoods
    assert inside.sum() > 10
    expected = -dimension * c * sim.solver.rho_ratio[inside]
    np.testing.assert_allclose(out[inside], expected, rtol=0.03)


def test_pressure_correction_conserves_momentum():
    sim, args = prepared()
    kappa = np.random.default_rng(1).uniform(0, 10, sim.particle_count).astype(np.float32)
    v = np.zeros((sim.particle_count, 3), np.float32)
    apply_kappa(v, *args, kappa, 1e-3)
    assert np.abs(v).max() > 0
    total = np.abs(v.astype(np.float64).sum(axis=0)).max()
    assert total < 1e-5 * np.abs(v).sum(axis=0).max()


def test_alpha_is_the_response_of_a_particles_density_to_its_own_kappa():
    """kappa at particle i alone changes i's predicted density by -dt^2 kappa_i / alpha_i
    (Bender & Koschier 2017, Eq. 12): what the Jacobi update divides by."""
    sim, args = prepared()
    n, dt = sim.particle_count, 1e-3
    for i in (0, n // 3, n - 1):
        kappa = np.zeros(n, np.float32)
        kappa[i] = 50.0
        v = np.zeros((n, 3), np.float32)
        apply_kappa(v, *args, kappa, dt)
        out = np.empty(n, np.float32)
        velocity_divergence(v, *args, out)
        np.testing.assert_allclose(dt * out[i], -(dt**2) * 50.0 / sim.solver.alpha[i], rtol=1e-4)


def test_density_and_divergence_solvers_reach_their_tolerances():
    sim, _ = prepared()
    settings = sim.scene.solver_settings("dfsph")
    dt = 1e-3
    sim.v[:] = 0.0
    sim.v[:, :3] -= (0.5 * (sim.x - sim.x.mean(axis=0))).astype(np.float32)  # converging
    iterations = sim.solver.solve_divergence(sim.v, dt)
    assert sim.solver.divergence_error <= settings.max_divergence_error
    assert iterations < settings.max_iterations
    iterations = sim.solver.solve_density(sim.v, dt)
    assert sim.solver.density_error <= settings.max_error
    assert 2 <= iterations < settings.max_iterations
    assert (sim.solver.kappa_density >= 0).all()
