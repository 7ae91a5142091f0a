"""Walls as a density map (Koschier & Bender 2017) over the scene's boxes: the kernel's integral
tables, the box integrals against direct quadrature, and particles kept out of the solids."""

import numpy as np
import pytest

import kapka
from kapka.sph.boundary.kernel_integrals import NODES, box_tables, half_space_tables
from kapka.sph.boundary.koschier2017 import box_integral, flat_wall_fit
from kapka.sph.kernels import kernel_constant, kernel_w


@pytest.mark.parametrize("dimension", [2, 3])
def test_kernel_tables_are_a_distribution_function_and_its_slices(dimension):
    F, G = box_tables(dimension)
    corner = (-1,) * dimension
    assert F[corner] == pytest.approx(1.0)  # the whole kernel
    assert F[(0,) * dimension] == 0.0
    # G = dF/du_1 (central differences of the table, step 2 / NODES)
    difference = (F[2:] - F[:-2]) * NODES / 4.0
    np.testing.assert_allclose(difference, G[1:-1], atol=2e-3 * G.max())
    # psi(d) of a half-space is 1 - F(..., d) and T0(0) = -I / 2 (half of -I)
    half = half_space_tables(dimension)
    middle = NODES // 2
    edge = F[(-1,) * (dimension - 1) + (slice(middle, None),)]  # at u = 2 k / NODES
    np.testing.assert_allclose(half[0][::2], 1 - edge, atol=3e-4)
    np.testing.assert_allclose(half[1:3, 0], -0.5, atol=1e-4)
    assert (half[:, -1] == 0).all()  # nothing beyond the support


def direct_box_integral(x, lo, hi, h, dimension, samples=120):
    """int_box W(x - y) dy by the midpoint rule over the box clipped to the support's cube."""
    a = np.maximum(lo[:dimension], x[:dimension] - h)
    b = np.minimum(hi[:dimension], x[:dimension] + h)
    if np.any(b <= a):
        return 0.0
    axes = [a[k] + (np.arange(samples) + 0.5) * (b[k] - a[k]) / samples for k in range(dimension)]
    mesh = np.meshgrid(*axes, indexing="ij")
    r = np.sqrt(sum((m - x[k]) ** 2 for k, m in enumerate(mesh))).ravel()
    sigma = kernel_constant(dimension, h)
    weights = np.prod((b - a) / samples)
    return weights * sum(kernel_w(float(ri), 1.0 / h, sigma) for ri in r if ri < h)


@pytest.mark.parametrize("dimension", [2, 3])
def test_box_integrals_match_direct_quadrature_and_their_gradient(dimension):
    h = 0.04
    lo = np.array([0.1, 0.2, 0.15])
    hi = np.array([0.3, 0.25, 0.4])  # thinner than 2 h along y: both faces reach a point
    F, G = box_tables(dimension)
    shape = F.shape + (1,) * (3 - dimension)
    F, G = F.reshape(shape).astype(np.float32), G.reshape(shape).astype(np.float32)
    rng = np.random.default_rng(1)
    samples = 60 if dimension == 3 else 400
    points = lo - h + rng.random((6, 3)) * (hi - lo + 2 * h)
    if dimension == 2:
        points[:, 2] = 0.0
        lo[2], hi[2] = -np.inf, np.inf
    for x in points:
        value, *grad = box_integral(*x, lo, hi, 1.0 / h, F, G, dimension, True)
        assert value == pytest.approx(
            direct_box_integral(x, lo, hi, h, dimension, samples), abs=2e-3
        )
        for axis in range(dimension):
            step = np.zeros(3)
            step[axis] = 1e-3 * h
            up = box_integral(*(x + step), lo, hi, 1.0 / h, F, G, dimension, False)[0]
            down = box_integral(*(x - step), lo, hi, 1.0 / h, F, G, dimension, False)[0]
            assert grad[axis] == pytest.approx((up - down) / (2e-3 * h), abs=0.02 / h)


def test_the_flat_wall_fit_matches_the_lattice_density_and_its_slope():
    """With h = 2 D the kernel's wall lies 0.23 D behind the surface and Psi is scaled by 1.6;
    the second lattice row, which the fit does not constrain, is then within 0.02% of rho0."""
    for dimension in (2, 3):
        diameter, h = 0.01, 0.02
        volume = kapka.simulation.particle_volume(dimension, diameter, h)
        fit = flat_wall_fit(dimension, diameter, h, volume)
        assert fit.offset == pytest.approx(0.23 * diameter, abs=0.01 * diameter)
        assert 1.5 < fit.gamma < 1.7 and 0.85 < fit.xi < 1.0


