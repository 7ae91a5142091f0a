"""The Play tab: choose a recording and replay it frame by frame, read from disk on demand."""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from pathlib import Path

import viser

from ..colours import COLOUR_BY
from ..recording import Recording, RecordingError
from .view import FluidView

DEFAULT_FILE = "simulation.nk"
STEP = 5  # frames per back / forward press, as in the original program
MAX_REDRAWS = 30.0  # view updates per second at most; faster playback skips frames
SPEEDS = ("0.25x", "0.5x", "1x", "2x", "4x")


@dataclass
class Listing:
    """One recording in the folder, for the chooser."""

    path: Path
    label: str
    modified: float


def list_recordings(directory: Path) -> list[Listing]:
    """The ``.nk`` files of ``directory``, newest first, each described in one line."""
    found = []
    for path in directory.glob("*.nk"):
        try:
            with Recording.open(path) as rec:
                info = rec.info()
            note = "" if info.completed else f", {info.status}"
            label = (
                f"{path.name} · {info.particles:,} particles · {info.frames} frames · "
                f"{info.simulated_time:.2f} s{note}"
            )
        except RecordingError:
            label = f"{path.name} · unreadable"
        found.append(Listing(path, label, path.stat().st_mtime))
    return sorted(found, key=lambda item: -item.modified)


