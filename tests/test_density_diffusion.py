"""WCSPH's density diffusion (kapka.sph.density_diffusion, ``wcsph.density_diffusion``): the
term of Molteni & Colagrossi 2009 with the hydrostatic correction of Fourtakas et al. 2019."""

import numpy as np
import pytest

import kapka
from kapka.sph.density_diffusion import coefficient, density_rates
from kapka.validate import PRESSURE_TOLERANCE, resting_column

DIFFUSION = {"wcsph.density_diffusion": 0.1}


def _rates(sim, rho):
    """d rho / dt of the continuity equation with diffusion for densities ``rho``, at rest."""
    c = sim.solver.sound_speed
    delta = DIFFUSION["wcsph.density_diffusion"]
    rate = np.zeros(sim.particle_count)
    rho = rho.astype(np.float32)
    args = (sim.nbr, sim.count, sim.material, coefficient(delta, sim.h, c), 1.0 / c**2, rate)
    density_rates(sim.x, np.zeros_like(sim.v), rho, *args)
    return rate, rho


@pytest.fixture(scope="module")
def shaken_column():
    """The resting 2D column of ``hydrostatic`` (r = 1 cm), its particles displaced at random
    by up to a fifth of a spacing, so that no lattice symmetry cancels a sum."""
    scene = kapka.load_scene("hydrostatic", {"fluid.particle_radius": 0.01, **DIFFUSION})
    sim = kapka.Simulation(scene)
    shift = np.random.default_rng(7).uniform(-0.2, 0.2, (sim.particle_count, 2)) * scene.spacing
    sim.x[:, :2] += shift.astype(np.float32)
    sim.compute_initial_density()  # neighbour lists of the displaced particles
    return sim


def test_the_diffusion_leaves_a_hydrostatic_density_alone(shaken_column):
    """rho = rho0 (1 + rho0 g (H - y) / k), the linear EOS's resting column: the diffusion's
    pair term vanishes for every pair (rho_j - rho_i = rho^H_ji), whatever the arrangement;
    at rest the continuity's term does too. Tolerance: 1e-3 of the largest rate the
    correction removes, the rounding of float32 densities (their step near 1000 kg/m^3,
    6e-5, is 1e-4 of the hydrostatic difference between neighbours, 0.5 kg/m^3)."""
    sim = shaken_column
    fluid, g = sim.scene.fluid, sim.scene.gravity
    y = sim.x[:, 1].astype(np.float64)
    rho = fluid.rest_density * (1.0 + fluid.rest_density * g * (0.4 - y) / fluid.stiffness)
    rate, _ = _rates(sim, rho)
    uncorrected, _ = _rates(sim, np.full(sim.particle_count, fluid.rest_density))
    scale = np.abs(rate - uncorrected).max()  # what the correction removes
    assert scale > 0.0
    assert np.abs(rate).max() < 1e-3 * scale


def test_the_diffusion_conserves_mass_and_smooths_an_odd_even_mode(shaken_column):
    """The pair term is antisymmetric: sum_i V_i d rho_i / dt = 0 (to 1e-9 of sum |V_i d rho_i
    / dt|) for any densities; and densities alternating from one layer to the next, the
    staircase that summation density leaves, relax towards each other (every particle's rate
    has the sign that undoes its layer's offset)."""
    sim = shaken_column
    mass, rho0 = sim.material.mass, sim.scene.fluid.rest_density
    noisy = rho0 * (1.0 + 0.01 * np.random.default_rng(3).standard_normal(sim.particle_count))
    rate, rho = _rates(sim, noisy)
    volume_rate = mass / rho.astype(np.float64) * rate
    assert abs(volume_rate.sum()) < 1e-9 * np.abs(volume_rate).sum()
    layer = np.round(sim.x[:, 1] / sim.scene.spacing - 0.5).astype(int)
    sign = np.where(layer % 2 == 0, 1.0, -1.0)
    interior = (layer >= 2) & (layer <= 17)  # away from the floor and the free surface
    rate, _ = _rates(sim, rho0 * (1.0 + 1e-3 * sign))
    assert (rate[interior] * sign[interior] < 0.0).all()


@pytest.mark.slow
def test_a_resting_2d_column_with_density_diffusion_has_no_staircase():
    """The 2D column of the validation case at r = 5 mm (40 layers), time-averaged over its
    last second: with summation density its layers alternate by about 3% of rho0 g H (manual
    section 8); with the diffusion every layer below the top two is within the case's 2% and
    no layer departs from the mean of its two neighbours by more than 0.3% of rho0 g H."""
    run = resting_column(2, "wcsph", 0.005, DIFFUSION)
    deviation = run.deviation
    assert not run.failure and run.worst < PRESSURE_TOLERANCE
    staircase = np.abs(deviation[1:-1] - 0.5 * (deviation[:-2] + deviation[2:]))
    assert staircase.max() < 0.003, f"layer {staircase.argmax() + 1}: {100 * staircase.max():.2f}%"


def test_particles_from_an_inlet_start_at_the_rest_density():
    """The spout of ``pour`` under WCSPH with diffusion, 0.05 s: each particle the inlet lets
    in (the continuity's carried densities grow with zeros; the floor raises them) starts at
    rho0, so every density stays within 5% of it and the run completes."""
    overrides = {"simulation.solver": "wcsph", "simulation.duration": 0.05, **DIFFUSION}
    sim = kapka.Simulation(kapka.load_scene("pour", overrides))
    stats = sim.run()
    assert stats.status == "completed" and stats.particles_in > 0
    assert np.abs(sim.rho / sim.scene.fluid.rest_density - 1.0).max() < 0.05


def test_a_spreading_jet_keeps_its_density_and_the_walls_push_it_off():
    """The 2D dam break at a/25 without fluid viscosity for 0.4 s, its jet up the far wall: under
    the diffusion no density falls below rho0 (the continuity's floor), and the walls' contact
    (kapka.sph.boundary.koschier2017) stops fewer particles than under summation density, the
    wall's pressure pushing the jet off. Without the floor the jet's density fell to 600 kg/m^3
    and the contact stopped 1.7 times as many as under summation (a/50, 0.6 s)."""
    base = {"fluid.particle_radius": 0.05715 / 50, "fluid.viscosity": 0.0}
    contacts = {}
    for name, extra in (("summation", {}), ("diffusion", DIFFUSION)):
        scene = kapka.load_scene("dam_break_2d", {**base, **extra, "simulation.duration": 0.4})
        sim = kapka.Simulation(scene)
        assert sim.run().status == "completed"
        contacts[name] = sim.stats.wall_contacts
    assert sim.rho.min() >= scene.fluid.rest_density * (1.0 - 1e-6)
    assert contacts["diffusion"] < contacts["summation"], contacts
