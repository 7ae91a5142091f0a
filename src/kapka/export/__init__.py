"""From a recording to the files Blender, Houdini and ParaView read.

One module per target: ``usd`` (an animated USD stage), ``ply`` (a PLY file per frame),
``vtk_xml`` (a ParaView time series), ``obj`` (Wavefront meshes), ``surface`` (triangle meshes
of the fluid's surface, pysplashsurf), ``render`` (movies and pictures, VTK off-screen) and
``probes`` (the probe table as text or CSV). ``frames`` holds what they share: frame
selection, particle arrays, safe output files; ``options`` the declared surface and render
options.

``EXPORTERS`` is the registry of particle formats that ``kapka export --format`` offers: a new
format is a module with a function ``(recording, output, frames, *, force, on_frame) -> Path``
and one entry here. Entries name their module, which is imported only when used (the export
extra is optional).
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import import_module
from pathlib import Path


@dataclass(frozen=True)
class Exporter:
    """One particle export format."""

    module: str  # in kapka.export
    function: str
    output: str  # default output beside the recording, {stem}: the recording's name
    description: str

    def load(self):
        """The export function (imports its module)."""
        return getattr(import_module(f"{__name__}.{self.module}"), self.function)

    def default_output(self, recording: Path) -> Path:
        return recording.with_name(self.output.format(stem=recording.stem))


EXPORTERS = {
    "usd": Exporter("usd", "export_usd", "{stem}.usdc", "one animated USD stage (.usdc/.usda)"),
    "ply": Exporter("ply", "export_ply", "{stem}_ply", "a folder of binary PLY files, one a frame"),
    "vtk": Exporter("vtk_xml", "export_vtk", "{stem}_vtk", "a ParaView series: .pvd and .vtp"),
}

SURFACE_FORMATS = ("usd", "ply", "obj")  # what kapka surface writes
