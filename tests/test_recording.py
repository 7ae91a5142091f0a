"""Recordings: round trip, live reading, crash safety and bad files."""

import os
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest
from conftest import TINY
from helpers import assert_one_line_error, kapka_cli

import kapka
from kapka.recording import RecordingError, RecordingWriter, WriterThread


def test_round_trip_matches_the_frames_simulated(tmp_path, tiny_cube):
    path = tmp_path / "run.nk"
    seen = []
    stats = kapka.simulate(tiny_cube, path, on_frame=lambda f, s: seen.append(f))
    with kapka.Recording.open(path) as rec:
        assert rec.frame_count == stats.frames == len(seen) == 7  # 0.1 s at 60 fps, plus t = 0
        np.testing.assert_allclose(rec.times, [f.time for f in seen])
        for original in (seen[0], seen[3], seen[-1]):
            frame = rec.frame(original.index)
            assert frame.position.dtype == np.float32 and frame.position.shape == (216, 3)
            np.testing.assert_array_equal(frame.position, original.position)
            np.testing.assert_array_equal(frame.velocity, original.velocity)
            np.testing.assert_array_equal(frame.density, original.density)
            np.testing.assert_array_equal(frame.pressure, original.pressure)
            np.testing.assert_array_equal(frame.ids, np.arange(216))
            assert frame.values == pytest.approx(original.values)
        assert rec.scene == tiny_cube
        assert rec.frame_table("step")[-1] == stats.steps
        assert np.all(np.diff(rec.frame_table("wall_time")) >= 0)
        info = rec.info()
        assert (
            info.completed and info.particles == 216 and info.simulated_time == pytest.approx(0.1)
        )
        assert info.summary["steps"] == stats.steps
        assert rec.boundary.shape == (0, 3)  # the default walls have no particles
        assert rec.particle_fields == ["id", "position", "velocity", "density", "pressure"]
        assert "iterations" not in rec.frame_columns  # WCSPH iterates nothing


def test_the_writer_thread_records_the_same_file(tmp_path, tiny_cube):
    frames = []
    stats = kapka.simulate(tiny_cube, tmp_path / "plain.nk", on_frame=lambda f, s: frames.append(f))
    writer = WriterThread(RecordingWriter(tmp_path / "thread.nk", tiny_cube), depth=1)
    for frame in frames:
        writer.write(frame, 0, 0.0)
    writer.close(stats)
    with (
        kapka.Recording.open(tmp_path / "plain.nk") as a,
        kapka.Recording.open(tmp_path / "thread.nk") as b,
    ):
        assert a.frame_count == b.frame_count == len(frames) and b.status == "completed"
        for k in range(a.frame_count):
            np.testing.assert_array_equal(a.frame(k).position, b.frame(k).position)
            assert a.frame(k).values == b.frame(k).values


def test_a_failed_write_in_the_writer_thread_is_raised_and_the_file_closed(tmp_path, tiny_cube):
    frames = []
    kapka.simulate(tiny_cube, on_frame=lambda f, s: frames.append(f))
    broken = frames[1]
    broken.particles = {**broken.particles, "position": broken.position[:, :2]}  # wrong shape
    writer = WriterThread(RecordingWriter(tmp_path / "run.nk", tiny_cube))
    with pytest.raises((TypeError, ValueError)):
        for frame in frames:
            writer.write(frame)
        writer.close()
    writer.close()  # safe to call again
    with kapka.Recording.open(tmp_path / "run.nk") as rec:
        assert rec.frame_count == 1  # the frame before the failure, intact


