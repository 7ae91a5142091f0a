"""What several test modules share: running the command line, checking its errors, a
compressed block of fluid for the solvers, issue 11's square column, the pressure layers of a
resting column."""

import subprocess
import sys

import numpy as np

import kapka
from kapka.validate import resting_column


def kapka_cli(*args, cwd=None):
    """``python -m kapka ARGS`` in ``cwd``, its output captured."""
    return subprocess.run(
        [sys.executable, "-m", "kapka", *args], capture_output=True, text=True, cwd=cwd, timeout=300
    )


def assert_one_line_error(result, *fragments):
    """A failed command that printed one ``kapka: error:`` line holding every fragment."""
    assert result.returncode != 0
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("kapka: error: ")
    assert "Traceback" not in result.stderr + result.stdout
    for fragment in fragments:
        assert fragment in lines[0]


def compressed_blob(dimension, solver="wcsph"):
    """A compressed, jittered block of fluid floating in a closed box without gravity."""
    lo, hi = [0.3] * dimension, [0.5] * dimension
    return kapka.load_scene(
        "cube",
        {
            "dimension": dimension,
            "gravity": 0.0,
            "container.min": [0.0] * dimension,
            "container.max": [0.8] * dimension,
            "blocks": [{"min": lo, "max": hi, "velocity": [0.3] + [0.0] * (dimension - 1)}],
            "fluid.spacing": 0.0195,  # denser than the 0.02 lattice: positive pressure inside
            "fluid.surface_tension": 0.1,
            "fluid.surface_tension_model": "akinci2013",  # a pair force: momentum conserved
            "simulation.duration": 0.02,
            "simulation.solver": solver,
            # the incompressible solvers hold no compression energy: the compressed start's
            # release is not in their budget
            "simulation.max_energy_gain": 0.05 if solver == "wcsph" else 10.0,
        },
    )


def square_column(solver, **more):
    """Issue 11's square 2D dam break: a column a = 0.05715 m wide and tall at a/100 spacing
    (10,000 particles) in a 0.457 x 0.1 m tank, the dam_break_2d settings otherwise, with
    ``more`` overrides."""
    a = 0.05715
    overrides = {
        "simulation.solver": solver,
        "fluid.particle_radius": a / 200,
        "container.max": [0.457, 0.1],
        "blocks": [{"min": [0.0, 0.0], "max": [a, a]}],
        **more,
    }
    return kapka.load_scene("dam_break_2d", overrides)


def layer_errors(
    solver: str, radius: float, max_error: float, walls: str = "koschier2017"
) -> np.ndarray:
    """2D column 0.4 m deep at rest under ``solver`` at its ``max_error``: the time-averaged
    pressure of the particles two spacings or more from the side walls, in layers one spacing
    tall from the floor up to two layers below the surface, minus rho0 g (H - y), over
    rho0 g H, in magnitude (kapka.validate.resting_column)."""
    settings = {f"{solver}.max_error": max_error, "walls.method": walls}
    return np.abs(resting_column(2, solver, radius, settings, strip=2).deviation)


def whole_and_resumed(scene, folder, after: float) -> tuple[list, list]:
    """The frames of ``scene`` run whole, and run again, stopped past ``after`` s and resumed
    (kapka simulate --resume): two lists of frames, with their state."""
    from kapka.runner import resumed

    kapka.simulate(scene, folder / "whole.nk")
    sim = kapka.Simulation(scene)
    kapka.simulate(scene, folder / "parts.nk", simulation=sim, should_stop=lambda: sim.time > after)
    sim = resumed(folder / "parts.nk")
    kapka.simulate(sim.scene, folder / "parts.nk", simulation=sim)
    runs = []
    for name in ("whole.nk", "parts.nk"):
        with kapka.Recording.open(folder / name) as rec:
            runs.append([rec.frame(k) for k in range(rec.frame_count)])
    return runs[0], runs[1]
