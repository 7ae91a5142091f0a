"""Shared by the browser tests: Playwright driving Debian's Chromium (headless) against
``kapka gui`` / ``kapka play`` started on a free port."""

import os
import re
import socket
import subprocess
import sys
import threading
from io import BytesIO
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from kapka.gui.browser import CHROMIUM, HEADLESS_FLAGS

needs_chromium = pytest.mark.skipif(not Path(CHROMIUM).exists(), reason="needs Debian's chromium")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def serve(tmp_path):
    """Start ``kapka <command> ...`` on a free port; yields a function returning the URL."""
    processes = []

    def start(*args):
        port = free_port()
        proc = subprocess.Popen(
            [sys.executable, "-m", "kapka", *args, "--port", str(port)],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            cwd=tmp_path,
        )
        processes.append(proc)
        for line in proc.stdout:
            if line.startswith("kapka GUI: open "):
                # keep reading what it prints, so that a full pipe never blocks the server
                threading.Thread(target=proc.stdout.read, daemon=True).start()
                return line.split()[3]
        raise AssertionError("the GUI did not start")

    yield start
    for proc in processes:
        proc.terminate()
        proc.wait(timeout=20)


@pytest.fixture
def page():
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=list(HEADLESS_FLAGS))
        page = browser.new_page(viewport={"width": 1280, "height": 800})
        errors = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        yield page
        browser.close()
        assert not errors, errors


def open_gui(page, url):
    page.goto(url)
    page.get_by_text("Connected").or_(page.get_by_text("kapka")).first.wait_for()
    page.wait_for_timeout(1500)


def quiet(page) -> None:
    """No notification, open list or tooltip in the next picture."""
    page.keyboard.press("Escape")
    page.mouse.move(5, 400)
    close = page.locator(".mantine-Notification-closeButton")
    if close.count():
        close.first.click()
    page.wait_for_timeout(500)


def picture(page, name: str | None = None) -> np.ndarray:
    """A screenshot as an (h, w, 3) int array; saved as NAME.png in $KAPKA_SCREENSHOTS."""
    folder = os.environ.get("KAPKA_SCREENSHOTS")
    path = str(Path(folder) / f"{name}.png") if folder and name else None
    png = page.screenshot(path=path)
    return np.asarray(Image.open(BytesIO(png)).convert("RGB")).astype(int)


def panel_left(page) -> int:
    """The x of the control panel's left edge (docked on the right)."""
    return int(page.get_by_role("tab").first.bounding_box()["x"]) - 12


def coloured(image: np.ndarray) -> np.ndarray:
    """Where a picture shows colour (particles), not white, grey or black."""
    return (image.max(axis=2) - image.min(axis=2)) > 60


def grey_lines(image: np.ndarray) -> np.ndarray:
    """Where a picture shows the container's grey edges."""
    grey = image.max(axis=2) - image.min(axis=2) < 10
    return grey & (image.mean(axis=2) > 50) & (image.mean(axis=2) < 170)


def view_is_not_blank(page, name: str) -> None:
    """Screenshot; the 3D view (left of the panel) must show coloured particles."""
    quiet(page)
    image = picture(page, name)
    view = image[150:, 320 : panel_left(page)]  # below the notification, left of the panel
    share = coloured(view).mean()
    assert share > 0.005, f"3D view looks blank ({share:.4f} coloured)"


def field(page, label: str):
    """The input a label names."""
    return page.get_by_label(label, exact=True)


def frame_number(page) -> int:
    text = page.get_by_text(re.compile(r"^Frame \d+ / \d+")).first.inner_text()
    return int(re.match(r"Frame (\d+)", text).group(1))


def settled_frame_number(page, within_ms: int = 20_000) -> int:
    """The frame number once two readings 300 ms apart agree: the page shows a pause a
    moment after the click (under load it still showed a frame from before the pause)."""
    last = frame_number(page)
    for _ in range(within_ms // 300):
        page.wait_for_timeout(300)
        now = frame_number(page)
        if now == last:
            return now
        last = now
    raise AssertionError(f"the frame number did not settle within {within_ms} ms")
