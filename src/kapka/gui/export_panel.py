"""The Play tab's Export panel: the open recording through ``kapka export``, ``kapka surface``
or ``kapka render`` in a worker process, with progress and a download of the result."""

from __future__ import annotations

import io
import threading
import time
import zipfile
from collections.abc import Callable
from pathlib import Path

import viser

from ..export import EXPORTERS, SURFACE_FORMATS
from .jobs import WorkerJob

# what the panel offers, from the export registries: label -> the command's arguments
FORMATS = {
    **{
        f"{name.upper()} particles: {exporter.description}": ["export", "--format", name]
        for name, exporter in EXPORTERS.items()
    },
    **{f"Surface mesh, {name.upper()}": ["surface", "--format", name] for name in SURFACE_FORMATS},
    "MP4 movie": ["render"],
}
SURFACES = [label for label, args in FORMATS.items() if args[0] == "surface"]


def command(label: str, recording: Path, frames: str) -> list[str]:
    """The ``kapka`` arguments that export ``recording`` as ``label`` (output beside it,
    replaced if it exists)."""
    kind, *options = FORMATS[label]
    args = [kind, str(recording), *options, "--force"]
    return args + (["--frames", frames] if frames else [])


def zipped(folder: Path) -> bytes:
    """A folder's files as one zip archive (a PLY, OBJ or VTK series)."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as archive:
        for path in sorted(folder.rglob("*")):
            if path.is_file():
                archive.write(path, f"{folder.name}/{path.relative_to(folder)}")
    return buffer.getvalue()


class ExportPanel:
    """Format, frames, Export, progress, Download; ``recording()`` gives the open file."""

    def __init__(self, gui: viser.GuiApi, recording: Callable[[], Path | None]):
        self.recording = recording
        self.job: WorkerJob | None = None
        self.result: Path | None = None
        with gui.add_folder("Export", expand_by_default=False):
            self.format = gui.add_dropdown("Export as", tuple(FORMATS), hint="The file to write")
            self.frames = gui.add_text(
                "Frames", "", hint="START:STOP:STEP (Python slice rules) or N; empty: all"
            )
            self.start = gui.add_button("Start export", icon=viser.Icon.FILE_EXPORT)
            self.progress = gui.add_progress_bar(0.0, visible=False)
            self.status = gui.add_markdown("")
            self.download = gui.add_button("Download", icon=viser.Icon.DOWNLOAD, visible=False)
        self.start.on_click(lambda _: self.begin())
        self.download.on_click(lambda event: self.send(event.client))

    def set_dimension(self, dimension: int) -> None:
        """Offer the surface formats for 3D recordings only."""
        labels = [k for k in FORMATS if dimension == 3 or k not in SURFACES]
        self.format.options = labels

    def begin(self) -> None:
        path = self.recording()
        if path is None or (self.job is not None and self.job.running):
            return
        self.job = WorkerJob(
            command(self.format.value, path, self.frames.value.strip()), cwd=path.parent
        )
        self.result = None
        self.start.disabled = True
        self.download.visible = False
        self.progress.visible, self.progress.value, self.progress.animated = True, 0.0, True
        self.status.content = f"Exporting {path.name}..."
        threading.Thread(target=self._watch, args=(self.job, path), daemon=True).start()

    def _watch(self, job: WorkerJob, source: Path) -> None:
        while True:
            state = job.poll()
            if state.total:
                self.progress.animated = False
                self.progress.value = 100.0 * state.fraction
                done = f"frame {state.done} of {state.total}"
                self.status.content = f"Exporting {source.name}: {done}"
            if state.status not in ("starting", "running"):
                break
            time.sleep(0.3)
        self.start.disabled = False
        self.progress.visible = False
        if state.status != "completed":
            self.status.content = f"**Export failed:** {state.message or 'the worker exited'}"
            return
        line = state.summary[-1] if state.summary else ""
        self.result = source.parent / line.rpartition(" -> ")[2].strip()
        written = line.partition(": ")[2].partition(" in ")[0]  # "7 frames"
        self.status.content = f"**Done:** {self.result.name}, {written}, in {source.parent}"
        self.download.visible = self.result.exists()

    def send(self, client: viser.ClientHandle | None) -> None:
        """Send the result to the browser that asked (a folder as a zip archive)."""
        if client is None or self.result is None or not self.result.exists():
            return
        if self.result.is_dir():
            client.send_file_download(f"{self.result.name}.zip", zipped(self.result))
        else:
            client.send_file_download(self.result.name, self.result.read_bytes())
