"""Physics validation against analytic solutions and experiments (slow: about a minute)."""

import numpy as np
import pytest

import kapka
from kapka.sph.solvers import SOLVERS
from kapka.sph.solvers.incompressible import IncompressibleSolver
from kapka.validate import first_swing, front_convergence, reference_table


def resting_layers(viscosity: float) -> tuple[np.ndarray, np.ndarray]:
    """The scene ``hydrostatic`` under WCSPH at ``viscosity``: each particle layer's pressure
    and height averaged over the last simulated second, top layer first."""
    scene = kapka.load_scene("hydrostatic", {"fluid.viscosity": viscosity})
    width = scene.blocks[0].max[0] - scene.blocks[0].min[0]
    average_from = scene.simulation.duration - 1.0
    sums = {"p": 0.0, "y": 0.0, "n": 0}
    inside = []

    def on_frame(frame, s):
        x, y = frame.position[:, 0], frame.position[:, 1]
        inside.append(bool((x > 0).all() and (x < width).all() and (y > 0).all()))
        if frame.time >= average_from - 1e-9:
            sums["p"] = sums["p"] + frame.pressure.astype(np.float64)
            sums["y"] = sums["y"] + y
            sums["n"] += 1

    stats = kapka.Simulation(scene).run(on_frame)
    assert stats.particles_lost == 0 and all(inside)  # nothing leaks through a wall
    p, y = sums["p"] / sums["n"], sums["y"] / sums["n"]
    layers = np.argsort(-y).reshape(-1, round(width / scene.spacing))
    return np.array([p[i].mean() for i in layers]), np.array([y[i].mean() for i in layers])


@pytest.mark.slow
def test_hydrostatic_column_pressure_grows_as_rho0_g_depth():
    """2D column at rest: time-averaged pressure per particle layer against rho0 g (H - y).

    WCSPH keeps a small acoustic oscillation of the column, so pressures are averaged over the
    last second (12 periods of 4 H / c). H is the settled free surface: the linear EOS
    compresses the column by rho0 g H / (2 k) on average. The layers near the floor are
    chaotic: one run's worst layer reads 2.6-5.1% off (16 runs with the viscosity changed by
    up to 7 parts in ten thousand), so the pressures are averaged over three such runs too
    (3.1-4.4% in six ensembles, 2026-12-25). Tolerance: 5% of the local pressure for every
    layer deeper than one kernel radius plus a layer, and 5% of rho0 g H for every layer
    below the top two (where the pressure itself tends to zero).
    """
    scene = kapka.load_scene("hydrostatic")
    rho0, g, k = scene.fluid.rest_density, scene.gravity, scene.fluid.stiffness
    runs = [resting_layers(scene.fluid.viscosity * (1 + n * 1e-4)) for n in range(3)]
    p, y = np.mean(runs, axis=0)  # each layer's pressure and height over the three runs
    fill = scene.blocks[0].max[1]
    surface = fill * (1 - rho0 * g * fill / (2 * k))
    scale = rho0 * g * surface
    for index in range(2, len(p)):
        exact = rho0 * g * (surface - y[index])
        error = p[index] - exact
        assert abs(error) < 0.05 * scale, f"layer {index}: {error:.1f} Pa off {exact:.1f} Pa"
        if index >= 3:
            assert abs(error) < 0.05 * exact, f"layer {index}: {100 * error / exact:.1f}% off"


@pytest.mark.slow
@pytest.mark.parametrize("solver", list(SOLVERS))
def test_dam_break_front_follows_martin_moyce_1952(solver):
    """Surge front Z = z/a against T = t sqrt(2 g / a), n^2 = 2, within 10% for T in [0.5, 2.5].

    Martin & Moyce released the column by a gate that took a finite time, so their front
    lags any instantaneous release early on; as Lethe's validation of the same case does
    (examples/multiphysics/dam-break), the simulated times are shifted by T = 0.175. Without
    the shift kapka's front leads the table by up to 18% (docs/manual.md, validation).
    """
    scene = kapka.load_scene("dam_break_2d", {"simulation.solver": solver})
    a, g = scene.blocks[0].max[0], scene.gravity
    times, fronts = [], []

    def on_frame(frame, sim):
        times.append(frame.time * np.sqrt(2 * g / a))
        fronts.append(frame.position[:, 0].max() / a)

    stats = kapka.simulate(scene, on_frame=on_frame)
    assert stats.particles_lost == 0
    table = reference_table("mm1952_n2eq2_a2.25in_front_table2.csv")
    window = (table[:, 0] >= 0.5) & (table[:, 0] <= 2.5)
    t_ref, z_ref = table[window].T
    z_sim = np.interp(t_ref - 0.175, times, fronts)
    error = np.abs(z_sim - z_ref) / z_ref
    assert error.max() < 0.10, (
        f"front off by {100 * error.max():.1f}% at T = {t_ref[error.argmax()]}"
    )


