"""Render benchmark: ``python bench/render.py [RECORDING] [--frames 8] [--width W --height H]``.

Prints the median seconds per frame of ``kapka render`` on a recording (default: a 100k-particle
dam break simulated first, about two minutes), split into reading, drawing and encoding, and
of the surface reconstruction and surface rendering; as the baseline, in the same run, VTK's
default window (8x multisampling), which kapka turns off for the software rasteriser.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import kapka
from kapka.bench import radius_for
from kapka.export.frames import read_particles
from kapka.export.render import Renderer, View, render_movie
from kapka.export.surface import SurfaceOptions, reconstruct
from kapka.recording import Recording


def median_seconds(function, repeats: int) -> float:
    times = []
    for i in range(repeats):
        started = time.perf_counter()
        function(i)
        times.append(time.perf_counter() - started)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("recording", nargs="?", help=".nk file (default: simulate a dam break)")
    parser.add_argument("--particles", type=int, default=100_000)
    parser.add_argument("--frames", type=int, default=8, help="frames timed per figure")
    parser.add_argument("--width", type=int, default=1280)
    parser.add_argument("--height", type=int, default=720)
    args = parser.parse_args()
    folder = Path(tempfile.mkdtemp(prefix="kapka-render-bench-"))
    path = Path(args.recording) if args.recording else folder / "dam_break.nk"
    if not args.recording:
        scene = kapka.load_scene(
            "dam_break",
            {
                "fluid.particle_radius": radius_for(args.particles),
                "simulation.duration": 0.35,
                "simulation.output_rate": 40.0,
            },
        )
        print(f"simulating {scene.name} ({args.particles:,} particles, 0.35 s) ...", flush=True)
        kapka.simulate(scene, path)
    with Recording.open(path) as rec:
        count = len(rec)
        frames = [count - 1 - (i % count) for i in range(args.frames)]  # the latest: in motion
        n = rec.frame(frames[0]).position.shape[0]
        print(f"{path}: {n:,} particles, {args.width}x{args.height}, medians of {args.frames}")
        view = View(width=args.width, height=args.height)

        read = median_seconds(lambda i: read_particles(rec, frames[i]), args.frames)
        renderer = Renderer(rec, view)
        renderer.render(frames[0])  # shaders compile on the first frame
        draw = median_seconds(lambda i: renderer.render(frames[i]), args.frames)
        renderer.window.SetMultiSamples(8)  # VTK's default
        renderer.render(frames[0])
        default = median_seconds(lambda i: renderer.render(frames[i]), args.frames)
        renderer.close()

        movie = folder / "movie.mp4"
        selection = range(count)[-args.frames :]
        started = time.perf_counter()
        render_movie(rec, movie, selection, view, force=True)
        movie_seconds = (time.perf_counter() - started) / len(selection)

        radius = rec.scene.spacing / 2
        positions = [read_particles(rec, i).position for i in frames]
        options = SurfaceOptions()
        surface = median_seconds(lambda i: reconstruct(positions[i], radius, options), 3)
        mesh = reconstruct(positions[0], radius, options)
        surface_renderer = Renderer(rec, View(width=args.width, height=args.height, surface=True))
        surface_renderer.render(frames[0])
        surface_frame = median_seconds(lambda i: surface_renderer.render(frames[i]), 3)
        surface_renderer.close()

    rows = [
        ("read a frame (HDF5)", read),
        ("draw + read back, kapka (no multisampling)", draw),
        ("draw + read back, VTK default (8x multisampling)", default),
        ("movie, whole pipeline per frame (read, draw, encode)", movie_seconds),
        (f"surface reconstruction ({len(mesh.triangles):,} triangles)", surface),
        ("surface movie frame (reconstruct + draw)", surface_frame),
    ]
    for label, seconds in rows:
        print(f"  {label:<58} {1000 * seconds:8.1f} ms  {1 / seconds:6.2f} frames/s")
    print(f"  kapka vs VTK default: {default / draw:.1f}x faster drawing")
    print(f"  movie: {movie.stat().st_size / 1e6:.1f} MB for {len(selection)} frames")


if __name__ == "__main__":
    main()
