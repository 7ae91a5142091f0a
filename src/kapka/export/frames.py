"""What every exporter shares: frame selection, 3D particle arrays and safe output files."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..geometry import to_3d
from ..recording import Recording
from ..simulation import Frame

OnFrame = Callable[[int, int], None]  # (frames done, frames in all) after each frame


class ExportError(ValueError):
    """A request that cannot be carried out (bad frame range, output in the way, ...)."""


def select_frames(spec: str | None, count: int) -> range:
    """Recording frame indices from ``START:STOP:STEP`` (Python slice rules: any part may be
    left out, negative values count from the end) or a single frame ``N``; all frames if None."""
    if count == 0:
        raise ExportError("the recording has no frames")
    if spec is None or spec.strip() == "":
        return range(count)
    parts = spec.split(":")
    try:
        values = [int(p) if p.strip() else None for p in parts]
    except ValueError:
        raise ExportError(
            f"--frames {spec!r}: expected N or START:STOP:STEP with whole numbers"
        ) from None
    if len(values) == 1:
        (index,) = values
        if index is None or not -count <= index < count:
            raise ExportError(f"--frames {spec}: the recording has frames 0 to {count - 1}")
        index %= count
        return range(index, index + 1)
    if len(values) > 3:
        raise ExportError(f"--frames {spec!r}: expected at most START:STOP:STEP")
    if len(values) == 3 and values[2] is not None and values[2] <= 0:
        raise ExportError(f"--frames {spec}: STEP must be a positive whole number")
    selected = range(count)[slice(*values)]
    if len(selected) == 0:
        raise ExportError(f"--frames {spec} selects no frame (the recording has {count})")
    return selected


@dataclass
class Particles:
    """One frame's per-particle fields in 3D (vectors of 2D recordings get z = 0): every field
    the recording holds (see kapka.sph.fields), by name. Exporters write ``position``,
    ``velocity`` and ``id`` in their formats' own slots and every scalar field beside them."""

    time: float
    fields: dict[str, np.ndarray]

    @classmethod
    def from_frame(cls, frame: Frame) -> Particles:
        fields = {
            name: to_3d(values).astype(np.float32, copy=False)
            if np.ndim(values) == 2
            else np.asarray(values)
            for name, values in frame.particles.items()
        }
        return cls(frame.time, fields)

    @property
    def ids(self) -> np.ndarray:
        return self.fields["id"].astype(np.int32, copy=False)

    @property
    def position(self) -> np.ndarray:
        return self.fields["position"]

    @property
    def velocity(self) -> np.ndarray:
        return self.fields["velocity"]

    @property
    def density(self) -> np.ndarray:
        return self.fields["density"]

    @property
    def scalars(self) -> dict[str, np.ndarray]:
        """The one-component fields other than id (density, pressure, ...), float32."""
        return {
            name: values.astype(np.float32, copy=False)
            for name, values in self.fields.items()
            if values.ndim == 1 and name != "id"
        }

    @property
    def speed(self) -> np.ndarray:
        return np.linalg.norm(self.velocity, axis=1).astype(np.float32)


def read_particles(recording: Recording, index: int) -> Particles:
    return Particles.from_frame(recording.frame(index))


def particle_diameter(recording: Recording) -> float:
    """The particles' diameter: their initial spacing (2 r unless the scene sets one)."""
    return recording.scene.spacing


def sequence_names(stem: str, frames: range, suffix: str) -> dict[int, str]:
    """File names ``stem_0000.suffix`` (at least four digits, the recording's frame index:
    the numbering Houdini's ``$F4`` and Blender's sequence importers expect)."""
    digits = max(4, len(str(frames[-1])))
    return {i: f"{stem}_{i:0{digits}d}{suffix}" for i in frames}


def check_file(path: Path, force: bool) -> None:
    """Refuse to overwrite ``path`` without ``force``; create its folder if need be."""
    if path.is_dir():
        raise ExportError(f"{path} is a folder; give a file name")
    if path.exists() and not force:
        raise ExportError(f"{path} exists; use --force to overwrite it")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ExportError(f"{path.parent}: cannot create folder: {exc.strerror}") from None


def prepare_folder(folder: Path, stem: str, suffixes: tuple[str, ...], force: bool) -> None:
    """Create ``folder`` for a sequence; refuse if it holds an earlier one unless ``force``,
    which removes the earlier files (a longer old sequence would leave stale frames)."""
    if folder.exists() and not folder.is_dir():
        raise ExportError(f"{folder} is a file; give a folder for a sequence")
    old = (
        [
            p
            for p in folder.iterdir()
            if p.suffix in suffixes and (p.stem == stem or p.name.startswith(f"{stem}_"))
        ]
        if folder.is_dir()
        else []
    )
    if old and not force:
        raise ExportError(
            f"{folder} already holds {len(old)} exported file(s) such as {old[0].name}; "
            "use --force to replace them or -o to choose another folder"
        )
    for p in old:
        p.unlink()
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ExportError(f"{folder}: cannot create folder: {exc.strerror}") from None