class PlayTab:
    """Recording chooser, transport controls, frame slider and the playback thread."""

    def __init__(self, server: viser.ViserServer, view: FluidView, directory: Path):
        self.server, self.view, self.directory = server, view, directory
        self.recording: Recording | None = None
        self.index = 0
        self.playing = False
        self._lock = threading.RLock()
        self._setting_slider = False
        self._rate = 1.0
        self._frames_known: int | None = None  # frames seen of a recording still written
        gui = server.gui
        self.chooser = gui.add_dropdown("Recording", ["(none)"], hint=f".nk files in {directory}")
        self.refresh_list = gui.add_button("Refresh list", icon=viser.Icon.REFRESH)
        self.info = gui.add_markdown("")
        self.controls = gui.add_button_group(
            "Controls",
            ["Replay", "-5", "Play/Pause", "+5"],
            hint="Keys: space play/pause, J back 5, L forward 5, H back to the start",
        )
        self.slider = gui.add_slider("Frame", min=0, max=1, step=1, initial_value=0)
        self.speed = gui.add_dropdown(
            "Speed", SPEEDS, initial_value="1x", hint="Playback speed relative to simulated time"
        )
        self.loop = gui.add_checkbox("Loop", False)
        self.colour = gui.add_dropdown("Colour by", COLOUR_BY, initial_value="speed")
        self.frame_text = gui.add_markdown("No recording open.")
        self._labels: dict[str, Path] = {}
        self.chooser.on_update(lambda _: self._chosen())
        self.refresh_list.on_click(lambda _: self.update_list())
        self.controls.on_click(lambda event: self.press(event.target.value))
        self.slider.on_update(lambda _: self._slider_moved())
        self.colour.on_update(lambda _: self.show())
        for label, key, action in (
            ("Play or pause", "space", "Play/Pause"),
            ("Back 5 frames", "J", "-5"),
            ("Forward 5 frames", "L", "+5"),
            ("Replay from the start", "H", "Replay"),
        ):
            command = gui.add_command(label, hotkey=key)
            command.on_trigger(lambda _, action=action: self.press(action))
        threading.Thread(target=self._play_loop, daemon=True).start()

    # ------------------------------------------------------------------ choosing

    def update_list(self, select: Path | None = None) -> None:
        """Re-read the folder; select ``select``, else keep the choice, else the default."""
        listings = list_recordings(self.directory)
        self._labels = {item.label: item.path for item in listings}
        options = [item.label for item in listings] or ["(none)"]
        current = self.recording.path if self.recording is not None else None
        wanted = select or current or self.directory / DEFAULT_FILE
        pick = next(
            (item.label for item in listings if item.path.resolve() == Path(wanted).resolve()), None
        )
        if pick is None and listings and select is None and current is None:
            pick = listings[0].label  # no simulation.nk: the newest recording
        self.chooser.options = options
        if pick is not None:
            self.chooser.value = pick
            self._chosen()
        elif not listings:
            self.frame_text.content = (
                f"No recordings in {self.directory}: run a simulation in the Simulate tab."
            )

    def open(self, path: Path) -> None:
        """Open ``path`` in the player (from the Simulate tab's 'Open in player')."""
        self.update_list(select=path)
        if self.recording is None or self.recording.path.resolve() != Path(path).resolve():
            self._open(Path(path))

    def _chosen(self) -> None:
        path = self._labels.get(self.chooser.value)
        if path is not None and (self.recording is None or self.recording.path != path):
            self._open(path)

    def _open(self, path: Path) -> None:
        with self._lock:
            self.playing = False
            if self.recording is not None:
                self.recording.close()
                self.recording = None
            try:
                rec = Recording.open(path)
                scene = rec.scene
            except RecordingError as exc:
                self.info.content = f"**Cannot open:** {exc}"
                self.frame_text.content = "No recording open."
                return
            self.recording, self.index = rec, 0
            self._rate = float(scene.simulation.output_rate)
            self._describe()
            self.view.claim("play")
            self.view.show_scene(scene)
            self.show()

    def _describe(self) -> None:
        """The line about the open recording (its frame count grows while it is written)."""
        rec = self.recording
        info = rec.info()
        live = " (still being written: following it)" if info.status == "running" else ""
        self.info.content = (
            f"**{rec.path.name}**: {info.scene_name}, {info.particles:,} "
            f"particles, {info.frames} frames, {info.simulated_time:.3f} s, "
            f"{info.status}{live}"
        )
        self._frames_known = info.frames if info.status == "running" else None

    # ------------------------------------------------------------------ playing

    def press(self, action: str) -> None:
        """A transport button or its key."""
        with self._lock:
            if self.recording is None:
                return
            self.view.claim("play")
            last = self.recording.frame_count - 1
            if action == "Play/Pause":
                if not self.playing and self.index >= last and not self.loop.value:
                    self.index = 0  # play again from the start
                self.playing = not self.playing
            elif action == "Replay":
                self.index = 0
                self.playing = True
            elif action == "-5":
                self.index = max(0, self.index - STEP)
            elif action == "+5":
                self.index = min(last, self.index + STEP)
            self.show()

    def _slider_moved(self) -> None:
        if self._setting_slider:
            return
        with self._lock:
            if self.recording is not None:
                self.view.claim("play")
                self.index = min(int(self.slider.value), self.recording.frame_count - 1)
                self.show()

    def _update_slider(self) -> None:
        count = self.recording.frame_count if self.recording is not None else 0
        self._setting_slider = True
        try:
            self.slider.max = max(count - 1, 1)
            self.slider.value = min(self.index, max(count - 1, 0))
        finally:
            self._setting_slider = False

    def show(self) -> None:
        """Draw the current frame and its number and time."""
        with self._lock:
            rec = self.recording
            if rec is None or rec.frame_count == 0:
                return
            frame = rec.frame(self.index)
            self.view.show("play", frame.position, frame.velocity, frame.density, self.colour.value)
            self.view.show_bodies("play", frame.bodies)
            state = "playing" if self.playing else "paused"
            self.frame_text.content = (
                f"Frame {self.index} / {rec.frame_count - 1} · t = {frame.time:.3f} s · {state}"
            )
            self._update_slider()

    def _play_loop(self) -> None:
        while True:
            with self._lock:
                rec = self.recording
                rate = self._rate if rec is not None else 1.0
            speed = float(self.speed.value.rstrip("x"))
            frames_per_second = rate * speed
            skip = max(1, round(frames_per_second / MAX_REDRAWS))
            time.sleep(min(skip / frames_per_second, 0.2) if frames_per_second > 0 else 0.2)
            if rec is None:
                continue
            with self._lock:
                if rec is not self.recording:
                    continue
                if self._follow_writer(rec) and not self.playing:
                    self.show()  # paused: show the new frame count
                if not self.playing:
                    continue
                last = rec.frame_count - 1
                if self.index + skip <= last:
                    self.index += skip
                elif self.loop.value:
                    self.index = 0
                elif rec.status == "running":
                    self.index = last  # live: wait for the writer
                else:
                    self.index, self.playing = last, False
                self.show()

    def _follow_writer(self, rec: Recording) -> bool:
        """Pick up frames a live writer appended; True if there are new ones."""
        if self._frames_known is None:
            return False
        rec.refresh()
        if rec.frame_count == self._frames_known and rec.status == "running":
            return False
        self._describe()
        return True
