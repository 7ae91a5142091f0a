"""The simulation loop: lost particles, blow-up detection, time step, equation of state."""

import math

import numpy as np
import pytest

import kapka
from kapka.sph.solvers.wcsph import pressure_from_density
from kapka.sph.time_step import stable_time_step


def test_particle_leaving_the_domain_is_removed_and_counted(tmp_path, tiny_cube):
    tiny_cube.walls.method = "akinci2012"  # the density map would put it back in the box
    sim = kapka.Simulation(tiny_cube)
    n = sim.particle_count
    sim.x[0] = [5.0, 5.0, 5.0]  # far outside the container and its walls
    sim.x[1] = [np.nan, 0.1, 0.1]
    stats = kapka.simulate(tiny_cube, tmp_path / "lost.nk", simulation=sim)
    assert stats.particles_lost == 2 and sim.particle_count == n - 2
    with kapka.Recording.open(tmp_path / "lost.nk") as rec:
        assert rec.frame_table("particles_lost")[-1] == 2
        assert rec.frame(-1).ids.tolist() == list(range(2, n))
        assert rec.info().summary["particles_lost"] == 2


def test_losing_more_than_max_lost_fails_the_run(tmp_path, tiny_cube):
    tiny_cube.walls.method = "akinci2012"
    sim = kapka.Simulation(tiny_cube)
    n = sim.particle_count
    tiny_cube.simulation.max_lost = 1.5 / n  # one particle may go, not two
    sim.x[:2] = [5.0, 5.0, 5.0]
    with pytest.raises(kapka.SimulationBlowup, match=rf"2 of {n} particles left the container"):
        kapka.simulate(tiny_cube, tmp_path / "lost.nk", simulation=sim)
    with kapka.Recording.open(tmp_path / "lost.nk") as rec:
        assert rec.status == "failed"


def test_nan_velocity_stops_the_run_naming_step_and_time(tiny_cube):
    sim = kapka.Simulation(tiny_cube)
    for _ in range(3):
        sim.step()
    sim.v[5, 1] = np.inf
    with pytest.raises(
        kapka.SimulationBlowup, match=r"at step 3, t = .*infinite or NaN.*time step"
    ):
        sim.step()


def test_time_step_obeys_cfl_force_and_viscous_bounds():
    d, c = 0.02, 20.0
    assert stable_time_step(d, c, 0.0, 0.0, 0.0, 0.4, 1.0) == pytest.approx(0.4 * d / c)
    assert stable_time_step(d, c, 20.0, 0.0, 0.0, 0.4, 1.0) == pytest.approx(0.4 * d / 40.0)
    assert stable_time_step(d, c, 0.0, 1e6, 0.0, 0.4, 1.0) == pytest.approx(
        0.25 * math.sqrt(d / 1e6)
    )
    assert stable_time_step(d, c, 0.0, 0.0, 1.0, 0.4, 1.0) == pytest.approx(0.125 * d * d)
    assert stable_time_step(d, c, 0.0, 0.0, 0.0, 0.4, 1e-5) == 1e-5


def test_simulation_steps_follow_the_cfl_condition(tiny_cube):
    sim = kapka.Simulation(tiny_cube)
    steps = []
    sim.run(on_step=lambda s: steps.append(s.last_dt))
    bound = tiny_cube.simulation.cfl * sim.diameter / sim.solver.sound_speed
    assert max(steps) <= bound * (1 + 1e-9)
    assert sim.time == pytest.approx(tiny_cube.simulation.duration)


def test_frames_land_on_the_output_rate(tiny_cube):
    times = []
    kapka.simulate(tiny_cube, on_frame=lambda f, s: times.append(f.time))
    np.testing.assert_allclose(times, np.arange(7) / 60.0, atol=1e-12)


