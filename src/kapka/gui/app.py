"""The browser GUI: a viser server with a Simulate tab and a Play tab over one 3D view."""

from __future__ import annotations

import time
from pathlib import Path

import viser

from .browser import Browser
from .play_tab import PlayTab
from .simulate_tab import SimulateTab
from .view import FluidView


class App:
    """The whole GUI; ``play_first`` puts the Play tab first (``kapka play``)."""

    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int = 8080,
        directory: Path = Path("."),
        play_file: Path | None = None,
        play_first: bool = False,
    ):
        self.directory = Path(directory).resolve()
        self.server = viser.ViserServer(host=host, port=port, label="kapka", verbose=False)
        self.server.scene.set_up_direction("+y")
        # docked, the panel takes its own strip: the 3D view (and the camera's aim) is the rest
        self.server.gui.main_panel.dock_right()
        self.browser = Browser(self.server.gui)
        self.view = FluidView(self.server)
        tabs = self.server.gui.add_tab_group()
        order = ("play", "simulate") if play_first else ("simulate", "play")
        for name in order:
            with tabs.add_tab(name.capitalize()):
                if name == "play":
                    self.play = PlayTab(self.server, self.view, self.directory)
                else:
                    self.simulate = SimulateTab(
                        self.server,
                        self.view,
                        self.directory,
                        open_in_player=self._open_in_player,
                        finished=lambda path: self.play.update_list(),
                        release=lambda path: self.play.let_go(path),
                    )
        self.server.on_client_connect(self.view.aim)
        self.play.update_list(select=play_file, claim=play_first)
        self.url = f"http://{host}:{self.server.get_port()}"

    def _open_in_player(self, path: Path) -> None:
        self.play.open(path)
        self.browser.show_tab("Play")

    def serve_forever(self) -> None:
        try:
            while True:
                time.sleep(1.0)
        finally:
            job = self.simulate.job
            if job is not None and job.running:
                job.stop()
            self.server.stop()