def test_front_convergence_finds_the_order_and_the_limit_of_a_converging_sequence():
    """Fronts Z* + C s^p at spacings s, s/2, s/4: the order p and the limit Z* come back (to
    the 1% the relative changes' differing denominators allow); a change that grows gives no
    limit."""
    limit = np.array([1.4, 2.1, 3.0])
    fronts = [limit + 0.2 * s**1.5 for s in (1.0, 0.5, 0.25)]
    changes, order, found = front_convergence(fronts)
    assert changes[1] < changes[0]
    assert order == pytest.approx(1.5, rel=0.01)
    assert found == pytest.approx(limit, rel=1e-3)
    assert front_convergence(fronts[::-1])[2] is None  # coarsening: no limit
    assert front_convergence(fronts[:2])[2] is None  # two resolutions: none either


def caliper_ratio(points: np.ndarray, directions: int = 400) -> float:
    """Largest over smallest width of a point cloud over many directions (1 for a ball,
    sqrt(3) for a cube: a covariance-based measure cannot tell a cube from a ball)."""
    k = np.arange(directions) + 0.5
    polar, azimuth = np.arccos(1 - 2 * k / directions), np.pi * (1 + 5**0.5) * k
    n = np.stack(
        [np.cos(azimuth) * np.sin(polar), np.sin(azimuth) * np.sin(polar), np.cos(polar)], axis=1
    )
    projection = points @ n.T
    widths = projection.max(axis=0) - projection.min(axis=0)
    return float(widths.max() / widths.min())


def test_first_swing_finds_the_period_and_decay_between_frames():
    """A damped cosine about an offset, sampled at 200 Hz, its extremes between the samples:
    the period and the amplitude ratio per half period to 0.5%, not to the 10 ms of the
    frames, and blind to the offset."""
    period, rate = 0.527, 0.8  # s, 1/s
    t = np.arange(0.0, 1.2, 0.005) + 0.0013
    q = 0.1 + np.exp(-rate * t) * np.cos(2 * np.pi * t / period)
    found, decay = first_swing(t, q)
    # the extremes of e^(-rate t) cos(omega t) are a period apart, their ratio e^(-rate T / 2)
    assert found == pytest.approx(period, rel=5e-3)
    assert decay == pytest.approx(np.exp(-rate * period / 2), rel=5e-3)
    assert np.isnan(first_swing(t[:40], q[:40])[0])  # no opposite extreme yet


@pytest.mark.slow
def test_droplet_without_gravity_pulls_itself_round():
    """A cube under cohesion only ends near a ball: caliper ratio below 1.15 (cube: 1.73)."""
    scene = kapka.load_scene("droplet")
    ratios = []
    stats = kapka.simulate(scene, on_frame=lambda f, s: ratios.append(caliper_ratio(f.position)))
    assert ratios[0] > 1.6
    assert stats.status == "completed"
    last = ratios[-int(0.3 * scene.simulation.output_rate) :]  # the last 0.3 s
    assert max(last) < 1.15, f"caliper ratio {max(last):.3f}"


INCOMPRESSIBLE = [name for name, s in SOLVERS.items() if issubclass(s, IncompressibleSolver)]


@pytest.mark.slow
@pytest.mark.parametrize(
    ("scene_name", "solver"),
    [(scene, solver) for scene in ("hydrostatic", "cube") for solver in INCOMPRESSIBLE],
)
def test_incompressible_solvers_keep_the_density_error_below_their_tolerance(scene_name, solver):
    """DFSPH and IISPH, 2D column at rest and the 3D cube's impact: the average density error
    that each frame reports stays below the solver's tolerance plus 0.05%."""
    overrides = {"simulation.solver": solver, "simulation.duration": 1.0}
    scene = kapka.load_scene(scene_name, overrides)
    errors = []
    stats = kapka.simulate(scene, on_frame=lambda f, s: errors.append(f.density_error))
    assert stats.status == "completed" and stats.particles_lost == 0
    tolerance = SOLVERS[solver].tolerance(scene.solver_settings(solver))
    assert max(errors) < tolerance + 0.0005, f"{100 * max(errors):.4f}%"
