"""Shared helpers: small scenes that run in a second or two."""

import os

# The GPU tests (test_gpu.py) run numba-cuda's CUDA simulator unless told otherwise
# (NUMBA_ENABLE_CUDASIM=0 on a machine with a GPU); it must be chosen before numba loads.
os.environ.setdefault("NUMBA_ENABLE_CUDASIM", "1")
# pytest-xdist runs the test files in two worker processes (pyproject's addopts), each with
# one Numba thread: Numba's OpenMP threads spin while they wait, and two pools of two threads
# on two cores slowed parallel loops several times over. Much of the suite is one thread
# anyway (compiling, the browser, the command line's start-ups): 44 min serially, 32 min so.
if "PYTEST_XDIST_WORKER" in os.environ:
    os.environ["NUMBA_NUM_THREADS"] = "1"

import pytest  # noqa: E402

import kapka  # noqa: E402

TINY = {"simulation.duration": 0.1, "blocks.0.count": [6, 6, 6]}


def pytest_collection_modifyitems(items):
    """The files with slow tests first, the quick validation (11 minutes) before all: the
    workers take the files in this order (--no-loadscope-reorder), so the longest start first
    instead of leaving one worker running it alone at the end."""
    items.sort(
        key=lambda item: (
            item.get_closest_marker("slow") is None,
            "quick_validation" not in item.name,
        )
    )


@pytest.fixture
def tiny_cube():
    """The seed's cube scene shortened to 0.1 s and 6^3 particles."""
    return kapka.load_scene("cube", TINY)
