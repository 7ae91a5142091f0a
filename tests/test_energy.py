"""The energy budget: its terms are the potentials of the forces, a closed tank under WCSPH
loses energy with the artificial viscosity and the run stops when it gains."""

import numpy as np
import pytest
from helpers import assert_one_line_error, kapka_cli

import kapka
from kapka.sph.material import Material
from kapka.sph.solvers.wcsph import eos_energy, pressure_from_density
from kapka.sph.surface_tension import SURFACE_TENSIONS, akinci2013

# Martin & Moyce's dam break at a/25, no viscosity anywhere: the case that doubled its energy
INVISCID = [
    "fluid.viscosity=0",
    "walls.viscosity=0",
    "fluid.particle_radius=0.001143",
    "simulation.duration=0.6",
    "simulation.output_rate=50",
]


def _material(exponent):
    return Material(
        mass=1.0, rest_density=1000.0, stiffness=2e5, exponent=exponent, viscosity=0.0,
        artificial_viscosity=0.0, wall_viscosity=0.0,
        gravity_x=0.0, gravity_y=0.0, gravity_z=0.0, h=0.1, sigma=1.0, dimension=3,
    )  # fmt: skip


@pytest.mark.parametrize("exponent", [1.0, 7.0])
def test_eos_energy_is_the_integral_of_p_over_rho_squared(exponent):
    mat = _material(exponent)
    for rho in (990.0, 1000.0, 1003.0, 1050.0):
        grid = np.linspace(1000.0, max(rho, 1000.0), 20001)
        p = np.array([pressure_from_density(r, mat) for r in grid])
        expected = np.trapezoid(p / grid**2, grid)  # J/kg; zero below rho0 (clamped p)
        assert eos_energy(np.array([rho]), mat) == pytest.approx(expected, rel=1e-6, abs=1e-12)


def _cohesion_alone(model, x, rho, nbr, count, mat, strength, a):
    """The model's pair force without Akinci's curvature term (which no potential gives)."""
    if model == "akinci2013":
        flat = np.zeros((x.shape[0], 3))
        akinci2013.pair_forces(x, rho, nbr, count, mat, strength, flat, a)
    else:
        SURFACE_TENSIONS[model].accelerations(x, rho, nbr, count, mat, strength, None, a)


@pytest.mark.parametrize("model", [name for name, m in SURFACE_TENSIONS.items() if m.PAIRWISE])
def test_cohesion_force_is_minus_the_gradient_of_its_potential(model):
    overrides = {"fluid.viscosity": 0.0, "fluid.surface_tension_model": model, "gravity": 0.0}
    scene = kapka.load_scene("droplet", overrides)
    sim = kapka.Simulation(scene)
    rng = np.random.default_rng(1)
    sim.x += rng.normal(0, 0.1 * sim.diameter, sim.x.shape).astype(np.float32)
    sim.find_neighbours()
    mat, strength = sim.material, sim.tension
    assert strength > 0
    x = sim.x.astype(np.float64)
    rho = np.full(sim.particle_count, mat.rest_density, np.float32)

    def energy(points):
        return sim.tension_model.energy(points, rho, sim.nbr, sim.count, mat, strength, None)

    a = np.zeros((sim.particle_count, 3))
    _cohesion_alone(model, sim.x, rho, sim.nbr, sim.count, mat, strength, a)
    step = 1e-4 * sim.diameter
    for i in rng.choice(sim.particle_count, 5, replace=False):
        for axis in range(3):
            plus, minus = x.copy(), x.copy()
            plus[i, axis] += step
            minus[i, axis] -= step
            gradient = (energy(plus) - energy(minus)) / (2 * step)
            force = mat.mass * a[i, axis]
            assert force == pytest.approx(-gradient, rel=2e-3, abs=1e-6 * float(np.abs(a).max()))


def test_inviscid_wcsph_dam_break_loses_energy_with_the_artificial_viscosity():
    scene = kapka.load_scene("dam_break_2d", INVISCID)
    sim = kapka.Simulation(scene)
    energies = []
    sim.run(on_frame=lambda frame, s: energies.append(s.energy()))
    assert sim.stats.status == "completed" and sim.stats.particles_lost == 0
    assert max(energies) <= energies[0] * 1.01  # a closed tank only loses energy
    assert energies[-1] < 0.9 * energies[0]


def test_a_run_that_gains_energy_stops_with_one_line(tmp_path):
    run = kapka_cli(
        "simulate", "dam_break_2d", "-o", "gain.nk", "--quiet",
        *(arg for item in INVISCID for arg in ("--set", item)),
        "--set", "wcsph.artificial_viscosity=0",
        cwd=tmp_path,
    )  # fmt: skip
    assert run.returncode == 3
    assert_one_line_error(run, "energy rose", "wcsph.artificial_viscosity")
    with kapka.Recording.open(tmp_path / "gain.nk") as rec:
        assert rec.status == "failed" and rec.frame_count > 5


def test_inviscid_dfsph_dam_break_survives_its_start():
    # the first steps shrink and grow back; with the warm start's kappa carried unscaled into
    # the longer steps this threw particles at 80 m/s by step 9 (kapka.sph.solvers.dfsph)
    scene = kapka.load_scene(
        "dam_break_2d",
        {"fluid.viscosity": 0.0, "walls.viscosity": 0.0, "simulation.solver": "dfsph"},
    )
    sim = kapka.Simulation(scene)
    sim.compute_initial_density()
    for _ in range(20):
        sim.step()
    assert np.sqrt((sim.v**2).sum(axis=1)).max() < 1.0
