"""Wavefront OBJ meshes (text): vertices, vertex normals and triangles, one file per frame.

Every 3D program imports OBJ (Blender: File > Import > Wavefront (.obj)); it has no point
attributes, so particles go to PLY instead.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..files import atomic_output


def write_obj(path: Path, vertices: np.ndarray, triangles: np.ndarray, normals: np.ndarray):
    """Write one triangle mesh; faces reference vertex and normal by the same 1-based index."""
    face = np.repeat(np.asarray(triangles, np.int64) + 1, 2, axis=1)
    text = "".join(
        [
            "# written by kapka\n",
            _lines("v %.7g %.7g %.7g\n", vertices),
            _lines("vn %.5g %.5g %.5g\n", normals),
            _lines("f %d//%d %d//%d %d//%d\n", face),
        ]
    )
    with atomic_output(path) as temp:
        temp.write_text(text)


def _lines(template: str, rows: np.ndarray) -> str:
    """``template`` filled with each row (one formatting call: savetxt's per-row loop is 4x
    slower)."""
    return (template * len(rows)) % tuple(np.asarray(rows).ravel().tolist())
