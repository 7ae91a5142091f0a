"""The Play tab: choose a recording and replay it frame by frame, read ahead from disk."""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import viser

from ..recording import Recording, RecordingError
from .export_panel import ExportPanel
from .playback import FILES, SHARED, FrameReader, PlayClock
from .view import FluidView

DEFAULT_FILE = "simulation.nk"
STEP = 5  # frames per back / forward press, as in the original program
MAX_REDRAWS = 60.0  # view updates per second at most; faster playback skips frames
# draws may come closer than 1 / MAX_REDRAWS by this factor, so that a late frame does not
# delay the ones after it (at a recording's 60 frames a second every frame is still drawn)
CATCH_UP = 0.75
SPEEDS = ("0.25x", "0.5x", "1x", "2x", "4x")
LIST_INTERVAL = 2.0  # s between looks at the folder for new recordings
FIT_FRAMES = 20  # frames sampled for "Fit to the recording"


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
            rec = SHARED.open(path)
            try:
                info = rec.info()
            finally:
                SHARED.close(rec)
            note = "" if info.completed else f", {info.status}"
            label = (
                f"{path.name} · {info.particles:,} particles · {info.frames} frames · "
                f"{info.simulated_time:.2f} s{note}"
            )
        except (RecordingError, OSError):
            label = f"{path.name} · unreadable"
        found.append(Listing(path, label, path.stat().st_mtime))
    return sorted(found, key=lambda item: -item.modified)


