"""The GUI's parts without a browser: the scene editor's data, the colour ranges, playback's
reader and clock, the shared file handles and the export panel's commands."""

import io
import json
import math
import re
import time
import tomllib
import zipfile

import numpy as np
import pytest
from helpers import kapka_cli

import kapka
from kapka.colours import DENSITY_SPAN, default_range
from kapka.scene import SceneError

pytest.importorskip("viser", reason="the gui extra (viser) is not installed")

from kapka.gui import playback  # noqa: E402
from kapka.gui.export_panel import FORMATS, command, zipped  # noqa: E402
from kapka.gui.scene_editor import corners, new_item, placed, toml_inline  # noqa: E402


def test_toml_inline_values_read_back_as_given():
    value = [{"min": [0.1, 0.0], "max": [0.2, 0.5], "mesh": "ramp", "count": [3, 4]}, {}]
    assert tomllib.loads(f"v = {toml_inline(value)}")["v"] == value
    name = 'a "quoted" name'
    assert tomllib.loads("v = " + toml_inline(name))["v"] == name


def test_new_items_lie_in_the_container_and_run_as_set_overrides():
    scene = kapka.load_scene("cube")
    obstacle = new_item("obstacles", scene)
    assert obstacle["min"][1] == scene.container.min[1]  # on the floor
    block, body = new_item("blocks", scene), new_item("bodies", scene)
    edited = kapka.load_scene(
        "cube",
        [f"obstacles={toml_inline([obstacle])}", f"blocks={toml_inline([block])}"],
    )
    assert edited.obstacles[0].max == obstacle["max"] and edited.blocks[0].min == block["min"]
    low, high = corners("bodies", body, scene)
    assert np.all(low >= scene.container.min) and np.all(high <= scene.container.max)


def test_placed_moves_boxes_and_bodies_and_drops_a_blocks_count():
    scene = kapka.load_scene("cube")
    block = scene.to_dict()["blocks"][0]  # given by count
    low, high = corners("blocks", block, scene)
    assert high - low == pytest.approx(np.array(block["count"]) * scene.spacing)
    moved = placed("blocks", block, low + 0.05, high + 0.05)
    assert "count" not in moved and moved["max"] == pytest.approx(list(high + 0.05))
    sphere = {"shape": "sphere", "centre": [0.3, 0.3, 0.3], "size": [0.1], "density": 500.0}
    grown = placed("bodies", sphere, [0.2, 0.2, 0.2], [0.5, 0.4, 0.4])
    assert grown["centre"] == pytest.approx([0.35, 0.3, 0.3]) and grown["size"] == [0.3]


def test_default_colour_ranges_come_from_the_scene():
    cube = kapka.load_scene("cube")
    assert default_range(cube, "speed") == (0.0, pytest.approx(math.sqrt(2 * 9.81 * 0.8)))
    assert default_range(cube, "density") == (
        pytest.approx(1000 * (1 - DENSITY_SPAN)),
        pytest.approx(1000 * (1 + DENSITY_SPAN)),
    )
    weightless = kapka.load_scene("droplet")
    assert default_range(weightless, "speed") == (0.0, 1.0)  # nothing moves it: 1 m/s
    jet = kapka.load_scene(
        "droplet",
        {
            "blocks": [],
            "inlets": [{"centre": [0.05, 0.05, 0.05], "width": 0.02, "velocity": [0.0, 0.0, 2.5]}],
        },  # fmt: skip
    )
    assert default_range(jet, "speed") == (0.0, 2.5)


def test_the_renderer_draws_in_the_scenes_default_range(tmp_path):
    pytest.importorskip("vtkmodules", reason="the export extra (vtk) is not installed")
    from kapka.export.options import View
    from kapka.export.render import Renderer

    scene = kapka.load_scene("cube", {"simulation.duration": 0.05, "blocks.0.count": [5, 5, 5]})
    kapka.simulate(scene, tmp_path / "c.nk")
    with kapka.Recording.open(tmp_path / "c.nk") as rec:
        for quantity in ("speed", "density"):
            renderer = Renderer(rec, View(width=64, height=64, colour_by=quantity))
            assert renderer.lookup.GetRange() == pytest.approx(default_range(scene, quantity))


@pytest.fixture
def small_recording(tmp_path):
    scene = kapka.load_scene("cube", {"simulation.duration": 0.5, "blocks.0.count": [5, 5, 5]})
    kapka.simulate(scene, tmp_path / "small.nk")
    return tmp_path / "small.nk"


def test_the_frame_reader_gives_the_recordings_frames(small_recording):
    with kapka.Recording.open(small_recording) as rec:
        reader = playback.FrameReader(rec)
        first = reader.frame(0)
        for index in (1, 5, 30, 2):  # ahead, far ahead, back
            frame = reader.frame(index)
            expected = rec.frame(index)
            assert frame.time == expected.time
            np.testing.assert_array_equal(frame.position, expected.position)
        assert reader.frame(0).time == first.time
        reader.close()


