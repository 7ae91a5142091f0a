"""Resume and branch (issue 12): a recording goes on from its last intact frame as if it had
never stopped, and a new run starts from any frame of another."""

import os
import signal
import subprocess
import sys

import h5py
import numpy as np
import pytest
from helpers import assert_one_line_error, kapka_cli
from test_recording import _wait_for_frames

import kapka
from kapka.runner import branched, resumed

SHORT = {"fluid.particle_radius": 0.05715 / 50, "simulation.duration": 0.05}  # 1,250 particles


def _dam_break(solver, **more):
    return kapka.load_scene("dam_break_2d", {**SHORT, "simulation.solver": solver, **more})


def _stopped_run(path, solver, after, **more):
    """The short dam break recorded into ``path``, stopped by its caller past ``after`` s."""
    sim = kapka.Simulation(_dam_break(solver, **more))
    return kapka.simulate(sim.scene, path, simulation=sim, should_stop=lambda: sim.time > after)


def _frames(path):
    with kapka.Recording.open(path) as rec:
        return rec.status, [rec.frame(i) for i in range(rec.frame_count)], rec.info().summary


def _assert_same_frames(got, want):
    assert [f.time for f in got] == [f.time for f in want]
    assert [f.step for f in got] == [f.step for f in want]
    for a, b in zip(got, want, strict=True):
        for name in ("id", "position", "velocity", "density", "pressure"):
            np.testing.assert_array_equal(a.particles[name], b.particles[name], err_msg=name)


@pytest.mark.parametrize(
    "solver, more",
    [
        ("wcsph", {}),
        ("wcsph", {"wcsph.density_diffusion": 0.1}),  # carries the continuity's densities
        ("dfsph", {}),
        ("iisph", {}),
    ],
    ids=["wcsph", "wcsph-density-diffusion", "dfsph", "iisph"],
)
def test_a_stopped_run_resumed_repeats_the_uninterrupted_run(tmp_path, solver, more):
    scene = _dam_break(solver, **more)
    kapka.simulate(scene, tmp_path / "whole.nk")
    stats = _stopped_run(tmp_path / "parts.nk", solver, 0.023, **more)
    assert stats.status == "stopped" and 0 < stats.frames < 20
    sim = resumed(tmp_path / "parts.nk")
    assert sim.time == pytest.approx(0.022) and sim.next_frame == stats.frames
    assert kapka.simulate(sim.scene, tmp_path / "parts.nk", simulation=sim).status == "completed"
    status, got, summary = _frames(tmp_path / "parts.nk")
    _, want, whole = _frames(tmp_path / "whole.nk")
    assert status == "completed" and len(got) == 26
    _assert_same_frames(got, want)  # bit for bit: the state restores the memory order too
    assert summary["steps"] == whole["steps"]


def test_a_killed_run_resumed_from_the_command_line(tmp_path):
    path = tmp_path / "killed.nk"
    args = ["simulate", "dam_break_2d", "-o", str(path), "--quiet"]
    sets = ["--set", f"fluid.particle_radius={SHORT['fluid.particle_radius']}"]
    sets += ["--set", "simulation.duration=0.15"]
    proc = subprocess.Popen([sys.executable, "-m", "kapka", *args, *sets])
    try:
        _wait_for_frames(path, 10)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=60)
    finally:
        proc.kill()
    with kapka.Recording.open(path) as rec:
        assert rec.status == "running" and 10 <= rec.frame_count < 76
    run = kapka_cli("simulate", "--resume", str(path), "--quiet")
    assert run.returncode == 0, run.stderr
    assert "completed" in run.stdout and "76 frames" in run.stdout
    status, got, _ = _frames(path)
    assert not list(tmp_path.glob(".*resuming"))  # the copy it grew in replaced the file
    reference = []
    kapka.simulate(
        kapka.load_scene("dam_break_2d", {**SHORT, "simulation.duration": 0.15}),
        on_frame=lambda f, s: reference.append(f),
    )
    assert status == "completed"
    _assert_same_frames(got, reference)


def test_resume_with_a_longer_duration_extends_a_completed_run(tmp_path):
    path = tmp_path / "run.nk"
    kapka.simulate(_dam_break("dfsph"), path)
    before = path.stat().st_size
    again = kapka_cli("simulate", "--resume", str(path))
    assert_one_line_error(again, "nothing to resume", "simulation.duration")
    assert path.stat().st_size == before
    run = kapka_cli("simulate", "--resume", str(path), "--set", "simulation.duration=0.08")
    assert run.returncode == 0, run.stderr
    _, got, _ = _frames(path)
    longer = tmp_path / "longer.nk"
    kapka.simulate(_dam_break("dfsph", **{"simulation.duration": 0.08}), longer)
    _, want, _ = _frames(longer)
    assert len(got) == 41
    _assert_same_frames(got, want)
    with kapka.Recording.open(path) as rec:
        assert rec.scene.simulation.duration == 0.08