@pytest.mark.parametrize(("solver", "columns"), [("dfsph", 2), ("iisph", 1)])
def test_solvers_record_their_own_frame_columns(tmp_path, tiny_cube, solver, columns):
    scene = kapka.load_scene("cube", {**TINY, "simulation.solver": solver})
    kapka.simulate(scene, tmp_path / "run.nk")
    with kapka.Recording.open(tmp_path / "run.nk") as rec:
        extra = [c for c in rec.frame_columns if c.endswith("iterations")]
        assert len(extra) == columns
        assert rec.frame_table("iterations")[1:].min() >= 2  # at least two per step
        assert set(rec.frame(-1).values) == {"density_error", "particles_out", *extra}
        assert rec.frame(-1).pressure.shape == (216,)  # falling freely: pressure 0
        with pytest.raises(RecordingError, match="no frame column 'nothing'"):
            rec.frame_table("nothing")


def test_version_1_recordings_still_open(tmp_path, tiny_cube):
    """A file in the first layout (no pressure; iterations columns always) reads and exports."""
    path = tmp_path / "old.nk"
    n, d = 5, 3
    with h5py.File(path, "w", libver="latest") as f:
        f.attrs.update(
            {
                "format": "kapka recording",
                "format_version": 1,
                "kapka_version": "0.1.0",
                "created": "2026-01-01T00:00:00",
                "scene_name": tiny_cube.name,
                "scene_toml": tiny_cube.to_toml(),
                "dimension": d,
                "particle_radius": tiny_cube.fluid.particle_radius,
                "output_rate": tiny_cube.simulation.output_rate,
                "rest_density": 1000.0,
            }
        )
        f["status"] = np.array([b"completed"], "S16")
        f["message"] = np.array([b""], "S1024")
        f["summary"] = np.zeros(5)
        for name in ("time", "wall_time", "iterations", "divergence_iterations", "density_error"):
            f[f"frames/{name}"] = np.array([0.0])
        for name in ("step", "offset", "particles_lost"):
            f[f"frames/{name}"] = np.array([0])
        f["frames/count"] = np.array([n])
        f["particles/id"] = np.arange(n, dtype=np.int32)
        f["particles/position"] = np.ones((n, d), np.float32)
        f["particles/velocity"] = np.zeros((n, d), np.float32)
        f["particles/density"] = np.full(n, 1000.0, np.float32)
        f["boundary/position"] = np.zeros((0, d), np.float32)
    with kapka.Recording.open(path) as rec:
        frame = rec.frame(0)
        assert rec.particle_fields == ["id", "position", "velocity", "density"]
        np.testing.assert_array_equal(frame.density, 1000.0)
        assert frame.values == {
            "iterations": 0.0,
            "divergence_iterations": 0.0,
            "density_error": 0.0,
        }
    run = kapka_cli("export", str(path), "--format", "ply", "-o", str(tmp_path / "ply"), "--quiet")
    assert run.returncode == 0, run.stderr


def test_readers_follow_a_file_being_written(tmp_path, tiny_cube):
    sim = kapka.Simulation(tiny_cube)
    path = tmp_path / "live.nk"
    writer = RecordingWriter(path, tiny_cube)
    writer.write(sim.frame(0))
    with kapka.Recording.open(path) as rec:
        assert rec.frame_count == 1 and rec.status == "running"
        sim.step()
        writer.write(sim.frame(1))
        rec.refresh()
        assert rec.frame_count == 2
        sim.stats.status = "completed"
        writer.close(sim.stats)
        rec.refresh()
        assert rec.status == "completed"
    with kapka.Recording.open(path) as rec:
        assert rec.frame_count == 2


def test_writer_refuses_to_overwrite(tmp_path, tiny_cube):
    path = tmp_path / "x.nk"
    path.write_text("precious")
    with pytest.raises(FileExistsError, match="--force"):
        RecordingWriter(path, tiny_cube)
    assert path.read_text() == "precious"


def test_foreign_and_missing_files_give_clear_errors(tmp_path):
    with pytest.raises(RecordingError, match="no such recording"):
        kapka.Recording.open(tmp_path / "none.nk")
    text = tmp_path / "notes.nk"
    text.write_text("hello")
    with pytest.raises(RecordingError, match="not a readable HDF5 recording"):
        kapka.Recording.open(text)
    other = tmp_path / "other.h5"
    with h5py.File(other, "w", libver="latest") as f:
        f["data"] = np.arange(3)
    with pytest.raises(RecordingError, match="not a kapka recording"):
        kapka.Recording.open(other)


