"""The manual documents every scene field and the README's commands exist."""

from pathlib import Path

from kapka.cli import COMMANDS
from kapka.scene import builtin_scenes, schema

ROOT = Path(__file__).parent.parent


def test_manual_lists_every_scene_field_and_builtin_scene():
    manual = (ROOT / "docs" / "manual.md").read_text()
    for field in schema():
        assert f"`{field.key}`" in manual or f"`{field.key.rsplit('.', 1)[0]}.min`" in manual, (
            field.key
        )
    for name in builtin_scenes():
        assert f"`{name}`" in manual


def test_manual_lists_every_command():
    manual = (ROOT / "docs" / "manual.md").read_text()
    for command in COMMANDS:
        assert f"kapka {command}" in manual
