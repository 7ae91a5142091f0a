"""The Edit scene folder: the scene's fluid blocks, obstacles and bodies as numbers in the
panel and as handles in the 3D view.

The editor keeps the scene's three lists as TOML data; an edited list goes to the run as one
``--set blocks=[...]`` override, so that Start, the validator and Save see the same scene as
``kapka simulate SCENE --set ...`` would. The chosen box has one handle: at its centre it moves
the box, at its upper corner it resizes it (a body's sets its size about its centre).
"""

from __future__ import annotations

import copy
import json
from collections.abc import Callable

import numpy as np
import viser

from ..geometry import to_3d
from ..scene import Scene
from .view import box_edges

KINDS = {"blocks": "Fluid block", "obstacles": "Obstacle", "bodies": "Body"}
NEW_SIZE = 0.2  # a new item's size as a share of the container's
NONE = "(none)"


def toml_inline(value) -> str:
    """``value`` (numbers, strings, lists, tables) as one TOML value, e.g. for ``--set``."""
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {toml_inline(v)}" for k, v in value.items()) + "}"
    if isinstance(value, list | tuple):
        return "[" + ", ".join(toml_inline(v) for v in value) + "]"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)  # a TOML basic string
    return repr(value)


def corners(kind: str, item: dict, scene: Scene) -> tuple[np.ndarray, np.ndarray] | None:
    """An editable item's box (lower, upper) in the scene's dimension; None for a mesh."""
    if item.get("mesh"):
        return None
    if kind == "bodies":
        centre, size = np.asarray(item["centre"], float), np.asarray(item["size"], float)
        if item.get("shape", "box") != "box":
            size = np.full(scene.dimension, size[0])
        return centre - size / 2, centre + size / 2
    if kind == "blocks" and item.get("max") is None:
        lower = np.asarray(item["min"], float)
        return lower, lower + np.asarray(item["count"], float) * scene.spacing
    return np.asarray(item["min"], float), np.asarray(item["max"], float)


def placed(kind: str, item: dict, lower, upper, digits: int = 4) -> dict:
    """``item`` moved or resized to the box (lower, upper), rounded to ``digits`` decimals."""
    item = dict(item)
    lower, upper = ([round(float(v), digits) for v in corner] for corner in (lower, upper))
    if kind == "bodies":
        item["centre"] = [(lo + hi) / 2 for lo, hi in zip(lower, upper, strict=True)]
        sides = [hi - lo for lo, hi in zip(lower, upper, strict=True)]
        item["size"] = sides if item.get("shape", "box") == "box" else [max(sides)]
        return item
    item["min"], item["max"] = lower, upper
    item.pop("count", None)
    return item


def new_item(kind: str, scene: Scene) -> dict:
    """A box NEW_SIZE of the container: a block high up, an obstacle on the floor, a body in
    the middle."""
    lower, upper = np.asarray(scene.container.min, float), np.asarray(scene.container.max, float)
    size = NEW_SIZE * (upper - lower)
    centre = (lower + upper) / 2
    centre[1] = {"blocks": upper[1] - size[1], "obstacles": lower[1] + size[1] / 2}.get(
        kind, centre[1]
    )
    item = {"bodies": {"shape": "box", "density": 500.0}}.get(kind, {})
    return placed(kind, item, centre - size / 2, centre + size / 2)


