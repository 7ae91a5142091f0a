"""Declared settings: a dataclass field with its unit, range and one-line description.

The scene schema, the command line, the GUI form and the manual all read these declarations,
so a solver or boundary module declares its options once, next to the code they configure.
"""

from __future__ import annotations

from dataclasses import field
from typing import Any


def setting(
    default: Any,
    unit: str,
    doc: str,
    *,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
    choices: tuple = (),
) -> Any:
    """A dataclass field whose metadata the schema reads (``low_open``: must exceed low)."""
    meta = {
        "unit": unit,
        "doc": doc,
        "low": low,
        "high": high,
        "low_open": low_open,
        "choices": choices,
    }
    if isinstance(default, list):
        return field(default_factory=lambda: list(default), metadata=meta)
    return field(default=default, metadata=meta)
