"""kapka validate --quick: the report, its plots, and the issue's two hard assertions; its
cases run as tasks on a local Dask cluster of two single-threaded workers, as
``kapka validate --scheduler ADDRESS`` runs them."""

import pytest

from kapka.validate import run_validation

distributed = pytest.importorskip("distributed")


@pytest.fixture
def scheduler():
    """The address of a local Dask cluster: two worker processes, one Numba thread each."""
    with distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        env={"NUMBA_NUM_THREADS": "1"},
        dashboard_address=None,
    ) as cluster:
        yield cluster.scheduler_address


@pytest.mark.slow
def test_quick_validation_writes_a_report_and_passes(tmp_path, scheduler):
    lines = []
    results = run_validation(tmp_path, quick=True, log=lines.append, scheduler=scheduler)
    report = (tmp_path / "report.md").read_text()
    for name in ("hydrostatic.png", "dam_break.png", "energy.png", "poiseuille.png", "droplet.png"):
        assert (tmp_path / name).stat().st_size > 10_000
        assert f"]({name})" in report
    verdicts = {r.title: r for r in results}
    # every solver within 2%, floor layer and probe included (DFSPH's 20-layer columns read
    # 4-5% off while its solves stopped at 100 iterations)
    assert verdicts["Hydrostatic column"].passed
    assert verdicts["2D dam break (Martin & Moyce 1952)"].passed  # front, residual within 10%
    assert verdicts["Poiseuille flow (Morris et al. 1997)"].passed  # profile within 2%
    # Rayleigh's period within 10%, the amplitude decaying, at D = 2 and 1.5 mm
    assert verdicts["Droplet oscillation (Rayleigh 1879)"].passed
    energy = verdicts["Energy without viscosity"].table
    assert [row for row in energy if row.startswith("| WCSPH")]
    assert all(row.endswith("| pass |") for row in energy if row.startswith("| WCSPH"))
    assert "wall time per simulated second" in report
    assert any("cost dfsph" in line for line in lines)
