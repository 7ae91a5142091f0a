"""What several test modules share: running the command line, checking its errors, a
compressed block of fluid for the solvers."""

import subprocess
import sys

import kapka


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
            "simulation.duration": 0.02,
            "simulation.solver": solver,
            # the incompressible solvers hold no compression energy: the compressed start's
            # release is not in their budget
            "simulation.max_energy_gain": 0.05 if solver == "wcsph" else 10.0,
        },
    )
