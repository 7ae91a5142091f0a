"""The probe table of a recording (one row per frame, time first) as text or CSV."""

from __future__ import annotations

from pathlib import Path

from ..files import atomic_output
from ..recording import Recording
from .frames import ExportError


def probe_table(recording: Recording) -> tuple[list[str], list[list[str]]]:
    """(header with units, rows of formatted values) of the recording's probes."""
    names = recording.probe_names
    if not names:
        raise ExportError(f"{recording.path}: the scene has no probes (declare [[probes]] in it)")
    units = ["Pa" if p.kind == "pressure" else "m" for p in recording.scene.probes]
    times, values = recording.probe_table()
    header = ["time [s]"] + [f"{n} [{u}]" for n, u in zip(names, units, strict=True)]
    rows = [[f"{t:.6g}"] + [f"{v:.6g}" for v in row] for t, row in zip(times, values, strict=True)]
    return header, rows


def format_table(header: list[str], rows: list[list[str]]) -> str:
    """Right-aligned columns, one line per row."""
    widths = [
        max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(header)
    ]
    return "\n".join(
        "  ".join(v.rjust(w) for v, w in zip(line, widths, strict=True)) for line in [header, *rows]
    )


def write_csv(path: Path, header: list[str], rows: list[list[str]]) -> Path:
    """The table as a CSV file, written whole or not at all."""
    with atomic_output(path) as temp, open(temp, "w") as out:
        out.write(",".join(header) + "\n")
        out.writelines(",".join(r) + "\n" for r in rows)
    return path