@pytest.mark.parametrize("dimension", [2, 3])
def test_a_lattice_at_rest_in_a_box_sits_at_rho0_at_its_edges_and_corners(dimension):
    """The container's edges and corners carry fitted weights (CornerFit): without them the
    lattice particle next to two walls started 0.73% dense (3D; 0.9% in a 2D corner) and the
    one next to three 2.1%. Now every particle is within 0.05% of rho0."""
    overrides = {"fluid.particle_radius": 0.01, "dimension": dimension}
    if dimension == 3:
        overrides |= {
            "container.min": [0, 0, 0],
            "container.max": [0.2, 0.5, 0.2],
            "blocks": [{"min": [0, 0, 0], "max": [0.2, 0.4, 0.2]}],
        }
    sim = kapka.Simulation(kapka.load_scene("hydrostatic", overrides))
    sim.compute_initial_density()
    below_surface = sim.x[:, 1] < 0.4 - sim.h  # the free surface's rows lack neighbours
    excess = sim.rho[below_surface] / sim.material.rest_density - 1.0
    corner = np.argmin((sim.x[:, :dimension] ** 2).sum(axis=1))
    assert abs(sim.rho[corner] / sim.material.rest_density - 1.0) < 1e-4
    assert np.abs(excess).max() < 5e-4


def test_particles_closer_than_the_contact_are_stopped_at_it():
    scene = kapka.load_scene(
        "dam_break",
        {
            "walls.method": "koschier2017",
            "obstacles": [{"min": [0.5, 0.0, 0.2], "max": [0.6, 0.2, 0.4]}],
        },
    )
    sim = kapka.Simulation(scene)
    gap = sim.diameter / 4  # half a particle radius
    x = np.array(
        [
            [0.52, 0.1, 0.3],
            [0.3, -0.01, 0.3],
            [0.2, 0.3, 1.2],
            [0.3, gap / 2, 0.3],
            [0.3, gap * 2, 0.3],
        ],
        np.float32,
    )
    v = np.array(
        [[1.0, 0.5, 0.0], [0.0, -2.0, 0.1], [0.0, 0.0, 3.0], [0.0, 1.0, 0.0], [0.0, -1.0, 0.0]],
        np.float32,
    )
    assert sim.boundary.keep_inside(x, v) == 4
    np.testing.assert_allclose(x[0], [0.5 - gap, 0.1, 0.3], rtol=1e-6)  # the nearest face
    np.testing.assert_allclose(v[0], [0.0, 0.5, 0.0])  # no velocity into the obstacle
    np.testing.assert_allclose(x[1], [0.3, gap, 0.3], rtol=1e-6)  # at the contact, floor
    np.testing.assert_allclose(v[1], [0.0, 0.0, 0.1])
    assert x[2, 2] == pytest.approx(scene.container.max[2] - gap)
    assert v[2, 2] == 0.0
    assert x[3, 1] == pytest.approx(gap) and v[3, 1] == 1.0  # moving away keeps its velocity
    assert x[4, 1] == pytest.approx(2 * gap) and v[4, 1] == -1.0  # beyond the contact: free


def test_no_particle_reaches_a_wall_in_a_splashing_dam_break():
    """The thin films and jets that the walls' pressure does not hold (their density is
    below rho0) are stopped by the contact: no particle ends a step inside a wall."""
    sim = kapka.Simulation(kapka.load_scene("dam_break_2d", {"simulation.duration": 0.3}))
    sim.run()
    assert sim.stats.status == "completed" and sim.stats.particles_lost == 0
    assert sim.stats.wall_contacts > 0  # the run up the far wall is stopped by it
    assert sim.stats.wall_crossings == 0


@pytest.mark.parametrize("dimension", [2, 3])
def test_an_obstacle_adds_its_kernel_integral_and_pushes_away(dimension):
    d = dimension
    obstacle = {"min": [0.2, 0.0, 0.0][:d], "max": [0.3, 0.1, 0.4][:d]}
    scene = kapka.load_scene(
        "hydrostatic",
        {
            "walls.method": "koschier2017",
            "dimension": d,
            "container.min": [0.0] * d,
            "container.max": [0.5, 0.5, 0.4][:d],
            "blocks": [{"min": [0.0] * d, "max": [0.5, 0.3, 0.4][:d]}],
            "obstacles": [obstacle],
        },
    )
    sim = kapka.Simulation(scene)
    sim.find_neighbours()
    x = sim.x
    beside = (np.abs(x[:, 0] - 0.195) < 0.002) & (np.abs(x[:, 1] - 0.05) < 0.01)
    above = (np.abs(x[:, 0] - 0.25) < 0.01) & (np.abs(x[:, 1] - 0.105) < 0.002)
    if d == 3:
        beside &= np.abs(x[:, 2] - 0.2) < 0.05
        above &= np.abs(x[:, 2] - 0.2) < 0.05
    assert beside.any() and above.any() and (sim.boundary.count[beside | above] == 1).all()
    psi, grad = np.zeros(sim.particle_count), np.zeros((sim.particle_count, 3))
    sim.boundary.volume_and_gradient_sums(x, psi, grad)
    assert (psi[beside] > 0.1).all() and (psi[above] > 0.1).all()
    assert (grad[beside, 0] > 0).all()  # towards the obstacle's face at x = 0.2
    assert (grad[above, 1] < 0).all()  # towards its top
