"""IISPH (Ihmsen et al. 2014): the pressure system's diagonal, its solve, its pressures."""

import numpy as np
import pytest
from helpers import compressed_blob

import kapka
from kapka.sph.solvers.iisph import pressure_over_density_squared
from kapka.sph.solvers.pressure_terms import apply_kappa, velocity_divergence


def test_diagonal_of_the_pressure_system_is_minus_dt2_rho0_over_rho2_alpha():
    """(A p)_i for a pressure at particle i alone equals a_ii p_i with the diagonal the
    solver divides by, a_ii = -dt^2 rho0 / (rho_i^2 alpha_i)."""
    sim = kapka.Simulation(compressed_blob(3, "iisph"))
    sim.find_neighbours()
    n, dt, rho0 = sim.particle_count, 1e-3, sim.material.rest_density
    sim.solver.prepare()
    rho_ratio, alpha, args = sim.solver.rho_ratio, sim.solver.alpha, sim.solver.pair_terms
    for i in (0, n // 2, n - 1):
        p = np.zeros(n, np.float32)
        p[i] = 1000.0
        kappa = np.empty(n, np.float32)
        pressure_over_density_squared(p, rho_ratio, rho0, kappa)
        acceleration = np.zeros((n, 3), np.float32)
        apply_kappa(acceleration, *args, kappa, 1.0)
        divergence = np.empty(n, np.float32)
        velocity_divergence(acceleration, *args, divergence)
        a_ii = -(dt**2) * rho0 / ((rho_ratio[i] * rho0) ** 2 * alpha[i])
        np.testing.assert_allclose(dt**2 * divergence[i], a_ii * p[i], rtol=1e-4)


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


def layer_errors(radius: float, max_error: float, walls: str = "koschier2017") -> np.ndarray:
    """2D column 0.4 m deep at rest under IISPH: the time-averaged pressure of the particles
    two spacings or more from the side walls, in layers one spacing tall from the fourth
    layer above the floor up to two layers below the surface, minus rho0 g (H - y), over
    rho0 g H. (Akinci's wall term pushes the layers next to a wall with their own pressure
    alone: the floor layer reads 1.7 times its pressure, a boundary matter, not IISPH's.)"""
    overrides = {
        "simulation.solver": "iisph",
        "fluid.particle_radius": radius,
        "iisph.max_error": max_error,
        "walls.method": walls,
    }
    scene = kapka.load_scene("hydrostatic", overrides)
    rho0, g, fill, s = scene.fluid.rest_density, scene.gravity, 0.4, scene.spacing
    samples = []
    kapka.simulate(
        scene,
        on_frame=lambda f, _: (
            samples.append((f.position, f.pressure))
            if f.time >= scene.simulation.duration - 1.0
            else None
        ),
    )
    x = np.concatenate([a for a, _ in samples])
    p = np.concatenate([b for _, b in samples]).astype(np.float64)
    width = scene.blocks[0].max[0]
    interior = (x[:, 0] > 2 * s) & (x[:, 0] < width - 2 * s)
    y = x[:, 1]
    errors = []
    for lower in np.arange(3 * s, fill - 2 * s, s):
        inside = interior & (y >= lower) & (y < lower + s)
        exact = rho0 * g * (fill - y[inside].mean())
        errors.append(abs(p[inside].mean() - exact) / (rho0 * g * fill))
    return np.array(errors)


def test_column_at_rest_has_the_hydrostatic_pressure():
    """At the default tolerance (0.1%) and 40 layers: every layer within 5% of rho0 g H."""
    errors = layer_errors(0.005, 1e-3)
    assert errors.max() < 0.05, f"{100 * errors.max():.2f}%"


@pytest.mark.slow
@pytest.mark.parametrize("walls", ["akinci2012", "koschier2017"])
def test_hydrostatic_pressure_converges_with_resolution(walls):
    """20 and 40 layers at 0.01% tolerance: the mean layer error shrinks and every layer is
    within 5% (measured: boundary particles 1.19% -> 0.67% mean, 2.8% -> 4.2% largest; the
    density map 1.18% -> 0.73%, 2.4% -> 3.8%). The largest error does not shrink: at 40
    layers one layer, the sixth from the floor, reads 4% off (not understood yet). At 0.1% the
    pressure of 80 layers is not converged (see the manual), so the resolution study runs at
    the tighter tolerance."""
    coarse = layer_errors(0.01, 1e-4, walls)
    fine = layer_errors(0.005, 1e-4, walls)
    assert fine.mean() < coarse.mean()
    assert fine.max() < 0.05 and coarse.max() < 0.05