class SceneEditor:
    """Numbers and handles for the boxes of one scene; ``on_change`` hears every edit."""

    def __init__(self, server: viser.ViserServer, on_change: Callable[[], None]):
        self.server, self.on_change = server, on_change
        self.scene: Scene | None = None
        self.lists: dict[str, list[dict]] = {kind: [] for kind in KINDS}
        self.edited: set[str] = set()
        self._handle = None  # the chosen box's transform handle in the view
        self._shown = True  # the Simulate tab has the view
        self._filling = False
        gui = server.gui
        self.choice = gui.add_dropdown(
            "Item", [NONE], hint="The box to move or resize: its handles show in the view"
        )
        self.lower3 = gui.add_vector3("Lower x, y, z [m]", (0.0, 0.0, 0.0), step=0.001)
        self.upper3 = gui.add_vector3("Upper x, y, z [m]", (0.0, 0.0, 0.0), step=0.001)
        self.lower2 = gui.add_vector2("Lower x, y [m]", (0.0, 0.0), step=0.001)
        self.upper2 = gui.add_vector2("Upper x, y [m]", (0.0, 0.0), step=0.001)
        self.handle = gui.add_dropdown(
            "Handle", ("move", "resize"), hint="What dragging the handle's arrows does"
        )
        self.note = gui.add_markdown("")
        self.adders = gui.add_button_group(
            "Add", [KINDS[k] for k in KINDS], hint="A new box in the container"
        )
        self.remove = gui.add_button("Remove item", icon=viser.Icon.TRASH, color="gray")
        self.choice.on_update(lambda _: self._chosen())
        self.handle.on_update(lambda _: self._chosen())
        for field in (self.lower3, self.upper3, self.lower2, self.upper2):
            field.on_update(lambda _: self._typed())
        self.adders.on_click(lambda event: self.add(_kind_of(event.target.value)))
        self.remove.on_click(lambda _: self.remove_chosen())

    # ------------------------------------------------------------------ the scene

    def load(self, scene: Scene) -> None:
        """Start editing ``scene`` (a newly chosen scene: nothing edited yet)."""
        data = scene.to_dict()
        self.lists = {kind: copy.deepcopy(data.get(kind, [])) for kind in KINDS}
        self.edited = set()
        self.scene = scene
        self._refresh_choices()

    def overrides(self) -> list[str]:
        """The edited lists as ``--set`` arguments."""
        return [f"{kind}={toml_inline(self.lists[kind])}" for kind in KINDS if kind in self.edited]

    def _labels(self) -> list[tuple[str, str, int]]:
        return [
            (f"{KINDS[kind]} {k + 1}" + (" (mesh)" if item.get("mesh") else ""), kind, k)
            for kind in KINDS
            for k, item in enumerate(self.lists[kind])
        ]

    def _refresh_choices(self, select: str | None = None) -> None:
        labels = [label for label, _, _ in self._labels()]
        self._filling = True
        try:
            self.choice.options = [NONE, *labels]
            self.choice.value = select if select in labels else NONE
        finally:
            self._filling = False
        self._chosen()

    def chosen(self) -> tuple[str, int] | None:
        for label, kind, k in self._labels():
            if label == self.choice.value:
                return kind, k
        return None

    # ------------------------------------------------------------------ editing

    def add(self, kind: str) -> None:
        if self.scene is None:
            return
        self.lists[kind].append(new_item(kind, self.scene))
        self.edited.add(kind)
        self._refresh_choices(select=f"{KINDS[kind]} {len(self.lists[kind])}")
        self.on_change()

    def remove_chosen(self) -> None:
        picked = self.chosen()
        if picked is None:
            return
        kind, k = picked
        del self.lists[kind][k]
        self.edited.add(kind)
        self._refresh_choices()
        self.on_change()

    def set_box(self, kind: str, k: int, lower, upper) -> None:
        """Move or resize item ``k`` of ``kind`` to the box (lower, upper)."""
        d, size = self.scene.dimension, np.ptp([self.scene.container.min, self.scene.container.max])
        digits = max(4, 4 - int(np.floor(np.log10(size))))  # 1e-4 of the container or finer
        self.lists[kind][k] = placed(kind, self.lists[kind][k], lower[:d], upper[:d], digits)
        self.edited.add(kind)
        self._chosen()
        self.on_change()

    def show_handle(self, shown: bool) -> None:
        """Show the chosen box's outline and handle, or hide them (the player has the view)."""
        self._shown = shown
        self._chosen()

    def _chosen(self) -> None:
        """Show the chosen item's corners in the fields and its handles in the view."""
        if self._filling:
            return
        if self._handle is not None:
            self._handle.remove()
            self._handle = None
        picked = self.chosen()
        box = None
        if picked is not None and self.scene is not None:
            box = corners(picked[0], self.lists[picked[0]][picked[1]], self.scene)
        three = self.scene is not None and self.scene.dimension == 3
        for field in (self.lower3, self.upper3):
            field.visible = three
        for field in (self.lower2, self.upper2):
            field.visible = not three
        self.note.content = (
            "A mesh is placed by its `scale`, `rotate` and `translate` in the scene's TOML."
            if picked is not None and box is None
            else ""
        )
        self.remove.disabled = picked is None
        if box is None or not self._shown:
            self.server.scene.remove_by_name("/editing")
            return
        self._filling = True
        try:
            lower, upper = (self.lower3, self.upper3) if three else (self.lower2, self.upper2)
            lower.value, upper.value = tuple(box[0]), tuple(box[1])
        finally:
            self._filling = False
        self._draw(box)
        self._add_handle(*picked, box)

    def _typed(self) -> None:
        picked = self.chosen()
        if self._filling or picked is None:
            return
        three = self.scene.dimension == 3
        lower, upper = (self.lower3, self.upper3) if three else (self.lower2, self.upper2)
        self.set_box(*picked, np.asarray(lower.value), np.asarray(upper.value))

    def _draw(self, box) -> None:
        """The chosen box's outline in orange."""
        self.server.scene.add_line_segments(
            "/editing", box_edges(*box), colors=(230, 120, 20), line_width=3.0
        )

    def _add_handle(self, kind: str, k: int, box) -> None:
        lower, upper = (np.asarray(v, float) for v in box)
        d = self.scene.dimension
        size = float(np.max(np.asarray(self.scene.container.max) - self.scene.container.min))
        role = self.handle.value
        self._handle = self.server.scene.add_transform_controls(
            "/handle",
            scale=0.25 * size,
            disable_rotations=True,
            disable_sliders=True,
            active_axes=(True, True, d == 3),
            depth_test=False,
            position=tuple(to_3d((lower + upper) / 2 if role == "move" else upper)),
        )
        self._handle.on_update(self._dragged(role, kind, k, lower, upper))

    def _dragged(self, role: str, kind: str, k: int, lower, upper):
        d = self.scene.dimension

        def on_update(event) -> None:
            at = np.asarray(event.target.position, float)[:d]
            if role == "move":
                shift = at - (lower + upper) / 2
                box = (lower + shift, upper + shift)
            elif kind == "bodies":  # the corner sets the size about the centre
                centre = (lower + upper) / 2
                half = np.maximum(np.abs(at - centre), 1e-3)
                box = (centre - half, centre + half)
            else:
                box = (lower, np.maximum(at, lower + 1e-3))
            if event.phase == "end":
                self.set_box(kind, k, *box)
            else:
                self._draw(box)

        return on_update


def _kind_of(label: str) -> str:
    return next(kind for kind, title in KINDS.items() if title == label)
