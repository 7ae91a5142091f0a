"""kapka sweep on a local Dask cluster: the cases, the summary, resuming, a worker killed, the
workers' share of the cores."""

import os
import signal
import subprocess
import sys
import textwrap
import threading
import time

import numpy as np
import pandas as pd
import pytest
from helpers import assert_one_line_error, kapka_cli

import kapka
from kapka.cluster import local_layout
from kapka.sweeps import Case, combinations, parse_vary, tries

pytest.importorskip("distributed")

VARY = {"fluid.viscosity": [0.01, 0.02], "fluid.stiffness": [3.92e5, 2e5]}
# 2 frames of the 2D hydrostatic column (800 particles, 0.4 m deep), its surface probed
SHORT = {
    "simulation.duration": 0.05,
    "probes": [{"kind": "height", "at": [0.1, 0.0], "name": "surface"}],
}


def test_vary_lists_parse_as_toml_values_and_combine():
    vary = parse_vary(
        ["fluid.viscosity=0.01, 0.1", "gravity=[0, -9.81],[0, -1.6]", "fluid.eos=tait"]
    )
    assert vary == {
        "fluid.viscosity": [0.01, 0.1],
        "gravity": [[0, -9.81], [0, -1.6]],
        "fluid.eos": ["tait"],
    }
    assert len(combinations(vary)) == 4
    zipped = combinations({"a": [1, 2], "b": [3, 4]}, zipped=True)
    assert zipped == [{"a": 1, "b": 3}, {"a": 2, "b": 4}]


def test_a_2x2_sweep_of_the_2d_hydrostatic_column_and_its_rerun(tmp_path):
    out = tmp_path / "sweep"
    table = kapka.sweep("hydrostatic", VARY, overrides=SHORT, output=out, workers=2)
    assert len(table) == 4 and (table["status"] == "completed").all()
    assert (table["tries"] == 1).all() and (table["run"] == "ran").all()
    for _, row in table.iterrows():
        with kapka.Recording.open(out / f"{row['case']}.nk") as rec:
            assert rec.scene.fluid.viscosity == row["fluid.viscosity"]
            assert rec.scene.fluid.stiffness == row["fluid.stiffness"]
            assert rec.frame_count == row["frames"] == 2
            assert rec.info().summary["steps"] == row["steps"]
    # the speed of sound sets the step: the stiffer column takes more steps
    steps = table.groupby("fluid.stiffness")["steps"].first()
    assert steps[3.92e5] > steps[2e5]
    for stat in ("mean", "min", "max"):  # the probe's statistics over the frames
        assert table[f"surface {stat}"].between(0.38, 0.42).all()
    pids = {pid for case in table["case"] for pid in _pids(out, case)}
    assert os.getpid() not in pids  # run by the cluster's worker processes
    saved = pd.read_parquet(out / "summary.parquet")
    written = pd.read_csv(out / "summary.csv", keep_default_na=False)  # no message: ""
    pd.testing.assert_frame_equal(saved, written, check_dtype=False)

    # the same sweep again runs nothing; a case whose recording went missing runs again
    stamps = {p.name: p.stat().st_mtime_ns for p in out.glob("*.nk")}
    again = kapka.sweep("hydrostatic", VARY, overrides=SHORT, output=out, workers=2)
    assert (again["run"] == "skipped (completed before)").all() and (again["tries"] == 1).all()
    assert {p.name: p.stat().st_mtime_ns for p in out.glob("*.nk")} == stamps
    gone = table["case"][0]
    (out / f"{gone}.nk").unlink()
    third = kapka.sweep("hydrostatic", VARY, overrides=SHORT, output=out, workers=2)
    ran = third.set_index("case")["run"]
    assert ran[gone] == "ran" and (ran.drop(gone) == "skipped (completed before)").all()
    assert (third["status"] == "completed").all()
    assert third.set_index("case")["tries"][gone] == 2


