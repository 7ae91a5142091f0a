"""Scenes: the schema of a simulation (schema), loading from TOML (loading), checks
(validation)."""

from .loading import builtin_scene_text, builtin_scenes, load_scene, scene_from_dict
from .schema import FieldInfo, Scene, SceneError, schema

__all__ = [
    "FieldInfo",
    "Scene",
    "SceneError",
    "builtin_scene_text",
    "builtin_scenes",
    "load_scene",
    "scene_from_dict",
    "schema",
]