def percentile_range(reader: FrameReader, colour_by: str) -> tuple[float, float]:
    """The 1st to 99th percentile of speed or density over up to FIT_FRAMES frames."""
    count = reader.recording.frame_count
    picks = range(0, count, max(1, count // FIT_FRAMES))
    values = []
    for index in picks:
        frame = reader.frame(index)
        values.append(
            np.linalg.norm(frame.velocity, axis=1) if colour_by == "speed" else frame.density
        )
    if not values:  # no frame written yet
        return 0.0, 1.0
    low, high = np.percentile(np.concatenate(values), [1, 99])
    return (0.0 if colour_by == "speed" else float(low)), float(high)


class PlayTab:
    """Recording chooser, transport controls, frame slider, export and the playback thread."""

    def __init__(self, server: viser.ViserServer, view: FluidView, directory: Path):
        self.server, self.view, self.directory = server, view, directory
        self.recording: Recording | None = None
        self.reader: FrameReader | None = None
        self.index = 0
        self.playing = False
        self.clock = PlayClock()
        self._lock = FILES  # every read of the recording holds it
        self._setting_slider = False
        self._rate = 1.0
        self._frames_known: int | None = None  # frames seen of a recording still written
        self._names: set[str] = set()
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
        self.draw = gui.add_dropdown(
            "Draw", ("particles", "surface"), hint="The particles, or the surface reconstructed"
        )
        self.frame_text = gui.add_markdown("No recording open.")
        self.export = ExportPanel(gui, lambda: self.recording.path if self.recording else None)
        self._labels: dict[str, Path] = {}
        # a choice in the page opens the recording; update_list opens what it selects itself
        self.chooser.on_update(lambda event: event.client is None or self._chosen(claim=True))
        self.refresh_list.on_click(lambda _: self.update_list())
        self.controls.on_click(lambda event: self.press(event.target.value))
        self.slider.on_update(lambda _: self._slider_moved())
        self.speed.on_update(lambda _: self._restart_clock())
        self.draw.on_update(lambda _: self.show())
        self.view.colour.fit.on_click(lambda _: self.fit_colours())
        for label, key, action in (
            ("Play or pause", "space", "Play/Pause"),
            ("Back 5 frames", "J", "-5"),
            ("Forward 5 frames", "L", "+5"),
            ("Replay from the start", "H", "Replay"),
        ):
            command = gui.add_command(label, hotkey=key)
            command.on_trigger(lambda _, action=action: self.press(action))
        threading.Thread(target=self._play_loop, daemon=True).start()
        threading.Thread(target=self._watch_folder, daemon=True).start()

    # ------------------------------------------------------------------ choosing

    def update_list(self, select: Path | None = None, claim: bool = False) -> None:
        """Re-read the folder; select ``select``, else keep the choice, else the default.
        ``claim``: show it in the view now (else when the player is used)."""
        listings = list_recordings(self.directory)
        self._names = {item.path.name for item in listings}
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
            self._chosen(claim)
        elif not listings:
            self.frame_text.content = (
                f"No recordings in {self.directory}: run a simulation in the Simulate tab."
            )

    def _watch_folder(self) -> None:
        """List recordings that appear in the folder (written by the GUI or by others)."""
        while True:
            time.sleep(LIST_INTERVAL)
            names = {path.name for path in self.directory.glob("*.nk")}
            if names != self._names:
                self.update_list()

    def open(self, path: Path) -> None:
        """Open ``path`` in the player (from the Simulate tab's 'Open in player')."""
        self.update_list(select=path, claim=True)
        if self.recording is None or self.recording.path.resolve() != Path(path).resolve():
            self._open(Path(path), claim=True)
        self._claim()

    def let_go(self, path: Path) -> None:
        """Close ``path`` if it is open: a run is about to write it anew."""
        with self._lock:
            if self.recording is None or self.recording.path.resolve() != path.resolve():
                return
            self._close()
            self.info.content = f"{path.name} is being written by a new run."
            self.frame_text.content = "No recording open."

    def _close(self) -> None:
        """Stop playing and close the open recording (holding the lock)."""
        self.playing = False
        if self.recording is not None:
            self.reader.close()
            SHARED.close(self.recording)
            self.recording = self.reader = None

    def _chosen(self, claim: bool) -> None:
        path = self._labels.get(self.chooser.value)
        if path is not None and (self.recording is None or self.recording.path != path):
            self._open(path, claim)

    def _claim(self, again: bool = False) -> None:
        """Take the view for the player: the recording's scene and its frame (``again``: draw
        them also if the player has the view, a newly opened recording)."""
        if (again or self.view.owner != "play") and self.recording is not None:
            self.view.claim("play")
            self.view.show_scene(self.recording.scene)
            self.show()

    def _open(self, path: Path, claim: bool) -> None:
        with self._lock:
            self._close()
            rec = None
            try:
                rec = SHARED.open(path)
                scene = rec.scene
            except RecordingError as exc:
                if rec is not None:
                    SHARED.close(rec)
                self.info.content = f"**Cannot open:** {exc}"
                self.frame_text.content = "No recording open."
                return
            self.recording, self.index = rec, 0
            self.reader = FrameReader(rec, self._surface_of(scene))
            self._rate = float(scene.simulation.output_rate)
            self._describe()
            self.draw.options = ("particles", "surface") if scene.dimension == 3 else ("particles",)
            self.export.set_dimension(scene.dimension)
            self.view.colour.fit.disabled = False
            self._update_slider()
            self.frame_text.content = f"Frame 0 / {rec.frame_count - 1} · paused"
            if claim:
                self._claim(again=True)

    @staticmethod
    def _surface_of(scene):
        radius = scene.spacing / 2

        def surface(frame):
            from ..export.surface import reconstruct

            return reconstruct(frame.position, radius)

        return surface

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

    def fit_colours(self) -> None:
        """Set the colour range to the open recording's own 1st to 99th percentile."""
        if self.reader is not None and self.view.colour.colour_by != "none":
            self.view.colour.set_range(*percentile_range(self.reader, self.view.colour.colour_by))

    # ------------------------------------------------------------------ playing

    def press(self, action: str) -> None:
        """A transport button or its key."""
        with self._lock:
            if self.recording is None:
                return
            self._claim()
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
            self._restart_clock()
            self.show()

    def _restart_clock(self) -> None:
        speed = float(self.speed.value.rstrip("x"))
        self.clock.start(self.index, self._rate * speed)

    def _slider_moved(self) -> None:
        if self._setting_slider or int(self.slider.value) == self.index:
            return  # set by the player, or the page echoing the value back
        with self._lock:
            if self.recording is not None:
                self._claim()
                self.index = min(int(self.slider.value), self.recording.frame_count - 1)
                self._restart_clock()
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
            if self.draw.value == "surface":
                try:
                    frame, mesh = self.reader.surface(self.index)
                except ImportError:
                    self.frame_text.content = "The surface needs the export extra."
                    return
                self.view.show_surface("play", mesh.vertices, mesh.triangles)
            else:
                frame = self.reader.frame(self.index)
                self.view.show("play", frame.position, frame.velocity, frame.density)
            self.view.show_bodies("play", frame.bodies)
            state = "playing" if self.playing else "paused"
            self.frame_text.content = (
                f"Frame {self.index} / {rec.frame_count - 1} · t = {frame.time:.3f} s · {state}"
            )
            self._update_slider()

    def _play_loop(self) -> None:
        last_draw = 0.0
        while True:
            with self._lock:
                rec, playing = self.recording, self.playing
                # the next frame when it is due, but about MAX_REDRAWS draws a second at most
                wait = (
                    max(
                        self.clock.wait(self.index + 1),
                        last_draw + CATCH_UP / MAX_REDRAWS - time.monotonic(),
                    )
                    if playing
                    else 0.2
                )
            time.sleep(min(max(wait, 0.0), 0.2))
            if rec is None:
                continue
            with self._lock:
                if rec is not self.recording:
                    continue
                if self._follow_writer(rec) and not self.playing:
                    self.show()  # paused: show the new frame count
                if not self.playing:
                    continue
                last, due = rec.frame_count - 1, self.clock.due()
                if due <= self.index:
                    continue
                if due <= last:
                    self.index = due
                elif self.loop.value:
                    self.index = 0
                    self._restart_clock()
                elif rec.status != "running":
                    self.index, self.playing = last, False
                elif self.index == last:
                    continue  # live: wait for the writer
                else:
                    self.index = last
                last_draw = time.monotonic()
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