def test_blowup_stops_with_message_and_keeps_frames(tmp_path):
    scene = kapka.load_scene(
        "dam_break_2d", {"fluid.stiffness": 50.0, "fluid.viscosity": 0.0, "walls.viscosity": 0.0}
    )
    path = tmp_path / "soft.nk"
    with pytest.raises(kapka.SimulationBlowup, match=r"step \d+, t = .*stiffness"):
        kapka.simulate(scene, path)
    with kapka.Recording.open(path) as rec:
        assert rec.status == "failed" and "stiffness" in rec.message
        assert rec.frame_count >= 1
        assert np.isfinite(rec.frame(-1).position).all()


def _wait_for_frames(path, count, timeout=120):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if path.exists():
            try:
                with kapka.Recording.open(path) as rec:
                    if rec.frame_count >= count:
                        return
            except RecordingError:
                pass
        time.sleep(0.05)
    raise AssertionError(f"{path} never reached {count} frames")


def _interrupted_run(path, how):
    """Run the 2D dam break into ``path`` and send ``how`` after six frames; (proc, stderr)."""
    overrides = ["--set", "simulation.duration=5"]
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "kapka",
            "simulate",
            "dam_break_2d",
            "-o",
            str(path),
            "--quiet",
            *overrides,
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        _wait_for_frames(path, 6)
        time.sleep(0.3)
        os.kill(proc.pid, how)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    return proc, err


@pytest.mark.parametrize("how", [signal.SIGKILL, signal.SIGINT])
def test_killed_writer_leaves_every_flushed_frame_intact(tmp_path, how):
    path = tmp_path / "killed.nk"
    proc, err = _interrupted_run(path, how)
    with kapka.Recording.open(path) as rec:
        n = rec.frame_count
        assert n >= 6
        status = rec.status
        # the frames on disk are the frames of the same (deterministic) run, bit for bit
        scene = rec.scene
        frames = [rec.frame(i) for i in range(6)]
        last = rec.frame(n - 1)
    assert np.isfinite(last.position).all() and last.position.shape[1] == 2
    reference = []
    kapka.simulate(
        scene, on_frame=lambda f, s: reference.append(f), should_stop=lambda: len(reference) >= 6
    )
    for got, want in zip(frames, reference, strict=True):
        np.testing.assert_array_equal(got.position, want.position)
    if how == signal.SIGKILL:
        assert status == "running"
    else:
        assert proc.returncode == 130 and status == "stopped"
        assert "Traceback" not in err


def test_repair_makes_a_killed_writers_file_plain_hdf5(tmp_path):
    path = tmp_path / "killed.nk"
    _interrupted_run(path, signal.SIGKILL)
    with pytest.raises(OSError):  # only a reader in SWMR mode gets into the killed file
        h5py.File(path, "r")
    run = kapka_cli("repair", str(path))
    assert run.returncode == 0, run.stderr
    repaired = tmp_path / "killed_repaired.nk"
    with h5py.File(repaired, "r") as plain:  # any HDF5 tool opens the copy
        assert plain.attrs["format"] == "kapka recording"
    with kapka.Recording.open(path) as old, kapka.Recording.open(repaired) as new:
        assert new.frame_count == old.frame_count >= 6
        assert f"{new.frame_count} frames" in run.stdout
        for i in range(new.frame_count):
            np.testing.assert_array_equal(new.frame(i).position, old.frame(i).position)
            np.testing.assert_array_equal(new.frame(i).velocity, old.frame(i).velocity)
        np.testing.assert_array_equal(new.times, old.times)
        assert new.status == "stopped" and "killed or crashed" in new.message
        assert new.info().summary["steps"] == old.frame_table("step")[-1]
    again = kapka_cli("repair", str(path))
    assert again.returncode == 2
    assert_one_line_error(again, "--force")
