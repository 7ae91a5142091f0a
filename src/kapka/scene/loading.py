"""Loading scenes: a built-in name or a TOML file, ``--set`` overrides, then validation.

A bad scene raises :class:`SceneError` whose message is one line naming the file and the
field. The built-in scenes are the TOML files of the package folder ``kapka/scenes``.
"""

from __future__ import annotations

import dataclasses
import math
import os
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any, get_args, get_origin, get_type_hints

from ..meshes import resolve
from .schema import Scene, SceneError, solver_sections
from .validation import check_scene

BUILTIN_FOLDER = resources.files("kapka.scenes")


def builtin_scenes() -> list[str]:
    """Names of the built-in scenes, sorted."""
    return sorted(p.name[:-5] for p in BUILTIN_FOLDER.iterdir() if p.name.endswith(".toml"))


def builtin_scene_text(name: str) -> str:
    """The TOML text of a built-in scene (with its comments)."""
    names = builtin_scenes()
    if name not in names:
        raise SceneError(
            f"unknown scene '{name}': built-in scenes are {', '.join(names)}"
            " (or give a path to a .toml file)"
        )
    return BUILTIN_FOLDER.joinpath(f"{name}.toml").read_text()


def load_scene(
    source: str | os.PathLike = "cube", overrides: dict | list[str] | None = None
) -> Scene:
    """Load a built-in scene by name or a TOML file by path, apply overrides and validate.

    ``overrides`` maps dotted keys to values (``{"fluid.viscosity": 0.5}``) or is a list of
    ``KEY=VALUE`` strings as given to ``--set`` (values in TOML syntax).
    """
    text, label = _read_source(source)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"{label}: not valid TOML: {exc}") from None
    for key, value in parse_overrides(overrides, label):
        _set_dotted(data, key, value, label)
    path = Path(source)
    return scene_from_dict(data, label, path.parent if path.suffix == ".toml" else None)


def scene_from_dict(data: dict, label: str = "<scene>", folder: Path | None = None) -> Scene:
    """The scene of TOML data, checked; its mesh files are found relative to ``folder``."""
    scene = _build(Scene, data, label, "")
    scene.source = label
    for _, item, _ in scene.mesh_items():
        item.mesh = resolve(item.mesh, folder)
    check_scene(scene, label)
    return scene


def _read_source(source: str | os.PathLike) -> tuple[str, str]:
    path = Path(source)
    if isinstance(source, str) and source in builtin_scenes() and not path.exists():
        return builtin_scene_text(source), f"scene '{source}'"
    if path.suffix == ".toml" or path.exists():
        try:
            return path.read_text(), str(path)
        except FileNotFoundError:
            raise SceneError(f"{path}: no such scene file") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise SceneError(f"{path}: cannot read scene file: {exc}") from None
    return builtin_scene_text(str(source)), str(source)


