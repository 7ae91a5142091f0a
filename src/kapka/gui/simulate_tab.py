"""The Simulate tab: pick a scene, set its parameters, edit its boxes, see it, run it in the
background and watch it."""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable
from pathlib import Path

import numba
import numpy as np
import viser

from ..files import atomic_output
from ..gpu_simulation import gpu_refusal
from ..recording import Recording, RecordingError
from ..scene import Scene, SceneError, builtin_scenes, load_scene, schema
from ..simulation import initial_fluid
from .jobs import SimulationJob
from .playback import FILES, SHARED
from .scene_editor import SceneEditor
from .view import FluidView

# The original program's seven parameters, in its order, with the labels its form used.
FORM_FIELDS = {
    "fluid.viscosity": "Viscosity",
    "fluid.stiffness": "Stiffness",
    "fluid.surface_tension": "Surface tension",
    "fluid.rest_density": "Density",
    "simulation.duration": "Duration",
    "fluid.particle_radius": "Particle size",
    "fluid.spacing": "Spacing",
}
VIEW_INTERVAL = 0.3  # s between 3D view updates while a run goes on
GEOMETRY = ("dimension", "container", "blocks", "obstacles", "bodies", "inlets", "outlets")


def scene_choices(directory: Path) -> list[str]:
    """Built-in scene names, then the TOML files of ``directory``."""
    return builtin_scenes() + sorted(p.name for p in directory.glob("*.toml"))


def kernels_compiled() -> bool:
    """Whether Numba's cache holds kapka's kernels (else the first run compiles them)."""
    from .. import sph

    folder = Path(numba.config.CACHE_DIR) if numba.config.CACHE_DIR else Path(sph.__file__).parent
    return any(folder.rglob("grid.build_neighbour_lists-*.nbi"))


def _value(scene: Scene, key: str):
    if key == "fluid.spacing":
        return scene.spacing
    section, _, name = key.rpartition(".")
    return getattr(getattr(scene, section), name)


def _hint(info) -> str:
    bounds = []
    if info.low is not None:
        bounds.append(f"{'>' if info.low_open else '>='} {info.low:g}")
    if info.high is not None:
        bounds.append(f"<= {info.high:g}")
    allowed = f" Allowed: {', '.join(bounds)} {info.unit}." if bounds else ""
    return f"{info.doc} ({info.key}, in {info.unit}).{allowed}"


def _geometry(scene: Scene) -> str:
    """What decides the particles a run starts from and the solids around them."""
    data = scene.to_dict()
    return json.dumps([scene.spacing] + [data.get(key) for key in GEOMETRY], default=str)