def test_a_killed_worker_loses_only_its_case(tmp_path):
    """Case a is killed once (run again, completes), case b twice (reported failed), c is
    left alone; a worker per case, so that none waits on a worker that dies."""
    out = tmp_path / "sweep"
    vary = {"fluid.viscosity": [0.01, 0.02, 0.03]}
    overrides = {"simulation.duration": 3.0}  # some seconds a case, time to kill it
    result = {}
    thread = threading.Thread(
        target=lambda: result.update(
            table=kapka.sweep("hydrostatic", vary, overrides=overrides, output=out, workers=3)
        )
    )
    thread.start()
    names = [f"fluid.viscosity={v:g}" for v in vary["fluid.viscosity"]]
    a, b, c = names
    # kill the worker running case X in its n-th try once case Y has started its m-th: one
    # death at a time, each seen by the scheduler (its case running again) before the next
    plan = [(a, 1, (a, 1)), (b, 1, (a, 2)), (b, 2, (b, 2))]
    killed = []
    deadline = time.monotonic() + 300
    while plan and thread.is_alive() and time.monotonic() < deadline:
        name, attempt, (after, tries_after) = plan[0]
        pids = _pids(out, name)
        ready = len(_pids(out, after)) >= tries_after and _running(out, after)
        if ready and len(pids) == attempt and _running(out, name):
            os.kill(pids[-1], signal.SIGKILL)
            killed.append(plan.pop(0)[:2])
        time.sleep(0.1)
    thread.join(timeout=120)
    assert killed == [(a, 1), (b, 1), (b, 2)]
    table = result["table"].set_index("case")
    assert table.loc[a, "status"] == "completed" and table.loc[a, "tries"] == 2
    assert table.loc[b, "status"] == "failed" and table.loc[b, "tries"] == 2
    assert "its worker died twice" in table.loc[b, "message"]
    assert table.loc[c, "status"] == "completed" and table.loc[c, "tries"] == 1
    assert (out / "summary.png").stat().st_size > 10_000  # one numeric parameter: a plot
    with kapka.Recording.open(out / f"{a}.nk") as rec:
        assert rec.frame_count == 91 and np.isfinite(rec.frame(-1).position).all()


def _pids(out, name) -> list[int]:
    return tries(Case(name, {}, None), out)


def _running(out, name) -> bool:
    """Whether the case's latest try is under way (its recording has a frame)."""
    try:
        with kapka.Recording.open(out / f"{name}.nk") as rec:
            return rec.status == "running" and rec.frame_count >= 1
    except (kapka.RecordingError, OSError):
        return False


@pytest.mark.parametrize(
    ("args", "fragments"),
    [
        (["--vary", "fluid.viscositty=0.01,0.02"], ["fluid.viscositty: unknown key"]),
        (["--vary", "fluid.viscosity"], ["--vary fluid.viscosity: expected KEY=V1,V2"]),
        (["--vary", "fluid.viscosity=1,2", "--vary", "fluid.stiffness=1e5", "--zip"], ["--zip"]),
    ],
)
def test_bad_sweeps_are_one_line_errors_before_anything_runs(tmp_path, args, fragments):
    result = kapka_cli("sweep", "hydrostatic", *args, "-o", "out", cwd=tmp_path)
    assert_one_line_error(result, *fragments)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    "command", [["sweep", "hydrostatic", "--vary", "fluid.viscosity=1"], ["validate"]]
)
def test_an_unreachable_scheduler_is_a_one_line_error(tmp_path, command):
    result = kapka_cli(*command, "--scheduler", "tcp://127.0.0.1:9", cwd=tmp_path)
    assert_one_line_error(result, "--scheduler tcp://127.0.0.1:9: cannot connect")


def test_a_local_workers_threads_survive_a_compile_after_its_pool_started(tmp_path):
    """A parent without NUMBA_NUM_THREADS whose main module imports Numba: the local cluster's
    workers import it before their environment is set, so their pools start at the cores'
    count. A task takes its share of the cores (kapka.cluster.share_cores), runs a cached
    parallel kernel, then compiles a new one; with the share passed as NUMBA_NUM_THREADS that
    compile raised "Cannot set NUMBA_NUM_THREADS ... once the threads have been launched"."""
    script = tmp_path / "main.py"
    script.write_text(
        textwrap.dedent(
            """
            import numba
            import numpy as np

            from kapka.cluster import dask_client, share_cores


            def task():
                from kapka.sph.array_ops import _zero_values

                share_cores()
                _zero_values(np.ones(10, np.float32))  # a parallel kernel: starts the pool

                @numba.njit(parallel=True)
                def fresh(x):
                    total = 0.0
                    for i in numba.prange(x.shape[0]):
                        total += x[i]
                    return total

                return fresh(np.ones(5)), numba.get_num_threads()


            if __name__ == "__main__":
                with dask_client(tasks=2) as client:
                    for future in [client.submit(task, pure=False) for _ in range(2)]:
                        print(*future.result())
            """
        )
    )
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_NUM_THREADS"}
    done = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, env=env, timeout=300
    )
    assert done.returncode == 0, done.stderr[-2000:]
    share = local_layout(2)[1]
    assert done.stdout.split() == ["5.0", str(share)] * 2
