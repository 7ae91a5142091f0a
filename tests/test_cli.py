"""The kapka command: runs, summaries, listings, and one-line errors with non-zero exits."""

import json
import subprocess
import sys
import tomllib

import pytest
from helpers import assert_one_line_error, kapka_cli

import kapka

SHORT = ["--set", "simulation.duration=0.05", "--set", "blocks.0.count=[6,6,6]"]


def test_simulate_default_output_summary_and_info(tmp_path):
    run = kapka_cli("simulate", *SHORT, "--quiet", cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    assert (tmp_path / "simulation.nk").exists()  # the seed's default file name
    assert "completed: cube, 216 particles (0 lost)" in run.stdout
    assert "particle-steps/s" in run.stdout and "largest density error" in run.stdout
    info = kapka_cli("info", "simulation.nk", "--json", cwd=tmp_path)
    data = json.loads(info.stdout)
    assert data["frames"] == 4 and data["completed"] and data["particles"] == 216
    assert data["scene"]["simulation"]["duration"] == 0.05
    text = kapka_cli("info", "simulation.nk", cwd=tmp_path).stdout
    assert "completed" in text and "fluid.viscosity" in text
    assert "simulation.output_rate  60 frames/s" in text  # the rate exports play at
    assert "simulation.solver       wcsph" in text


def test_simulate_refuses_to_overwrite_without_force(tmp_path):
    target = tmp_path / "run.nk"
    assert kapka_cli("simulate", *SHORT, "-o", str(target), "--quiet").returncode == 0
    before = target.read_bytes()
    again = kapka_cli("simulate", *SHORT, "-o", str(target), "--quiet")
    assert_one_line_error(again, "exists", "--force")
    assert target.read_bytes() == before
    forced = kapka_cli(
        "simulate", *SHORT, "--set", "fluid.viscosity=0.01", "-o", str(target), "--quiet", "--force"
    )
    assert forced.returncode == 0
    with kapka.Recording.open(target) as rec:
        assert rec.scene.fluid.viscosity == 0.01


def test_scene_file_and_set_reach_the_recording(tmp_path):
    scene_file = tmp_path / "mine.toml"
    scene_file.write_text(kapka_cli("scene", "cube").stdout)
    run = kapka_cli(
        "simulate",
        str(scene_file),
        *SHORT,
        "--set",
        "fluid.surface_tension=0.02",
        "-o",
        str(tmp_path / "mine.nk"),
        "--quiet",
    )
    assert run.returncode == 0, run.stderr
    with kapka.Recording.open(tmp_path / "mine.nk") as rec:
        assert rec.scene.fluid.surface_tension == 0.02


def test_scenes_lists_builtins_and_scene_prints_loadable_toml():
    listing = kapka_cli("scenes").stdout.splitlines()
    assert [line.split()[0] for line in listing] == kapka.scene.builtin_scenes()
    text = kapka_cli("scene", "dam_break_2d").stdout
    assert tomllib.loads(text)["dimension"] == 2


@pytest.mark.parametrize(
    ("args", "fragments"),
    [
        (["simulate", "no_such_scene"], ["unknown scene 'no_such_scene'"]),
        (["simulate", "missing.toml"], ["missing.toml: no such scene file"]),
        (["simulate", "--set", "fluid.viscosity=-1"], ["fluid.viscosity: must be at least 0"]),
        (["simulate", "--set", "fluid.radius=0.1"], ["fluid.radius: unknown key"]),
        (["simulate", "--set", "nonsense"], ["expected KEY=VALUE"]),
        (["info", "missing.nk"], ["missing.nk: no such recording"]),
        (["scene", "nope"], ["unknown scene 'nope'"]),
        (["play", "missing.nk"], ["missing.nk: no such recording"]),
        (["gui", "--dir", "no_such_folder"], ["no_such_folder: no such folder"]),
        (["frobnicate"], ["invalid choice"]),
        (["simulate", "--bogus"], ["unrecognized arguments: --bogus"]),
    ],
)
def test_bad_input_gives_one_line_and_nonzero_exit(tmp_path, args, fragments):
    assert_one_line_error(kapka_cli(*args, cwd=tmp_path), *fragments)


def test_info_on_a_foreign_file(tmp_path):
    (tmp_path / "junk.nk").write_bytes(b"\x89HDF-not-really")
    assert_one_line_error(kapka_cli("info", "junk.nk", cwd=tmp_path), "junk.nk")


def test_blowup_exits_3_with_the_engines_message(tmp_path):
    run = kapka_cli(
        "simulate",
        "dam_break_2d",
        "--set",
        "fluid.stiffness=50",
        "--set",
        "fluid.viscosity=0",
        "--set",
        "walls.viscosity=0",
        "--quiet",
        cwd=tmp_path,
    )
    assert run.returncode == 3
    assert_one_line_error(run, "became unstable at step", "stiffness")
    assert "failed: dam_break_2d" in run.stdout
    assert (
        json.loads(kapka_cli("info", "simulation.nk", "--json", cwd=tmp_path).stdout)["status"]
        == "failed"
    )


def test_unwritable_output_is_one_line(tmp_path):
    run = kapka_cli("simulate", *SHORT, "-o", str(tmp_path / "no" / "such" / "dir.nk"), "--quiet")
    assert_one_line_error(run, "cannot write recording")


@pytest.mark.slow
def test_first_run_says_it_compiles_and_later_runs_do_not(tmp_path):
    import os

    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))

    def run(name):
        return subprocess.run(
            [sys.executable, "-m", "kapka", "simulate", *SHORT, "-o", str(tmp_path / name)],
            capture_output=True,
            text=True,
            env=env,
            timeout=600,
        )

    first, second = run("a.nk"), run("b.nk")
    assert first.returncode == 0 and second.returncode == 0
    assert "Compiling kernels" in first.stderr
    assert "Compiling kernels" not in second.stderr


