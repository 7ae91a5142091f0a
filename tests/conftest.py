"""Shared helpers: small scenes that run in a second or two."""

import os

# The GPU tests (test_gpu.py) run numba-cuda's CUDA simulator unless told otherwise
# (NUMBA_ENABLE_CUDASIM=0 on a machine with a GPU); it must be chosen before numba loads.
os.environ.setdefault("NUMBA_ENABLE_CUDASIM", "1")

import pytest  # noqa: E402

import kapka  # noqa: E402

TINY = {"simulation.duration": 0.1, "blocks.0.count": [6, 6, 6]}


@pytest.fixture
def tiny_cube():
    """The seed's cube scene shortened to 0.1 s and 6^3 particles."""
    return kapka.load_scene("cube", TINY)
