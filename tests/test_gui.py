"""The browser GUI in a real browser: Playwright driving Debian's Chromium (headless)."""

import re
import subprocess
import sys
import time

import pytest
from browser import (
    frame_number,
    needs_chromium,
    open_gui,
    page,
    serve,
    settled_frame_number,
    view_is_not_blank,
)

import kapka

pytestmark = needs_chromium
pytest.importorskip("playwright.sync_api")
__all__ = ["page", "serve"]  # fixtures


def test_simulate_tab_runs_the_cube_with_the_parameter_set(serve, page, tmp_path):
    open_gui(page, serve("gui", "--dir", "."))
    page.get_by_label("Viscosity [m^2/s]").fill("0.01")
    page.get_by_label("Duration [s]").fill("0.4")
    page.keyboard.press("Tab")
    start = page.get_by_role("button", name="Start", exact=True)
    page.wait_for_function("() => true")
    start.click()
    bar = page.locator("[role=progressbar]").first
    seen = []
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline and not page.get_by_text("Completed.").count():
        value = bar.get_attribute("aria-valuenow")
        if value is not None:
            seen.append(float(value))
        page.wait_for_timeout(300)
    assert page.get_by_text("Completed.").count(), "the run did not complete"
    moving = [v for v in seen if 0 < v < 100]
    assert moving and moving == sorted(moving), f"progress {seen}"
    view_is_not_blank(page, "simulate")
    page.get_by_role("button", name="Open in player").click()
    page.get_by_role("tab", name="Play").click()
    page.get_by_text(re.compile(r"^Frame 0 / 24")).wait_for()
    with kapka.Recording.open(tmp_path / "simulation.nk") as rec:
        assert rec.status == "completed"
        assert rec.scene.fluid.viscosity == 0.01 and rec.scene.simulation.duration == 0.4
        assert rec.frame_count == 25


def test_the_solver_chosen_in_the_form_runs(serve, page, tmp_path):
    open_gui(page, serve("gui", "--dir", "."))
    page.get_by_label("Solver").click()
    page.get_by_role("option", name="dfsph", exact=True).click()
    page.get_by_label("Duration [s]").fill("0.05")
    page.keyboard.press("Tab")
    page.wait_for_function("() => true")
    page.get_by_role("button", name="Start", exact=True).click()
    page.get_by_text("Completed.").wait_for(timeout=90_000)
    with kapka.Recording.open(tmp_path / "simulation.nk") as rec:
        assert rec.scene.simulation.solver == "dfsph" and rec.scene.simulation.duration == 0.05
        assert rec.frame_table("iterations").max() > 0  # DFSPH's solver iterations recorded


def test_invalid_values_are_refused_and_nothing_starts(serve, page, tmp_path):
    open_gui(page, serve("gui", "--dir", "."))
    page.get_by_label("Particle size [m]").fill("-0.01")
    page.keyboard.press("Tab")
    message = page.locator("p", has_text="Cannot start:")
    message.wait_for()
    assert "fluid.particle_radius: must be positive" in message.inner_text()
    assert page.get_by_role("button", name="Start", exact=True).is_disabled()
    assert not list(tmp_path.glob("*.nk"))


def test_an_unstable_run_shows_the_engines_message(serve, page, tmp_path):
    open_gui(page, serve("gui", "--dir", "."))
    chooser = page.get_by_label("Scene")
    chooser.click()
    page.get_by_role("option", name="dam_break_2d", exact=True).click()
    page.get_by_label("Viscosity [m^2/s]").fill("0")
    page.get_by_label("Stiffness [Pa]").fill("50")
    page.keyboard.press("Tab")
    page.get_by_role("button", name="Start", exact=True).click()
    failed = page.locator("p", has_text="Failed:")
    failed.wait_for(timeout=180_000)  # a cold start compiles the kernels first
    assert "became unstable at step" in failed.inner_text()
    assert page.get_by_role("button", name="Restart").is_visible()
    with kapka.Recording.open(tmp_path / "simulation.nk") as rec:
        assert rec.status == "failed" and rec.frame_count >= 1


@pytest.fixture
def recording(tmp_path):
    scene = kapka.load_scene("cube", {"simulation.duration": 2.0, "blocks.0.count": [8, 8, 8]})
    kapka.simulate(scene, tmp_path / "simulation.nk")
    return tmp_path / "simulation.nk"


def test_player_steps_plays_and_pauses(serve, page, recording):
    open_gui(page, serve("play", str(recording)))
    page.get_by_text(re.compile(r"^Frame 0 / 120")).wait_for()
    controls = {
        name: page.get_by_role("button", name=name, exact=True)
        for name in ("Replay", "-5", "Play/Pause", "+5")
    }
    controls["+5"].click()
    page.get_by_text(re.compile(r"^Frame 5 / 120")).wait_for()
    controls["+5"].click()
    page.get_by_text(re.compile(r"^Frame 10 / 120")).wait_for()
    controls["-5"].click()
    page.get_by_text(re.compile(r"^Frame 5 / 120")).wait_for()
    controls["Play/Pause"].click()
    page.wait_for_timeout(400)
    controls["Play/Pause"].click()
    paused_at = settled_frame_number(page)
    page.wait_for_timeout(600)
    assert frame_number(page) == paused_at > 5  # it moved, then stopped
    controls["Replay"].click()
    page.wait_for_timeout(100)
    assert frame_number(page) < paused_at
    view_is_not_blank(page, "play")


