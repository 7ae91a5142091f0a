"""The DFSPH kernels (Bender & Koschier 2017) and the pair sums it shares with IISPH."""

import numpy as np
import pytest
from helpers import compressed_blob, layer_errors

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


def own_kappa_response(sim, i, kappa_i=50.0, dt=1e-3):
    """(the change of i's predicted density from a kappa at i alone, -dt^2 kappa_i / alpha_i)."""
    n, args = sim.particle_count, sim.solver.pair_terms
    kappa = np.zeros(n, np.float32)
    kappa[i] = kappa_i
    v = np.zeros((n, 3), np.float32)
    apply_kappa(v, *args, kappa, dt)
    out = np.empty(n, np.float32)
    velocity_divergence(v, *args, out)
    return dt * out[i], -(dt**2) * kappa_i / sim.solver.alpha[i]


def test_alpha_is_the_response_of_a_particles_density_to_its_own_kappa():
    """kappa at particle i alone changes i's predicted density by -dt^2 kappa_i / alpha_i
    (Bender & Koschier 2017, Eq. 12): what the Jacobi update divides by."""
    sim, _ = prepared()
    n = sim.particle_count
    for i in (0, n // 3, n - 1):
        np.testing.assert_allclose(*own_kappa_response(sim, i), rtol=1e-4)


def test_alpha_is_the_response_to_its_own_kappa_next_to_a_wall():
    """At the floor and in a corner of the resting 2D column of ``kapka validate``, where the
    wall's gradient enters alpha, alpha is still what a kappa at i alone does to i's
    predicted density."""
    scene = kapka.load_scene(
        "hydrostatic", {"simulation.solver": "dfsph", "fluid.particle_radius": 0.01}
    )
    sim = kapka.Simulation(scene)
    sim.compute_initial_density()
    sim.solver.prepare()
    near = np.flatnonzero(sim.boundary.count[: sim.particle_count] > 0)
    corner = near[np.argmin(sim.x[near, 0] + sim.x[near, 1])]
    floor = near[np.argmin(np.abs(sim.x[near, 0] - 0.1) + sim.x[near, 1])]
    for i in (corner, floor):
        np.testing.assert_allclose(*own_kappa_response(sim, i), rtol=1e-3)


def test_a_column_released_from_its_hydrostatic_pressure_is_not_kicked_at_the_walls():
    """Martin & Moyce's column without viscosity at a/100, started from rho0 g (H - y). In the
    first step nothing moves faster than the released column's initial acceleration on its
    free face at the lowest particle, the potential flow's (Penney & Thornhill 1952), times dt
    (3.52 g dt at y = a/200; measured 3.11 g dt, the fastest particle there), and nothing
    moves into the floor or the back wall faster than g dt (measured 0.93 and 0.17 g dt). With
    the walls pushing a particle with its own kappa alone (SPlisHSPlasH's walls), half the
    push of the fluid on the other side, the layers on the floor and the back wall were pushed
    into them (6.8 g dt), the corner particle reached 0.2 m/s by the second step, and the run
    failed its energy check at step 18."""
    a = 0.05715
    scene = kapka.load_scene(
        "dam_break_2d",
        {
            "simulation.solver": "dfsph",
            "fluid.viscosity": 0.0,
            "walls.viscosity": 0.0,
            "fluid.particle_radius": a / 200,
        },
    )
    sim = kapka.Simulation(scene)
    sim.compute_initial_density()
    # it starts from the column's pressure, capped by the distance a to its free face
    assert sim.p.max() > 0.9 * 1000 * 9.81 * a
    dt = sim.step()
    # the potential flow's acceleration on the free face of a column H tall and L wide at the
    # height y of the lowest particle: (4 g / pi) sum_n tanh(k_n L) cos(k_n y) / (2n + 1),
    # k_n = (2n + 1) pi / 2H, whose sum at L -> infinity is (2 g / pi) ln cot(pi y / 4H)
    g, y, height, width = 9.81, sim.diameter / 2, 2 * a, a
    n = np.arange(50)
    k = (2 * n + 1) * np.pi / (2 * height)
    face = 2 * g / np.pi * np.log(1 / np.tan(np.pi * y / (4 * height)))
    face -= 4 * g / np.pi * np.sum((1 - np.tanh(k * width)) * np.cos(k * y) / (2 * n + 1))
    assert np.linalg.norm(sim.v, axis=1).max() < face * dt
    at_floor, at_back = sim.x[:, 1] < 2 * sim.diameter, sim.x[:, 0] < 2 * sim.diameter
    assert -sim.v[at_floor, 1].min() < g * dt
    assert -sim.v[at_back, 0].min() < g * dt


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


def test_column_at_rest_has_the_hydrostatic_pressure():
    """At the default tolerance (0.01%) and 40 layers: every layer within 7% of rho0 g H,
    the floor's included. With the walls pushing with the particle's own kappa the floor layer
    read 71% high; mirrored but with the whole last kappa as the warm start, the column
    bounced and read 20% high (kapka.sph.solvers.dfsph). The largest error of one run is
    chaotic: sixteen runs with the viscosity changed by 0 to 15 parts in a million gave
    2.11-6.18%, median 2.9% (2.02-5.20%, median 3.4%, after the accelerations went to
    float32; 2026-12-25)."""
    errors = layer_errors("dfsph", 0.005, 1e-4)
    assert errors.max() < 0.07, f"{100 * errors.max():.2f}%"
