"""Shared helpers: small scenes that run in a second or two."""

import pytest

import kapka

TINY = {"simulation.duration": 0.1, "blocks.0.count": [6, 6, 6]}


@pytest.fixture
def tiny_cube():
    """The seed's cube scene shortened to 0.1 s and 6^3 particles."""
    return kapka.load_scene("cube", TINY)
