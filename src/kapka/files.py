"""Safe output files, shared by the recording tools and the exporters."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path


@contextlib.contextmanager
def atomic_output(path: Path) -> Iterator[Path]:
    """A temporary name next to ``path`` that becomes ``path`` only when the block succeeds:
    an interrupted write never leaves a truncated file under the final name."""
    temp = path.with_name(f".{path.stem}.partial{path.suffix}")
    try:
        yield temp
        os.replace(temp, path)
    finally:
        temp.unlink(missing_ok=True)