def test_resume_refuses_what_it_cannot_continue(tmp_path):
    path = tmp_path / "run.nk"
    _stopped_run(path, "wcsph", 0.01)
    for extra, fragment in (
        (["--set", "fluid.viscosity=0.1"], "changes only simulation.duration"),
        (["-o", str(tmp_path / "other.nk")], "-o does not go with it"),
        (["--set", "simulation.duration=-1"], "must be a positive number"),
    ):
        assert_one_line_error(kapka_cli("simulate", "--resume", str(path), *extra), fragment)
    assert_one_line_error(
        kapka_cli("simulate", "--resume", str(tmp_path / "none.nk")), "no such recording"
    )
    old = tmp_path / "old.nk"  # a recording of a kapka before the state was recorded
    assert kapka_cli("repair", str(path), "-o", str(old)).returncode == 0
    with h5py.File(old, "r+") as f:
        del f["state"]
    assert_one_line_error(
        kapka_cli("simulate", "--resume", str(old)), "without the state", "--from"
    )


def test_a_repaired_copy_keeps_the_state_and_resumes(tmp_path):
    path = tmp_path / "run.nk"
    _stopped_run(path, "iisph", 0.02)
    copy = tmp_path / "copy.nk"
    assert kapka_cli("repair", str(path), "-o", str(copy)).returncode == 0
    sim = resumed(copy)
    kapka.simulate(sim.scene, copy, simulation=sim)
    whole = tmp_path / "whole.nk"
    kapka.simulate(_dam_break("iisph"), whole)
    _assert_same_frames(_frames(copy)[1], _frames(whole)[1])


def test_a_branch_starts_from_a_frame_with_changed_parameters(tmp_path):
    source = tmp_path / "source.nk"
    kapka.simulate(_dam_break("dfsph"), source)
    out = tmp_path / "branch.nk"
    run = kapka_cli(
        "simulate", "dam_break_2d", "--from", str(source), "--frame", "10", "-o", str(out),
        "--set", f"fluid.particle_radius={SHORT['fluid.particle_radius']}",
        "--set", "simulation.solver=dfsph", "--set", "fluid.viscosity=0.001",
        "--set", "simulation.duration=0.05",
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    _, recorded, _ = _frames(source)
    status, branch, _ = _frames(out)
    assert status == "completed"
    assert [f.time for f in branch] == pytest.approx([f.time for f in recorded[10:]])
    np.testing.assert_array_equal(branch[0].position, recorded[10].position)
    assert branch[0].step == 0 and branch[-1].step > 0
    with kapka.Recording.open(out) as rec:
        assert rec.scene.fluid.viscosity == 0.001
    # the more viscous fluid moves on differently
    assert not np.array_equal(branch[-1].position, recorded[-1].position)


def test_branch_errors_name_what_does_not_fit(tmp_path):
    source = tmp_path / "source.nk"
    kapka.simulate(_dam_break("wcsph"), source)
    radius = ["--set", f"fluid.particle_radius={SHORT['fluid.particle_radius']}"]
    out = ["-o", str(tmp_path / "b.nk")]
    for args, fragments in (
        (["dam_break_2d", "--frame", "99", *radius], ("--frame 99", "26 frames")),
        (["dam_break_2d"], ("fluid.particle_radius", "keeps the recorded particles")),
        (["dam_break", *radius], ("dimension = 3", "2D")),
        (["dam_break_2d", *radius, "--set", "simulation.duration=0.01"], ("ends before",)),
        (
            ["dam_break_2d", *radius, "--set", "container.max=[0.02, 0.1]", "--set",
             "blocks.0.max=[0.01, 0.02]"],
            ("particles of frame 25", "outside the container"),
        ),
    ):  # fmt: skip
        run = kapka_cli("simulate", *args, "--from", str(source), *out)
        assert_one_line_error(run, *fragments)
    assert not (tmp_path / "b.nk").exists()
    sim = branched(_dam_break("iisph"), source, 5)  # the Python API: another solver too
    assert kapka.simulate(sim.scene, None, simulation=sim).status == "completed"