def test_bench_measures_every_registered_solver():
    from kapka.sph.solvers import SOLVERS

    args = ["--particles", "3000", "--steps", "3", "--seconds", "0.02", "--no-compile-timing"]
    run = kapka_cli("bench", *args, "--baseline-seconds", "0", "--settle", "0.05")
    assert run.returncode == 0, run.stderr
    for name in SOLVERS:
        assert f"{name.upper():<6}kapka" in run.stdout
    assert "WCSPH's from t = 0.05 s" in run.stdout
    assert run.stdout.count("full neighbour searches") == len(SOLVERS)
    assert "s per simulated second" in run.stdout and "(0 steps" not in run.stdout


def test_the_start_time_runs_the_solver_it_names():
    """The cold and warm start of `kapka bench` are measured per solver: the child process
    steps the cube under the solver it is given (here from the installation's cache), and a
    solver it does not know fails the measurement instead of timing another."""
    from kapka.bench import start_time

    assert 0.0 < start_time(None, "iisph") < 300.0
    with pytest.raises(subprocess.CalledProcessError) as failed:
        start_time(None, "nosuch")
    assert b"nosuch" in failed.value.stderr


def test_the_start_times_are_printed_and_kept_as_raw_records(tmp_path, monkeypatch, capsys):
    """Every solver's cold and warm start goes to the output and, traceable, to the records
    file that the comparison appends to (here with the timings replaced)."""
    from kapka import bench
    from kapka.sph.solvers import SOLVERS

    times = {name: (10.0 + k, 1.0 + k / 10) for k, name in enumerate(SOLVERS)}
    monkeypatch.setattr(bench, "start_times", lambda solvers: times)
    records = tmp_path / "records.jsonl"
    bench.run_benchmark([], 1, seconds=0, baseline_seconds=0, records=records)
    rows = [json.loads(line) for line in records.read_text().splitlines()]
    assert [(r["configuration"]["simulation.solver"], r["cold_s"], r["warm_s"]) for r in rows] == [
        (name, cold, warm) for name, (cold, warm) in times.items()
    ]
    assert all(r["measure"] == "start to first step" and r["recorded"] for r in rows)
    out = capsys.readouterr().out
    for name, (cold, warm) in times.items():
        assert f"{name.upper():<6}cold {cold:5.1f} s, warm {warm:5.2f} s" in out


