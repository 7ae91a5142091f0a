"""IISPH (Ihmsen et al. 2014): the pressure system's diagonal, its solve, its pressures."""

import numpy as np
import pytest
from helpers import compressed_blob, layer_errors, square_column

import kapka
from kapka.sph.solvers.iisph import pressure_over_density_squared
from kapka.sph.solvers.pressure_terms import apply_kappa, velocity_divergence


def pressure_acceleration(sim, p: np.ndarray) -> np.ndarray:
    """IISPH's pressure acceleration a^p of the pressure p (the walls' push included)."""
    n, rho0 = sim.particle_count, sim.material.rest_density
    kappa = np.empty(n, np.float32)
    pressure_over_density_squared(p.astype(np.float32), sim.solver.rho_ratio, rho0, kappa)
    acceleration = np.zeros((n, 3), np.float32)
    apply_kappa(acceleration, *sim.solver.pair_terms, kappa, 1.0)
    return acceleration


def pressure_system(sim, p: np.ndarray, dt: float = 1e-3) -> np.ndarray:
    """(A p)_i = dt^2 times the velocity divergence of IISPH's pressure acceleration."""
    divergence = np.empty(sim.particle_count, np.float32)
    velocity_divergence(pressure_acceleration(sim, p), *sim.solver.pair_terms, divergence)
    return dt**2 * divergence.astype(np.float64)