def test_the_frame_reader_reads_the_file_only_holding_the_gui_lock(small_recording):
    """Another tab refreshes or closes a shared recording holding playback.FILES; a read
    without it raced with that (h5py: "identifier is not of specified type")."""
    unlocked = []

    class Watched(kapka.Recording):
        def __getattribute__(self, name):
            if name in ("frame", "frame_count") and not playback.FILES._is_owned():
                unlocked.append(name)
            return super().__getattribute__(name)

    with Watched.open(small_recording) as rec:
        reader = playback.FrameReader(rec)
        with playback.FILES:
            reader.frame(3)
        for _ in range(50):  # the read-ahead thread fills its frames meanwhile
            if len(reader._ready) > 10:
                break
            time.sleep(0.05)
        with playback.FILES:
            reader.close()
    assert len(reader._ready) > 10 and not unlocked


def test_closing_the_frame_reader_waits_for_its_read_in_flight(small_recording):
    """close() without holding FILES (as the first reader test does) returns only after the
    read-ahead thread's read: the recording closed under it, and the thread's h5py error
    ("identifier is not of specified type") surfaced as a warning in a later test."""
    events = []

    class Slow(kapka.Recording):
        def frame(self, index):
            events.append("read")
            time.sleep(0.2)
            frame = super().frame(index)
            events.append("done")
            return frame

    with Slow.open(small_recording) as rec:
        reader = playback.FrameReader(rec)  # its thread starts reading frame 0 at once
        for _ in range(200):
            if events:
                break
            time.sleep(0.01)
        reader.close()
        events.append("closed")
    assert events[0] == "read" and events[-2:] == ["done", "closed"]


def test_the_play_clock_says_which_frame_is_due(monkeypatch):
    now = [100.0]
    monkeypatch.setattr(playback.time, "monotonic", lambda: now[0])
    clock = playback.PlayClock()
    clock.start(10, 60.0)
    assert clock.due() == 10 and clock.wait(11) == pytest.approx(1 / 60)
    now[0] += 0.5
    assert clock.due() == 40 and clock.wait(41) == pytest.approx(1 / 60)


def test_shared_files_give_one_handle_closed_by_its_last_user(small_recording):
    shared = playback.SharedFiles()
    a = shared.open(small_recording)
    b = shared.open(small_recording.parent / "." / small_recording.name)
    assert a is b
    shared.close(a)
    assert b.frame_count > 0  # still open for its other user
    shared.close(b)
    assert not b._file.id.valid  # closed


def test_the_export_panel_runs_the_export_commands(small_recording, tmp_path):
    ply = next(label for label in FORMATS if label.startswith("PLY particles"))
    args = command(ply, small_recording, "0:3")
    assert args[:4] == ["export", str(small_recording), "--format", "ply"]
    assert args[-2:] == ["--frames", "0:3"] and "--force" in args
    result = kapka_cli(*args, "--progress-json")
    assert result.returncode == 0, result.stderr
    lines = [json.loads(line) for line in result.stdout.splitlines() if line.startswith("{")]
    assert [line["done"] for line in lines] == [1, 2, 3] and lines[-1]["total"] == 3
    folder = tmp_path / "small_ply"
    with zipfile.ZipFile(io.BytesIO(zipped(folder))) as archive:
        assert sorted(archive.namelist()) == sorted(
            f"small_ply/{p.name}" for p in folder.glob("*.ply")
        )


@pytest.mark.parametrize("label", FORMATS)
def test_every_export_format_of_the_panel_writes_its_file_with_progress(label, small_recording):
    pytest.importorskip("vtkmodules", reason="the export extra (vtk) is not installed")
    result = kapka_cli(*command(label, small_recording, "0:2"), "--progress-json")
    assert result.returncode == 0, result.stderr
    lines = [json.loads(line) for line in result.stdout.splitlines() if line.startswith("{")]
    assert lines[-1] == {"done": 2, "total": 2}
    written = small_recording.parent / result.stdout.splitlines()[-1].rpartition(" -> ")[2]
    assert written.exists() and written != small_recording.parent


@pytest.mark.parametrize(
    "bodies, obstacles, message",
    [
        ([{"centre": [0.2, 0.1], "size": [0.1, 0.1]}], [{"min": [0.22, 0.0], "max": [0.3, 0.3]}],
         "bodies.0: the body at [0.2, 0.1] overlaps obstacles.0"),
        ([{"shape": "sphere", "centre": [0.2, 0.1], "size": [0.1]},
          {"shape": "sphere", "centre": [0.28, 0.1], "size": [0.1]}], [],
         "bodies.0: the body at [0.2, 0.1] overlaps bodies.1"),
    ],
)  # fmt: skip
def test_bodies_may_not_start_inside_solids(bodies, obstacles, message):
    for body in bodies:
        body["density"] = 500.0
    with pytest.raises(SceneError, match=re.escape(message)):
        kapka.load_scene("float", {"bodies": bodies, "obstacles": obstacles})


def test_a_sphere_beside_a_boxs_corner_is_clear_of_it():
    sphere = {"shape": "sphere", "centre": [0.2, 0.2], "size": [0.1], "density": 500.0}
    # the box's corner (0.16, 0.16) is 0.057 from the centre, beyond the radius 0.05
    scene = kapka.load_scene(
        "float", {"bodies": [sphere], "obstacles": [{"min": [0.0, 0.0], "max": [0.16, 0.16]}]}
    )
    assert len(scene.bodies) == 1
    with pytest.raises(SceneError, match="overlaps obstacles.0"):
        kapka.load_scene(
            "float",
            {"bodies": [sphere], "obstacles": [{"min": [0.0, 0.0], "max": [0.17, 0.17]}]},
        )
