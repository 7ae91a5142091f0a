"""GUI playback benchmark: ``python bench/gui_playback.py [--particles 30000 100000]``.

For each particle count it simulates a short dam break (60 frames per simulated second), serves
it with ``kapka play`` and plays it at 1x, looping, in headless Chromium (Debian's, software
WebGL), counting the frames whose points reach the page over the websocket. Prints the median
view updates per second over one-second windows against the recording's 60 frames per second,
and a sanity line per recording (frames, particles, largest speed).
"""

from __future__ import annotations

import argparse
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

import kapka
from kapka.bench import radius_for
from kapka.gui.browser import CHROMIUM, HEADLESS_FLAGS

RATE = 60.0  # recorded frames per simulated second


def recording(folder: Path, particles: int) -> Path:
    """A dam break of about ``particles`` particles, 0.25 s at RATE frames per second."""
    path = folder / f"dam_break_{particles}.nk"
    overrides = {
        "fluid.particle_radius": radius_for(particles),
        "simulation.duration": 0.25,
        "simulation.output_rate": RATE,
    }
    kapka.simulate(kapka.load_scene("dam_break", overrides), path)
    with kapka.Recording.open(path) as rec:
        last = rec.frame(-1)
        speed = float(np.linalg.norm(last.velocity, axis=1).max())
        print(
            f"  sanity: {rec.frame_count} frames, {len(last.position):,} particles, "
            f"largest speed {speed:.2f} m/s at t = {last.time:.3f} s"
        )
    return path


def updates_per_second(path: Path, seconds: float) -> list[float]:
    """View updates per second in each one-second window of ``seconds`` of looped play."""
    from playwright.sync_api import sync_playwright

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    server = subprocess.Popen(
        [sys.executable, "-m", "kapka", "play", str(path), "--port", str(port)],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    for line in server.stdout:
        if line.startswith("kapka GUI: open"):
            threading.Thread(target=server.stdout.read, daemon=True).start()
            break
    with kapka.Recording.open(path) as rec:
        points = len(rec.frame(0).position) * 6  # float16 positions
    arrivals: list[float] = []
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=list(HEADLESS_FLAGS))
            page = browser.new_page(viewport={"width": 1280, "height": 800})
            page.on(
                "websocket",
                lambda ws: ws.on(
                    "framereceived",
                    lambda payload: len(payload) > points and arrivals.append(time.monotonic()),
                ),
            )
            page.goto(f"http://127.0.0.1:{port}")
            page.get_by_text("Frame 0 /").first.wait_for(timeout=60_000)
            page.get_by_label("Loop", exact=True).check()
            page.wait_for_timeout(1000)
            arrivals.clear()
            started = time.monotonic()
            page.get_by_role("button", name="Play/Pause", exact=True).click()
            page.wait_for_timeout(seconds * 1000)
            browser.close()
    finally:
        server.terminate()
        server.wait(timeout=20)
    windows = np.floor(np.array(arrivals) - started).astype(int)
    return [float(np.sum(windows == k)) for k in range(1, int(seconds))]  # skip the first


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--particles", type=int, nargs="+", default=[30_000, 100_000])
    parser.add_argument("--seconds", type=float, default=8.0, help="seconds played per count")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        for particles in args.particles:
            print(f"{particles:,} particles: simulating the recording ...", flush=True)
            path = recording(Path(folder), particles)
            rates = updates_per_second(path, args.seconds)
            print(
                f"  1x playback: median {statistics.median(rates):.1f} view updates/s "
                f"(windows {min(rates):.0f}-{max(rates):.0f}) of {RATE:.0f} recorded frames/s"
            )


if __name__ == "__main__":
    main()