@pytest.mark.parametrize("eos", ["linear", "tait"])
def test_equation_of_state_is_clamped_at_zero(eos):
    scene = kapka.load_scene("cube", {"fluid.eos": eos, "fluid.stiffness": 1000.0})
    sim = kapka.Simulation(scene)
    rho = np.array([900.0, 1000.0, 1010.0])
    gamma = 7.0 if eos == "tait" else 1.0
    expected = [0.0, 0.0, 1000.0 * (1.01**gamma - 1.0)]
    pressure = [pressure_from_density(value, sim.material) for value in rho]
    np.testing.assert_allclose(pressure, expected, rtol=1e-12)
    assert sim.solver.sound_speed == pytest.approx(math.sqrt(1000.0 * gamma / 1000.0))


def test_fluid_falls_along_the_gravity_vector():
    """A free drop under g = (3, -4, 0) m/s^2 moves by g t^2 / 2 in 0.05 s (symplectic Euler
    adds g t dt / 2: within 5%), along the vector."""
    scene = kapka.load_scene(
        "droplet",
        {"simulation.duration": 0.05, "gravity": [3.0, -4.0, 0.0], "fluid.surface_tension": 0.0},
    )
    sim = kapka.Simulation(scene)
    start = sim.x.astype(np.float64).mean(axis=0)
    sim.run()
    moved = sim.x.astype(np.float64).mean(axis=0) - start
    np.testing.assert_allclose(moved[:2], [3.0 * 0.05**2 / 2, -4.0 * 0.05**2 / 2], rtol=0.05)
    assert moved[0] / moved[1] == pytest.approx(-3.0 / 4.0, rel=1e-3)
    assert abs(moved[2]) < 1e-6 * abs(moved[1])  # none across the vector but round-off


def test_gravity_switch_and_ramp():
    still = kapka.Simulation(
        kapka.load_scene("droplet", {"simulation.duration": 0.05, "fluid.surface_tension": 0.0})
    )
    still.run()
    assert np.abs(still.v).max() < 1e-4  # at rest (with gravity it would fall at 0.49 m/s)
    ramped = kapka.Simulation(kapka.load_scene("hydrostatic"))
    assert ramped.gravity_at(0.0) == (0.0, 0.0, 0.0)
    assert ramped.gravity_at(0.5) == pytest.approx((0.0, -9.81 / 2, 0.0))
    assert ramped.gravity_at(2.0) == (0.0, -9.81, 0.0)


def test_two_dimensional_runs_stay_in_the_plane():
    scene = kapka.load_scene("dam_break_2d", {"simulation.duration": 0.01})
    frames = []
    kapka.simulate(scene, on_frame=lambda f, s: frames.append(f))
    assert frames[-1].position.shape[1] == 2 and frames[-1].velocity.shape[1] == 2
    assert np.isfinite(frames[-1].position).all()


def test_kernels_avoid_numbas_tbb_threading_layer(tiny_cube):
    """TBB's spinning workers slow small runs down 12x on two cores (kapka/sph/__init__.py)."""
    import os

    import numba

    kapka.simulate(tiny_cube)
    if "NUMBA_THREADING_LAYER" not in os.environ:
        assert numba.threading_layer() in ("omp", "workqueue")


def test_dfsph_runs_are_not_stopped_for_a_stiffness_they_do_not_use():
    """WCSPH's blow-up bound is ten times its speed of sound sqrt(k / rho0); DFSPH ignores k,
    so its bound comes from the scene's fall height instead (simulation._speed_limit)."""
    scene = kapka.load_scene(
        "dam_break_2d",
        {"simulation.solver": "dfsph", "fluid.stiffness": 10.0, "simulation.duration": 0.1},
    )
    frames = []
    stats = kapka.simulate(scene, on_frame=lambda frame, sim: frames.append(frame))
    assert stats.status == "completed"
    fastest = max(np.linalg.norm(f.velocity, axis=1).max() for f in frames)
    assert fastest > 10 * math.sqrt(10.0 / 1000.0)  # past the bound WCSPH would apply
