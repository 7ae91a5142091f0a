"""Probes: wall pressure and free-surface height, recorded per frame, printed by kapka probes."""

import numpy as np
import pytest
from helpers import kapka_cli

import kapka

PROBES = [
    {"kind": "pressure", "at": [0.1, 0.0], "name": "floor"},  # on the floor: wall point rule
    {"kind": "pressure", "at": [0.1, 0.2], "name": "middle"},
    {"kind": "height", "at": [0.1, 0.0], "name": "surface"},
    {"kind": "height", "at": [0.3, 0.0], "name": "outside"},  # beyond the container: dry
]


@pytest.mark.slow
def test_probes_measure_a_column_at_rest(tmp_path):
    """Time-averaged over the last second: the floor probe reads rho0 g H and the mid-depth
    probe rho0 g H / 2 within 5%, the surface probe H within one particle spacing (measured:
    floor 0.972 of rho0 g H, 0.958 without the probe's hydrostatic term; middle 1.033)."""
    scene = kapka.load_scene("hydrostatic", {"probes": PROBES})
    path = tmp_path / "probed.nk"
    kapka.simulate(scene, path)
    with kapka.Recording.open(path) as rec:
        assert rec.probe_names == ["floor", "middle", "surface", "outside"]
        times, values = rec.probe_table()
    assert values.shape == (len(times), 4) and len(times) == 76
    late = values[times >= scene.simulation.duration - 1.0].mean(axis=0)
    rho_g_h = scene.fluid.rest_density * scene.gravity * 0.4
    assert late[0] == pytest.approx(rho_g_h, rel=0.05)
    assert late[1] == pytest.approx(rho_g_h / 2, rel=0.05)
    assert late[2] == pytest.approx(0.4, abs=scene.spacing)
    assert late[3] == 0.0  # the line's bottom: no fluid there


def test_probes_command_prints_and_writes_csv(tmp_path):
    scene = kapka.load_scene("dam_break_2d", {"simulation.duration": 0.01, "probes": PROBES[:1]})
    kapka.simulate(scene, tmp_path / "p.nk")
    printed = kapka_cli("probes", "p.nk", cwd=tmp_path)
    assert printed.returncode == 0
    lines = printed.stdout.splitlines()
    assert lines[0].split() == ["time", "[s]", "floor", "[Pa]"] and len(lines) == 7
    written = kapka_cli("probes", "p.nk", "--csv", "p.csv", cwd=tmp_path)
    assert written.returncode == 0
    table = np.loadtxt(tmp_path / "p.csv", delimiter=",", skiprows=1)
    assert table.shape == (6, 2) and np.allclose(table[:, 0], np.arange(6) * 0.002)


def test_probes_command_without_probes_is_one_line(tmp_path):
    kapka.simulate(
        kapka.load_scene("dam_break_2d", {"simulation.duration": 0.004}), tmp_path / "plain.nk"
    )
    run = kapka_cli("probes", "plain.nk", cwd=tmp_path)
    assert run.returncode == 2
    assert run.stderr.strip() == (
        "kapka: error: plain.nk: the scene has no probes (declare [[probes]] in it)"
    )