def test_diagonal_of_the_pressure_system_is_minus_dt2_rho0_over_rho2_alpha():
    """(A p)_i for a pressure at particle i alone equals a_ii p_i with the diagonal the
    solver divides by, a_ii = -dt^2 rho0 / (rho_i^2 alpha_i)."""
    sim = kapka.Simulation(compressed_blob(3, "iisph"))
    sim.find_neighbours()
    n, dt, rho0 = sim.particle_count, 1e-3, sim.material.rest_density
    sim.solver.prepare()
    rho_ratio, alpha = sim.solver.rho_ratio, sim.solver.alpha
    for i in (0, n // 2, n - 1):
        p = np.zeros(n, np.float32)
        p[i] = 1000.0
        a_ii = -(dt**2) * rho0 / ((rho_ratio[i] * rho0) ** 2 * alpha[i])
        np.testing.assert_allclose(pressure_system(sim, p, dt)[i], a_ii * p[i], rtol=1e-4)


def test_pressure_solve_reaches_its_tolerance_on_a_compressed_block():
    sim = kapka.Simulation(compressed_blob(3, "iisph"))
    sim.compute_initial_density()
    sim.step()
    sim.step()
    tolerance = sim.scene.solver_settings("iisph").max_error
    assert sim.density_error <= tolerance
    assert (
        2
        <= sim.solver.diagnostics["iterations"]
        < sim.scene.solver_settings("iisph").max_iterations
    )
    assert sim.p.max() > 0 and sim.p.min() >= 0


def resting_column(walls: str = "koschier2017"):
    """The resting 2D column of ``kapka validate`` on its start lattice, gravity on, with the
    wall sums of its first step."""
    overrides = {"simulation.solver": "iisph", "walls.method": walls, "fluid.particle_radius": 0.01}
    sim = kapka.Simulation(kapka.load_scene("hydrostatic", overrides))
    sim.compute_initial_density()
    sim.solver.prepare()
    return sim


def test_the_pressure_system_next_to_walls_is_symmetric():
    """The mirrored walls count twice in the push and in the divergence alike, so that
    p . A q = q . A p for the particles' volume-weighted pressures (kapka.sph.solvers.
    pressure_terms); a mirror in the push alone would break it where walls are near."""
    sim = resting_column()
    rng = np.random.default_rng(1)
    rho2 = (sim.solver.rho_ratio.astype(np.float64) * sim.material.rest_density) ** 2
    a, b = rng.random(sim.particle_count) * rho2, rng.random(sim.particle_count) * rho2
    left, right = (a / rho2) @ pressure_system(sim, b), (b / rho2) @ pressure_system(sim, a)
    np.testing.assert_allclose(left, right, rtol=1e-5)
    assert np.any(sim.boundary.count[: sim.particle_count] > 0)


def test_a_resting_column_is_an_equilibrium_of_the_mirrored_walls():
    """On the start lattice over boundary particles, p = rho0 g (H - y) pushed by IISPH's
    pressure terms and the walls' hydrostatic head gives every layer, the floor's included,
    the interior's upward acceleration. Pushed with its own pressure alone (Akinci et al.
    2012), the floor layer is pulled down at about 20 g instead; over the density map the
    floor reads 4% and the second layer 25% above the interior (the continuous wall reaches
    one layer further than the lattice's)."""
    sim = resting_column("akinci2012")
    rho0, g = sim.material.rest_density, sim.scene.gravity
    y = sim.x[:, 1].astype(np.float64)
    p = rho0 * g * (y.max() + sim.diameter / 2 - y)
    acceleration = pressure_acceleration(sim, p)
    sim.v[:] = 0.0
    sim.solver.accelerations(sim.material, with_pressure=False)  # the head, and gravity
    total = acceleration[:, 1] + sim.a[:, 1] + g
    away = (sim.x[:, 0] > 3 * sim.diameter) & (sim.x[:, 0] < 0.2 - 3 * sim.diameter)
    interior = away & (y > 3 * sim.diameter) & (y < 0.3)
    floor = away & (y < sim.diameter)
    np.testing.assert_allclose(total[floor], np.median(total[interior]), rtol=1e-3)
    np.testing.assert_allclose(np.median(total[interior]), g, rtol=0.02)


def test_column_at_rest_has_the_hydrostatic_pressure():
    """At the paper's tolerance (0.1%, ten times the default) and 40 layers: every layer
    within 6% of rho0 g H, the floor's included (70% there when the walls pushed with the
    particle's own pressure). The largest error of one run is chaotic: eight runs with the
    viscosity changed by 0 to 7 parts in a million gave 2.01-4.77%, median 4.05% (2.44-5.05%,
    median 4.17%, after the accelerations went to float32; 2026-12-25)."""
    errors = layer_errors("iisph", 0.005, 1e-3)
    assert errors.max() < 0.06, f"{100 * errors.max():.2f}%"


@pytest.mark.slow
def test_hydrostatic_pressure_converges_with_resolution_over_boundary_particles():
    """20 and 40 layers over Akinci boundary particles at 0.01% tolerance, the floor layer
    included: the mean layer error shrinks and every layer is within 5% (measured: 1.25% ->
    0.62% mean, 2.3% -> 3.6% largest). At 0.1% the pressure of 80 layers is not converged (see
    the manual), so the resolution study runs at the tighter tolerance."""
    coarse = layer_errors("iisph", 0.01, 1e-4, "akinci2012")
    fine = layer_errors("iisph", 0.005, 1e-4, "akinci2012")
    assert fine.mean() < coarse.mean()
    assert fine.max() < 0.05 and coarse.max() < 0.05


@pytest.mark.slow
def test_hydrostatic_pressure_over_the_density_map_stays_bounded_with_resolution():
    """The same study over the density map does not converge (issue 11): 20 layers read
    0.54% mean, 3.0% largest, run after run; 40 layers are chaotic, ten runs with the
    viscosity raised by 0 to 9e-6 m^2/s (0.09%) giving 0.41-0.76% mean (median 0.51%) and
    2.0-7.3% largest, and 0.38-0.66% (0.53%) and 1.9-5.9% after the accelerations went to
    float32 (2026-12-25), near the floor alternate layers reading off. Asserted: the 20
    layers within 4% and the 40 within 1% mean and 10% largest, so a break of the walls or
    the solve still shows."""
    coarse = layer_errors("iisph", 0.01, 1e-4, "koschier2017")
    fine = layer_errors("iisph", 0.005, 1e-4, "koschier2017")
    assert coarse.max() < 0.04, f"{100 * coarse.max():.2f}%"
    assert fine.mean() < 0.01 and fine.max() < 0.10, f"{100 * fine.max():.2f}%"


def test_the_first_steps_of_a_collapsing_square_column_reach_the_tolerance():
    """The square 2D column of issue 11 at a/100 (100 layers), IISPH at its defaults: every
    solve of its first 15 steps reaches 0.01% (49-580 iterations from step 3 on). With
    SPlisHSPlasH's cap of 100 the solves of steps 4-15 stop at it and the density error grows
    to 0.049%."""
    sim = kapka.Simulation(square_column("iisph"))
    sim.compute_initial_density()
    settings = sim.scene.solver_settings("iisph")
    for _ in range(15):
        sim.step()
        assert sim.density_error <= settings.max_error * (1 + 1e-6)
        assert sim.solver.diagnostics["iterations"] < settings.max_iterations