class SimulateTab:
    """The form, the scene editor, the Start/Stop buttons, the progress and the worker job."""

    def __init__(
        self,
        server: viser.ViserServer,
        view: FluidView,
        directory: Path,
        open_in_player: Callable[[Path], None],
        finished: Callable[[Path], None],
        release: Callable[[Path], None],
    ):
        self.server, self.view, self.directory = server, view, directory
        self.open_in_player, self.finished, self.release = open_in_player, finished, release
        self.job: SimulationJob | None = None
        self.scene: Scene | None = None  # the chosen scene as loaded, before the form
        self._spacing_edited = False
        self._filling = False
        self._shown = ""  # the geometry the view shows
        gui = server.gui
        self.scene_choice = gui.add_dropdown(
            "Scene",
            scene_choices(directory),
            initial_value="cube",
            hint=f"A built-in scene or a .toml file in {directory}",
        )
        self.start = gui.add_button("Start", color="green", icon=viser.Icon.PLAYER_PLAY)
        self.stop = gui.add_button("Stop", color="red", icon=viser.Icon.PLAYER_STOP, visible=False)
        self.progress = gui.add_progress_bar(0.0)
        self.status = gui.add_markdown("Ready.")
        self.restart = gui.add_button("Restart", visible=False, icon=viser.Icon.REFRESH)
        self.to_player = gui.add_button(
            "Open in player", visible=False, icon=viser.Icon.PLAYER_TRACK_NEXT
        )
        self.error = gui.add_markdown("")
        fields = {f.key: f for f in schema()}
        self.infos = {key: fields[key] for key in FORM_FIELDS}
        self.inputs = {}
        with gui.add_folder("Parameters"):
            for key, label in FORM_FIELDS.items():
                info = fields[key]
                handle = gui.add_text(f"{label} [{info.unit}]", "", hint=_hint(info))
                handle.on_update(self._edited(key))
                self.inputs[key] = handle
            solver = fields["simulation.solver"]
            self.solver = gui.add_dropdown(
                "Solver", solver.choices, initial_value=solver.default, hint=solver.doc
            )
            self.solver.on_update(lambda _: self._validate())
            device = fields["simulation.device"]
            self.device = gui.add_dropdown(
                "Device", device.choices, initial_value=device.default, hint=device.doc
            )
            self.device.on_update(lambda _: self._validate())
            self.gravity = gui.add_checkbox("Gravity", True, hint="Gravity along -y on or off")
            self.gravity.on_update(lambda _: self._validate())
        with gui.add_folder("Edit scene", expand_by_default=False):
            self.editor = SceneEditor(server, self._validate)
            view.on_claim(lambda owner: self.editor.show_handle(owner == "simulate"))
            self.save_name = gui.add_text(
                "Save as", "my_scene.toml", hint=f"A scene file to write in {directory}"
            )
            self.save = gui.add_button("Save scene", icon=viser.Icon.DEVICE_FLOPPY)
            self.saved = gui.add_markdown("")
        with gui.add_folder("Output"):
            self.output = gui.add_text(
                "Output file", "simulation.nk", hint=f"Recording to write, in {directory}"
            )
            self.output.on_update(lambda _: self._validate())
            self.replace = gui.add_checkbox(
                "Replace existing file", False, hint="Overwrite the output file if it exists"
            )
            self.replace.on_update(lambda _: self._validate())
        self.scene_choice.on_update(lambda _: self.load(self.scene_choice.value))
        self.start.on_click(lambda _: self.begin())
        self.stop.on_click(lambda _: self.job and self.job.stop())
        self.restart.on_click(lambda _: self.begin(restart=True))
        self.to_player.on_click(lambda _: self.open_in_player(self.job.output))
        self.save.on_click(lambda _: self.save_scene())
        self.load("cube")
        threading.Thread(target=self._monitor, daemon=True).start()

    # ------------------------------------------------------------------ the form

    def _source(self, name: str) -> str:
        return name if name in builtin_scenes() else str(self.directory / name)

    def load(self, name: str) -> None:
        """Fill the form and the editor from a scene and show it."""
        try:
            scene = load_scene(self._source(name))
        except SceneError as exc:
            self.error.content = f"**Cannot load the scene:** {exc}"
            return
        self.scene = scene
        self._filling = True
        try:
            for key, handle in self.inputs.items():
                handle.value = f"{float(_value(scene, key)):g}"
            self.gravity.value = scene.gravity_size > 0
            self.solver.value = scene.simulation.solver
            self.device.value = scene.simulation.device
        finally:
            self._filling = False
        self._spacing_edited = False
        self.editor.load(scene)
        self._validate()

    def _edited(self, key: str):
        def on_update(_event) -> None:
            if self._filling:
                return
            if key == "fluid.spacing":
                self._spacing_edited = True
            elif key == "fluid.particle_radius" and not self._spacing_edited:
                try:
                    spacing = f"{2.0 * float(self.inputs[key].value):g}"
                except ValueError:
                    spacing = self.inputs["fluid.spacing"].value
                self._filling = True
                self.inputs["fluid.spacing"].value = spacing
                self._filling = False
            self._validate()

        return on_update

    def overrides(self) -> list[str]:
        """The form and the editor as ``--set`` arguments for the scene; a field that is not
        a number raises SceneError naming it."""
        items = []
        for key, handle in self.inputs.items():
            if key == "fluid.spacing" and not self._spacing_edited:
                continue
            text = handle.value.strip()
            try:
                value = float(text)
            except ValueError:
                label = f"{FORM_FIELDS[key]} [{self.infos[key].unit}]"
                given = f"'{text}' is not a number" if text else "it is empty"
                raise SceneError(f"{label}: {given}; enter a number") from None
            items.append(f"{key}={value!r}")
        if self.scene is not None and self.solver.value != self.scene.simulation.solver:
            items.append(f"simulation.solver={self.solver.value}")
        if self.scene is not None and self.device.value != self.scene.simulation.device:
            items.append(f"simulation.device={self.device.value}")
        if not self.gravity.value:
            items.append("gravity=0.0")
        elif self.scene is not None and self.scene.gravity_size == 0:
            items.append("gravity=9.81")
        return items + self.editor.overrides()

    def described(self) -> Scene:
        """The scene the form and the editor describe (SceneError if they do not)."""
        return load_scene(self._source(self.scene_choice.value), self.overrides())

    def _validate(self) -> Scene | None:
        """The scene the form describes, shown in the view, or None with the schema's message
        shown; Start is enabled only for a scene that can start."""
        message = ""
        scene = None
        try:
            scene = self.described()
        except SceneError as exc:
            message = str(exc)
        if scene is not None and scene.simulation.device == "cuda":
            message = gpu_refusal(scene) or ""
        busy = self.job is not None and self.job.running
        output = self.output.value.strip()
        if scene is not None and not message and not busy:
            if not output or "/" in output:
                message = "Output file: give a file name such as simulation.nk"
            elif (self.directory / output).exists() and not self.replace.value:
                message = (
                    f"Output file: {output} exists; tick 'Replace existing file' or "
                    "choose another name"
                )
        self.error.content = f"**Cannot start:** {message}" if message else ""
        self.start.disabled = bool(message) or busy
        if scene is not None and not busy:
            self.preview(scene)
        return None if message else scene

    def preview(self, scene: Scene, again: bool = False) -> None:
        """Show the scene with the particles a run of it starts from."""
        geometry = _geometry(scene)
        if geometry == self._shown and not again:
            return
        self._shown = geometry
        self.view.claim("simulate")
        self.view.show_scene(scene)
        x, v = initial_fluid(scene)
        rho = np.full(len(x), scene.fluid.rest_density, np.float32)
        self.view.show("simulate", x[:, : scene.dimension], v, rho)

    def save_scene(self) -> None:
        """Write the described scene as a TOML file in the folder and offer it as a scene."""
        name = self.save_name.value.strip()
        if not name.endswith(".toml") or "/" in name or name == ".toml":
            self.saved.content = "**Cannot save:** give a file name such as my_scene.toml"
            return
        if (self.directory / name).exists():  # a scene file of the user's, comments and all
            self.saved.content = f"**Cannot save:** {name} exists; choose another name"
            return
        try:
            text = self.described().to_toml()
        except SceneError as exc:
            self.saved.content = f"**Cannot save:** {exc}"
            return
        with atomic_output(self.directory / name) as temp:
            temp.write_text(text)
        self.scene_choice.options = scene_choices(self.directory)
        self.saved.content = f"Saved {name}; it is in the Scene list."

    # ------------------------------------------------------------------ running

    def begin(self, restart: bool = False) -> None:
        """Start the scene the form describes (Restart: again, replacing its recording)."""
        if self.job is not None and self.job.running:
            return
        if restart:
            try:
                scene = self.described()
            except SceneError as exc:
                self.error.content = f"**Cannot start:** {exc}"
                return
        else:
            scene = self._validate()
        if scene is None:
            return
        self.error.content = ""
        output = self.directory / self.output.value.strip()
        self.release(output)  # the player lets go of a recording the run rewrites
        self.preview(scene, again=True)  # the new run starts from these particles
        self.job = SimulationJob(
            self._source(self.scene_choice.value),
            output,
            self.overrides(),
            force=restart or self.replace.value,
            cwd=self.directory,
        )
        self._last_view = 0.0
        self.start.visible = False
        self.start.disabled = True
        self.stop.visible = True
        self.restart.visible = self.to_player.visible = False
        self.progress.value = 0.0
        self.progress.animated = True
        self.status.content = (
            "Starting..."
            if kernels_compiled()
            else "Starting: this first run compiles the kernels (about 20 s)..."
        )

    def _monitor(self) -> None:
        recording: Recording | None = None
        watched = None
        while True:
            time.sleep(0.2)
            job = self.job
            if job is None:
                continue
            if job is not watched:
                if recording is not None:
                    SHARED.close(recording)
                recording, watched = None, job
            state = job.poll()
            recording = self._follow(job, recording)
            if state.status in ("starting", "running"):
                self._show_progress(state)
            elif self.stop.visible:
                self._finish(state)
                if recording is not None:
                    SHARED.close(recording)
                    recording = None

    def _follow(self, job: SimulationJob, recording: Recording | None) -> Recording | None:
        """Show the newest frame of the job's recording (opened once it exists)."""
        now = time.monotonic()
        if now - self._last_view < VIEW_INTERVAL or self.view.owner != "simulate":
            return recording
        with FILES:  # the Play tab may read the same file
            try:
                if recording is None:
                    if job.state.status != "running":  # the file may still be the last run's
                        return None
                    recording = SHARED.open(job.output)
                recording.refresh()
                if recording.frame_count:
                    frame = recording.frame(-1)
                    self.view.show("simulate", frame.position, frame.velocity, frame.density)
                    self.view.show_bodies("simulate", frame.bodies)
                    self._last_view = now
            except (RecordingError, OSError, KeyError):
                if recording is not None:
                    SHARED.close(recording)
                return None  # not fully created yet: try again on the next tick
        return recording

    def _show_progress(self, state) -> None:
        if state.status == "starting":
            return
        self.progress.value = max(0.0, min(100.0, 100.0 * state.fraction))
        self.progress.animated = False
        eta = "-" if state.eta_s is None else f"{state.eta_s:.0f} s"
        self.status.content = (
            f"t = {state.time:.3f} / {state.duration:.3f} s · {state.steps_per_s:,.0f} steps/s · "
            f"{state.particles:,} particles · ETA {eta}"
        )

    def _finish(self, state) -> None:
        self.stop.visible = False
        self.start.visible = True
        self.restart.visible = True
        self.to_player.visible = self.job.output.exists()
        self.progress.animated = False
        if state.status == "completed":
            self.progress.value = 100.0
            detail = " ".join(state.summary[1:2]).strip()
            self.status.content = f"**Completed.** {detail}"
        elif state.status == "stopped":
            self.status.content = (
                f"**Stopped** at t = {state.time:.3f} s; the frames so far are in the recording."
            )
        else:
            self.status.content = f"**Failed:** {state.message or 'the worker exited'}"
        self._validate()
        if self.job.output.exists():
            self.finished(self.job.output)