def parse_overrides(overrides, label) -> list[tuple[str, Any]]:
    """(dotted key, value) pairs of a dict or of ``KEY=VALUE`` strings (TOML values)."""
    if not overrides:
        return []
    if isinstance(overrides, dict):
        return list(overrides.items())
    parsed = []
    for item in overrides:
        key, sep, raw = item.partition("=")
        if not sep or not key.strip():
            raise SceneError(f"--set {item!r}: expected KEY=VALUE, e.g. fluid.viscosity=0.5")
        try:
            value = tomllib.loads(f"v = {raw.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            value = raw.strip()  # a bare word such as tait is taken as a string
        parsed.append((key.strip(), value))
    return parsed


def _set_dotted(data: dict, key: str, value: Any, label: str) -> None:
    parts = key.split(".")
    node: Any = data
    for depth, part in enumerate(parts[:-1]):
        if isinstance(node, list):
            node = _list_item(node, part, key, label)
        else:
            lists = ("blocks", "obstacles", "probes", "bodies", "inlets", "outlets")
            node = node.setdefault(part, [] if part in lists else {})
        if not isinstance(node, dict | list):
            raise SceneError(
                f"{label}: --set {key}: '{'.'.join(parts[: depth + 1])}' is not a table"
            )
    if isinstance(node, list):
        index = _list_index(node, parts[-1], key, label)
        node[index] = value
    else:
        node[parts[-1]] = value


def _list_index(node: list, part: str, key: str, label: str) -> int:
    if not part.isdigit() or int(part) >= len(node):
        raise SceneError(f"{label}: --set {key}: '{part}' is not an index below {len(node)}")
    return int(part)


def _list_item(node: list, part: str, key: str, label: str) -> Any:
    return node[_list_index(node, part, key, label)]


def _build(cls, data: Any, label: str, prefix: str):
    if not isinstance(data, dict):
        raise SceneError(f"{label}: {prefix.rstrip('.') or 'scene'}: expected a table")
    hints = get_type_hints(cls)
    sections = solver_sections() if cls is Scene else {}
    names = {f.name for f in dataclasses.fields(cls) if f.name not in ("source", "solvers")}
    for key in data:
        if key not in names and key not in sections:
            known = ", ".join(sorted(names | set(sections)))
            raise SceneError(f"{label}: {prefix}{key}: unknown key (known: {known})")
    values = {}
    for f in dataclasses.fields(cls):
        if f.name in data:
            values[f.name] = _convert(hints[f.name], data[f.name], f, label, prefix + f.name)
    built = cls(**values)
    for name, section in sections.items():
        if name in data:
            built.solvers[name] = _build(section, data[name], label, name + ".")
    return built


def _convert(hint, value, f, label: str, where: str):
    origin = get_origin(hint)
    args = [a for a in get_args(hint) if a is not type(None)]
    if origin is not None and type(None) in get_args(hint):  # Optional[X]
        hint, origin = args[0], get_origin(args[0])
        args = list(get_args(hint))
    elif origin is not None and origin is not list:  # X | list[X]: the list for a list
        hint = next(a for a in args if (get_origin(a) is list) == isinstance(value, list))
        origin, args = get_origin(hint), list(get_args(hint))
    if dataclasses.is_dataclass(hint):
        return _build(hint, value, label, where + ".")
    if origin is list:
        if not isinstance(value, list):
            raise SceneError(f"{label}: {where}: expected a list, got {_kind(value)}")
        item = args[0]
        if dataclasses.is_dataclass(item):
            return [_build(item, v, label, f"{where}.{i}.") for i, v in enumerate(value)]
        return [_scalar(item, v, f, label, f"{where}[{i}]") for i, v in enumerate(value)]
    return _scalar(hint, value, f, label, where)


def _scalar(hint, value, f, label: str, where: str):
    if hint is float and isinstance(value, int | float) and not isinstance(value, bool):
        value = float(value)
    elif hint is int and isinstance(value, float) and value.is_integer():
        value = int(value)
    if not isinstance(value, hint) or (hint is not bool and isinstance(value, bool)):
        raise SceneError(f"{label}: {where}: expected {hint.__name__}, got {_kind(value)}")
    meta = f.metadata
    if meta.get("choices") and value not in meta["choices"]:
        options = ", ".join(str(c) for c in meta["choices"])
        raise SceneError(f"{label}: {where}: {value!r} is not one of {options}")
    if isinstance(value, int | float):
        if not math.isfinite(value):
            raise SceneError(f"{label}: {where}: must be a finite number")
        low, high = meta.get("low"), meta.get("high")
        if low is not None and (value < low or (meta.get("low_open") and value == low)):
            relation = "greater than" if meta.get("low_open") else "at least"
            what = "positive" if low == 0 and meta.get("low_open") else f"{relation} {low:g}"
            raise SceneError(f"{label}: {where}: must be {what}, got {value:g}")
        if high is not None and value > high:
            raise SceneError(f"{label}: {where}: must be at most {high:g}, got {value:g}")
    return value


def _kind(value) -> str:
    return {bool: "a boolean", str: "a string", list: "a list", dict: "a table"}.get(
        type(value), type(value).__name__
    )
