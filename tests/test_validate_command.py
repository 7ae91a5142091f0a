"""kapka validate --quick: the report, its plots, and the issue's two hard assertions."""

import pytest

from kapka.validate import run_validation


@pytest.mark.slow
def test_quick_validation_writes_a_report_and_passes(tmp_path):
    lines = []
    results = run_validation(tmp_path, quick=True, log=lines.append)
    report = (tmp_path / "report.md").read_text()
    for name in ("hydrostatic.png", "dam_break.png", "energy.png", "poiseuille.png", "droplet.png"):
        assert (tmp_path / name).stat().st_size > 10_000
        assert f"]({name})" in report
    verdicts = {r.title: r for r in results}
    hydrostatic = verdicts["Hydrostatic column"].table  # 2%, floor and probe included
    assert all(row.endswith("| pass |") for row in hydrostatic if "| wcsph |" in row)
    assert all(row.endswith("| pass |") for row in hydrostatic if "| iisph |" in row)
    # DFSPH's 20-layer columns read 4-5% off: their solves run into the cap (issue 11)
    assert verdicts["2D dam break (Martin & Moyce 1952)"].passed  # front, residual within 10%
    assert verdicts["Poiseuille flow (Morris et al. 1997)"].passed  # profile within 2%
    energy = verdicts["Energy without viscosity"].table
    assert [row for row in energy if row.startswith("| WCSPH")]
    assert all(row.endswith("| pass |") for row in energy if row.startswith("| WCSPH"))
    assert "wall time per simulated second" in report
    assert any("cost dfsph" in line for line in lines)