def test_bench_compares_with_splishsplash_on_its_own_scene_and_keeps_records(tmp_path):
    from kapka import bench_splishsplash

    if not bench_splishsplash.available():
        pytest.skip("needs pysplishsplash (the bench extra)")
    records = tmp_path / "records.jsonl"
    args = ["--particles", "2000", "--steps", "2", "--seconds", "0", "--no-compile-timing"]
    run = kapka_cli("bench", *args, "--baseline-seconds", "0.02", "--records", str(records))
    assert run.returncode == 0, run.stderr
    rows = [json.loads(line) for line in records.read_text().splitlines()]
    # the baselines first: kapka takes the particles SPlisHSPlasH sampled
    assert [(r["code"].split()[-1], r["boundary"]) for r in rows] == [
        ("DFSPH", "volume maps"),
        ("DFSPH", "Akinci"),
        ("DFSPH", "density map"),
        ("WCSPH", "volume maps"),
        ("WCSPH", "density map"),
    ]
    for row in rows:
        assert row["steps"] >= 4 and row["simulated_s"] > 0
        assert 0 < row["dt_min"] <= row["dt_max"] and row["largest_speed"] < 5.0
        assert row["configuration"]  # what ran, to trace and rerun it
    assert rows[2]["particles"] == rows[0]["particles"]  # kapka moves the same water
    assert rows[4]["particles"] == rows[3]["particles"]
    assert run.stdout.count("sanity:") == 5


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["--particles", "0"], "--particles must be at least 100"),
        (["--steps", "0"], "--steps and --repeats at least 1"),
        (["--repeats", "0"], "--steps and --repeats at least 1"),
        (["--seconds", "-1"], "--seconds, --baseline-seconds and --settle must be"),
        (["--settle", "-0.1"], "--seconds, --baseline-seconds and --settle must be"),
        (["--records", "/no/such/folder/records.jsonl"], "cannot write"),
    ],
)
def test_bad_bench_options_are_one_line_errors(args, fragment):
    assert_one_line_error(kapka_cli("bench", "--no-compile-timing", *args), fragment)


def test_bench_repeats_each_code_in_turn_and_compares_their_medians(tmp_path, capsys):
    """With repeats the comparison runs the baselines and kapka in turn, the other way round
    every other round, records every run with its round and prints the ratio of the medians."""
    from kapka import bench_splishsplash

    dfsph_walls = [4.0, 10.0, 1.0, 3.0, 5.0, 9.0, 20.0, 2.0, 7.0]  # s, in the order they run
    calls, walls = [], iter(dfsph_walls + [6.0, 1.0, 2.0, 6.0, 6.0, 3.0])

    def child(kind, n, duration, *rest):
        is_kapka = kind.endswith("measure_kapka")
        calls.append("kapka" if is_kapka else rest[0])
        return bench_splishsplash._record(
            code="kapka DFSPH" if is_kapka else "SPlisHSPlasH DFSPH",
            boundary="density map" if is_kapka else rest[0],
            configuration={},
            particles=1000,
            simulated=1.0,
            run_wall=next(walls),
            setup=0.0,
            dts=[0.01] * 10,
            iterations=[2] * 10,
            speed=1.0,
            errors=[1e-4] * 10,
        )

    records = tmp_path / "r.jsonl"
    rows = bench_splishsplash.run_comparison([1000], 1.0, records, child, repeats=3)
    dfsph = calls[:9]
    boundaries = list(bench_splishsplash.BOUNDARIES)
    assert dfsph == [*boundaries, "kapka", "kapka", *boundaries[::-1], *boundaries, "kapka"]
    assert [r["round"] for r in rows[:9]] == [0, 0, 0, 1, 1, 1, 2, 2, 2]
    assert len(records.read_text().splitlines()) == len(rows) == 15
    out = capsys.readouterr().out
    # kapka's DFSPH runs took 1, 3 and 7 s (median 3); volume maps 4, 9 and 20 (median 9)
    assert "(volume maps) wall time, medians of 3: 0.33x (kapka faster)" in out


def test_bench_runs_kapka_alone_above_the_baseline_limit(tmp_path, monkeypatch, capsys):
    """Above BASELINE_LIMIT particles the comparison skips SPlisHSPlasH and says so."""
    from kapka import bench_splishsplash

    calls = []

    def child(kind, *args):
        calls.append(kind)
        return bench_splishsplash._record(
            code="kapka DFSPH",
            boundary="density map",
            configuration={},
            particles=args[0],
            simulated=0.1,
            run_wall=1.0,
            setup=0.1,
            dts=[0.01] * 10,
            iterations=[2] * 10,
            speed=1.0,
            errors=[1e-4] * 10,
        )

    monkeypatch.setattr(bench_splishsplash, "BASELINE_LIMIT", 1000)
    rows = bench_splishsplash.run_comparison([2000], 0.1, tmp_path / "r.jsonl", child)
    assert calls == ["bench_splishsplash:measure_kapka"] * 2  # DFSPH and WCSPH, no baseline
    assert (
        len(rows) == 2 and "SPlisHSPlasH skipped above 1,000 particles" in capsys.readouterr().out
    )