def test_player_keys_and_bad_files(serve, page, recording, tmp_path):
    (tmp_path / "broken.nk").write_bytes(b"not an hdf5 file")
    open_gui(page, serve("gui", "--dir", "."))
    page.get_by_role("tab", name="Play").click()
    page.get_by_text(re.compile(r"^Frame 0 / 120")).wait_for()
    page.mouse.click(400, 400)  # focus the 3D view: keys must step frames, not the camera
    page.keyboard.press("l")
    page.get_by_text(re.compile(r"^Frame 5 / 120")).wait_for()
    page.keyboard.press("j")
    page.get_by_text(re.compile(r"^Frame 0 / 120")).wait_for()
    page.keyboard.press(" ")
    page.wait_for_timeout(400)
    page.keyboard.press(" ")
    assert frame_number(page) > 0
    chooser = page.get_by_label("Recording")
    chooser.click()
    page.get_by_role("option", name=re.compile("broken.nk")).click()
    page.get_by_text("Cannot open:").wait_for()
    chooser.click()
    page.get_by_role("option", name=re.compile("simulation.nk")).click()
    page.get_by_text(re.compile(r"^Frame 0 / 120")).wait_for()


def test_player_follows_a_recording_being_written(serve, page, tmp_path):
    writer = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "kapka",
            "simulate",
            "dam_break_2d",
            "-o",
            "live.nk",
            "--quiet",
            "--set",
            "simulation.duration=20",
        ],
        cwd=tmp_path,
    )
    try:
        deadline = time.monotonic() + 60
        while not (tmp_path / "live.nk").exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        time.sleep(1.0)
        open_gui(page, serve("play", "live.nk"))
        page.get_by_text("still being written").wait_for()
        first = int(
            re.search(
                r"/ (\d+)", page.get_by_text(re.compile(r"^Frame \d+ / ")).first.inner_text()
            ).group(1)
        )
        page.wait_for_timeout(3000)
        later = int(
            re.search(
                r"/ (\d+)", page.get_by_text(re.compile(r"^Frame \d+ / ")).first.inner_text()
            ).group(1)
        )
        assert later > first  # new frames appear without reopening
    finally:
        writer.terminate()
        writer.wait(timeout=30)


def test_player_shows_a_recording_whose_particle_count_changes(serve, page, tmp_path):
    """An inlet's run starts without particles and grows (issue 12): the player steps
    through it, from the empty first frame to the jet, and draws the jet."""
    scene = kapka.load_scene(
        "dam_break_2d",
        {
            "blocks": [],
            "container.max": [0.3, 0.4],
            "simulation.duration": 0.2,
            "simulation.output_rate": 50,
            "simulation.solver": "dfsph",
            "inlets": [{"centre": [0.03, 0.3], "width": 0.02, "velocity": [1.0, 0.0]}],
            "outlets": [{"min": [0.0, 0.0], "max": [0.3, 0.03]}],
        },
    )
    kapka.simulate(scene, tmp_path / "jet.nk")
    with kapka.Recording.open(tmp_path / "jet.nk") as rec:
        counts = rec.frame_table("count")
    assert counts[0] == 0 and len(set(counts)) > 5
    open_gui(page, serve("play", str(tmp_path / "jet.nk")))
    page.get_by_text(re.compile(r"^Frame 0 / 10")).wait_for()
    page.get_by_role("button", name="+5", exact=True).click()
    page.get_by_text(re.compile(r"^Frame 5 / 10")).wait_for()
    page.get_by_role("button", name="+5", exact=True).click()
    page.get_by_text(re.compile(r"^Frame 10 / 10")).wait_for()
    view_is_not_blank(page, "play_jet")


def test_player_draws_a_rigid_body(serve, page, tmp_path):
    """A recording with a body (issue 12): the player places its mesh every frame without a
    page error, the fluid and the box in view."""
    overrides = {"simulation.duration": 0.1, "simulation.output_rate": 50}
    kapka.simulate(kapka.load_scene("float", overrides), tmp_path / "float.nk")
    open_gui(page, serve("play", str(tmp_path / "float.nk")))
    page.get_by_text(re.compile(r"^Frame 0 / 5")).wait_for()
    page.get_by_role("button", name="+5", exact=True).click()
    page.get_by_text(re.compile(r"^Frame 5 / 5")).wait_for()
    view_is_not_blank(page, "play_float")
