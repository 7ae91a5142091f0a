"""The ``kapka`` command line: a thin shell over the Python API.

Every user error ends as one line on stderr and a non-zero exit code, never a traceback:
2 for bad input (scene, file, option), 3 for a simulation that became unstable, 130 for Ctrl-C.
"""

from __future__ import annotations

import argparse
import functools
import json
import signal
import sys
import time
import tomllib
from pathlib import Path

EXIT_INPUT = 2
EXIT_BLOWUP = 3
EXIT_INTERRUPTED = 130


class UserError(Exception):
    """An error the user can fix; printed as one line."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line instead of usage + message
        raise UserError(f"{message} (see '{self.prog} --help')")


def build_parser() -> argparse.ArgumentParser:
    from . import __version__

    parser = _Parser(
        prog="kapka",
        description="kapka: a fast SPH fluid simulator. Simulate a "
        "scene, record it to an .nk file, inspect and replay it.",
    )
    parser.add_argument("--version", action="version", version=f"kapka {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    sim = sub.add_parser(
        "simulate",
        help="run a scene and record it",
        description="Run a scene (a built-in name or a TOML file) and record "
        "every output frame into an .nk file.",
    )
    sim.add_argument(
        "scene",
        nargs="?",
        help="built-in scene name or path to a .toml file (default: cube)",
    )
    sim.add_argument(
        "-o",
        "--output",
        help="recording to write (default: simulation.nk)",
    )
    sim.add_argument(
        "--resume",
        metavar="FILE",
        help="go on with a stopped, failed or killed recording from its last intact frame, "
        "appending to it (its scene; only --set simulation.duration may change)",
    )
    sim.add_argument(
        "--from",
        dest="branch_from",
        metavar="FILE",
        help="start from a frame of this recording instead of the scene's blocks",
    )
    sim.add_argument(
        "--frame",
        type=int,
        default=-1,
        help="with --from: the frame to start from (default: the last; negative counts back)",
    )
    sim.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a scene field, e.g. --set fluid.viscosity=0.5 (repeatable)",
    )
    sim.add_argument(
        "--device",
        choices=("cpu", "cuda"),
        help="compute on the CPU or on an NVIDIA GPU (cuda; sets simulation.device)",
    )
    sim.add_argument("--force", action="store_true", help="overwrite an existing recording")
    sim.add_argument("--quiet", action="store_true", help="no progress bar, only the summary")
    sim.add_argument(
        "--progress-json",
        action="store_true",
        help="progress as JSON lines on stdout (for programs such as the GUI)",
    )

    info = sub.add_parser("info", help="describe a recording")
    info.add_argument("file", help="an .nk recording")
    info.add_argument("--json", action="store_true", help="machine-readable output")

    gui = sub.add_parser(
        "gui",
        help="the browser GUI: simulate and play",
        description="Serve the GUI; open the printed address in a browser.",
    )
    play = sub.add_parser("play", help="replay a recording in the browser GUI")
    play.add_argument(
        "file",
        nargs="?",
        default="simulation.nk",
        help="recording to open (default: simulation.nk)",
    )
    for p in (gui, play):
        p.add_argument("--host", default="127.0.0.1", help="address to listen on")
        p.add_argument("--port", type=int, default=8080, help="port (default 8080)")
    gui.add_argument("--dir", default=".", help="folder of scenes and recordings")

    repair = sub.add_parser(
        "repair",
        help="copy a recording whose writer was killed into a plain HDF5 file",
        description="Copy every intact frame of a recording into a new file that any HDF5 "
        "tool opens (a file whose writer was killed opens only in single-writer/"
        "multiple-reader mode, which kapka uses but h5dump and ParaView do not).",
    )
    repair.add_argument("file", help="an .nk recording")
    repair.add_argument("-o", "--output", help="the copy (default FILE_repaired.nk)")
    repair.add_argument("--force", action="store_true", help="overwrite an existing copy")

    probes = sub.add_parser("probes", help="print or export a recording's probe values")
    probes.add_argument("file", help="an .nk recording")
    probes.add_argument("--csv", metavar="OUT", help="write a CSV file instead of printing")

    validate = sub.add_parser("validate", help="run the validation cases and write a report")
    validate.add_argument("--quick", action="store_true", help="coarse cases, a few minutes")
    validate.add_argument(
        "--device", choices=("cpu", "cuda"), default="cpu", help="run the cases on the GPU (cuda)"
    )
    validate.add_argument(
        "-o", "--output", default="report", help="report folder (default report/)"
    )
    validate.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run the cases as tasks on the Dask cluster at ADDRESS (tcp://host:8786)",
    )

    sweep = sub.add_parser(
        "sweep",
        help="run a scene over a grid of parameters, on Dask (one recording per case)",
        description="Run SCENE once per combination of the --vary values, as Dask tasks; "
        "each case records to DIR/NAME.nk and DIR/summary.csv/.parquet sums them up. "
        "Rerun the same command to run only the cases that did not complete.",
    )
    sweep.add_argument("scene", help="built-in scene name or path to a .toml scene file")
    sweep.add_argument(
        "--vary",
        action="append",
        default=[],
        metavar="KEY=V1,V2,...",
        help="a scene field and its values (TOML), e.g. fluid.viscosity=0.01,0.1 (repeatable)",
    )
    sweep.add_argument(
        "--zip", action="store_true", help="pair the --vary lists value by value (no product)"
    )
    sweep.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a scene field in every case (repeatable)",
    )
    sweep.add_argument("-o", "--output", metavar="DIR", help="folder (default SCENE-sweep/)")
    sweep.add_argument(
        "--scheduler", metavar="ADDRESS", help="submit to the Dask cluster at ADDRESS"
    )
    sweep.add_argument(
        "--workers",
        type=int,
        help="worker processes of the local cluster (default: one per case up to the cores)",
    )
    sweep.add_argument("--quiet", action="store_true", help="no progress bars, only the table")

    _add_export_parsers(sub)

    sub.add_parser("scenes", help="list the built-in scenes")
    scene = sub.add_parser("scene", help="print a built-in scene's TOML to start your own")
    scene.add_argument("name", help="built-in scene name")

    bench = sub.add_parser("bench", help="measure engine speed (same as python bench/engine.py)")
    bench.add_argument(
        "--particles",
        type=int,
        nargs="+",
        default=[30_000, 100_000],
        help="approximate fluid particle counts (default: 30000 100000)",
    )
    bench.add_argument("--steps", type=int, default=100, help="timed steps per size")
    bench.add_argument(
        "--device",
        choices=("cpu", "cuda"),
        default="cpu",
        help="cuda: the GPU's solvers against the CPU's, same scene, same run",
    )
    bench.add_argument(
        "--seconds",
        type=float,
        default=0.25,
        help="simulated seconds of the DFSPH and IISPH cost runs (0 skips them)",
    )
    bench.add_argument(
        "--settle",
        type=float,
        default=0.2,
        help="simulated seconds of the dam break before WCSPH's timed steps (0: from the "
        "block at rest, where its neighbour lists never need a fresh search)",
    )
    bench.add_argument(
        "--no-compile-timing", action="store_true", help="skip the cold and warm start measurements"
    )
    bench.add_argument(
        "--baseline-seconds",
        type=float,
        default=0.3,
        help="simulated seconds of the comparison with SPlisHSPlasH on its own dam break "
        "(0 skips it; needs pysplishsplash)",
    )
    bench.add_argument(
        "--records",
        default="bench-records.jsonl",
        help="JSON-lines file the comparison appends every run's raw record to",
    )
    bench.add_argument(
        "--repeats",
        type=int,
        default=1,
        help="runs of each code in the comparison, in turn; its ratios are of the medians",
    )
    return parser


def _add_export_parsers(sub) -> None:
    frames_help = "frames START:STOP:STEP of the recording (Python slice rules) or N; default all"
    from .export import EXPORTERS, SURFACE_FORMATS
    from .export.options import SurfaceOptions, View

    formats = "; ".join(f"{name}: {e.description}" for name, e in EXPORTERS.items())
    export = sub.add_parser(
        "export",
        help="write a recording as USD, PLY or VTK for Blender, Houdini, ParaView",
        description=f"Write the particles of a recording ({formats}).",
    )
    export.add_argument("file", help="an .nk recording")
    export.add_argument("--format", required=True, choices=tuple(EXPORTERS))
    export.add_argument(
        "-o",
        "--output",
        help="the file or folder ("
        + ", ".join(
            f"{name}: default {e.output.format(stem='FILE')}" for name, e in EXPORTERS.items()
        )
        + ")",
    )

    surface = sub.add_parser(
        "surface",
        help="reconstruct the fluid's surface as a triangle mesh per frame",
        description="Reconstruct the fluid surface of every selected frame with splashsurf "
        "(marching cubes over the particle density, weighted Laplacian smoothing) and write "
        "it as a USD stage with a time-varying mesh or as a PLY/OBJ sequence. Lengths are in "
        "particle radii.",
    )
    surface.add_argument("file", help="an .nk recording (3D)")
    surface.add_argument("--format", default=SURFACE_FORMATS[0], choices=SURFACE_FORMATS)
    surface.add_argument(
        "-o",
        "--output",
        help="usd: the file (default FILE_surface.usdc); ply, obj: a folder "
        "(default FILE_surface_ply/, FILE_surface_obj/)",
    )
    surface.add_argument(
        "--with-particles",
        action="store_true",
        help="also write the particles (in the USD stage, or as PLY files in the folder)",
    )
    _add_options(surface, SurfaceOptions, "surface reconstruction (lengths in particle radii)")

    render = sub.add_parser(
        "render",
        help="render a recording to a movie (or one frame to a picture), no display needed",
        description="Render a recording off-screen (VTK, software OpenGL) into an H.264 "
        "movie, or one frame into a PNG with --frame. Particles are shaded spheres coloured "
        "by speed; the camera is fixed and frames the container.",
    )
    render.add_argument("file", help="an .nk recording")
    render.add_argument(
        "-o", "--output", help="movie (.mp4, .mov, .mkv; default FILE.mp4) or .png with --frame"
    )
    render.add_argument("--frame", type=int, help="render only this frame, to a PNG picture")
    render.add_argument(
        "--fps", type=float, help="movie frame rate (default: real time, the recording's rate)"
    )
    render.add_argument(
        "--range", metavar="LOW:HIGH", help="colour range (default: the scene's, as in the GUI)"
    )
    _add_options(render, View, "picture", flags={"colour_by": ("--colour", "--color")})
    _add_options(render, SurfaceOptions, "surface reconstruction (lengths in particle radii)")

    for p in (export, surface, render):
        p.add_argument("--frames", metavar="START:STOP:STEP", help=frames_help)
        p.add_argument("--force", action="store_true", help="overwrite existing output")
        p.add_argument("--quiet", action="store_true", help="no progress bar")
        p.add_argument(
            "--progress-json",
            action="store_true",
            help="progress as JSON lines on stdout (for programs such as the GUI)",
        )


def _add_options(parser, cls, title: str, flags: dict | None = None) -> None:
    """One option per declared field of the dataclass ``cls`` (kapka.sph.setting), with its
    default, choices and description: --cube-size for cube_size, a switch for a bool."""
    import dataclasses

    group = parser.add_argument_group(title)
    for field in dataclasses.fields(cls):
        if "doc" not in field.metadata:
            continue
        meta, default = field.metadata, field.default
        names = (flags or {}).get(field.name, (f"--{field.name.replace('_', '-')}",))
        unit = f" {meta['unit']}" if meta["unit"] else ""
        if isinstance(default, bool):
            group.add_argument(*names, dest=field.name, action="store_true", help=meta["doc"])
            continue
        group.add_argument(
            *names,
            dest=field.name,
            type=type(default),
            default=default,
            choices=meta["choices"] or None,
            help=f"{meta['doc']} (default {default}{unit})",
        )


def _options(args, cls):
    """The dataclass ``cls`` with the values of its generated options."""
    import dataclasses

    names = [f.name for f in dataclasses.fields(cls) if hasattr(args, f.name)]
    return cls(**{name: getattr(args, name) for name in names})


def main(argv: list[str] | None = None) -> int:
    signal.signal(signal.SIGPIPE, signal.SIG_DFL)  # `kapka probes f.nk | head` ends quietly
    try:
        args = build_parser().parse_args(argv)
        if args.command is None:
            build_parser().print_help()
            return EXIT_INPUT
        return COMMANDS[args.command](args)
    except UserError as exc:
        return _fail(str(exc))
    except KeyboardInterrupt:
        print("kapka: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


def _fail(message: str, code: int = EXIT_INPUT) -> int:
    print(f"kapka: error: {message}", file=sys.stderr)
    return code


# --------------------------------------------------------------------------- simulate


def _new_run(args, console):
    """The scene, its simulation (from the scene's blocks or a recorded frame) and the
    recording to write, of ``kapka simulate SCENE [--from FILE --frame N]``."""
    from .recording import RecordingError
    from .runner import branched, new_simulation
    from .scene import SceneError, load_scene
    from .sph.targets import GpuUnavailable

    overrides = args.overrides + ([f"simulation.device={args.device}"] if args.device else [])
    try:
        scene = load_scene(args.scene or "cube", overrides)
    except SceneError as exc:
        raise UserError(str(exc)) from None
    output = Path(args.output or "simulation.nk")
    if output.exists() and not args.force:
        raise UserError(
            f"{output} exists; use --force to overwrite it or -o to choose another file"
        )
    if args.branch_from and Path(args.branch_from).resolve() == output.resolve():
        raise UserError(f"{output}: write the branch to another file than the one it starts from")
    if output.suffix != ".nk":
        console.print(f"[yellow]note:[/] {output} does not end in .nk")
    try:
        if not args.branch_from:
            return scene, new_simulation(scene), output
        sim = branched(scene, args.branch_from, args.frame)
    except (RecordingError, SceneError, GpuUnavailable) as exc:
        raise UserError(str(exc)) from None
    console.print(f"Starting from {args.branch_from} at t = {sim.time:.4g} s.")
    return scene, sim, output


def _resumed_run(args, console):
    """The recorded scene, its simulation at the last intact frame and the recording, of
    ``kapka simulate --resume FILE``."""
    from .recording import RecordingError
    from .runner import resumed
    from .scene import SceneError
    from .scene.loading import parse_overrides
    from .sph.targets import GpuUnavailable

    for flag, given in (("a scene", args.scene), ("-o", args.output), ("--from", args.branch_from)):
        if given:
            raise UserError(
                f"--resume goes on with the recording's own scene and file; {flag} does not "
                "go with it (to change parameters, start a branch: SCENE --from FILE)"
            )
    duration = None
    try:
        for key, value in parse_overrides(args.overrides, "--set"):
            if key != "simulation.duration":
                raise UserError(
                    f"--set {key}: --resume changes only simulation.duration (to change "
                    f"parameters, start a branch: SCENE --from {args.resume})"
                )
            if isinstance(value, bool) or not isinstance(value, int | float) or value <= 0:
                raise UserError(f"--set simulation.duration={value}: must be a positive number")
            duration = float(value)
        sim = resumed(args.resume, duration, args.device)
    except (RecordingError, SceneError, GpuUnavailable) as exc:
        raise UserError(str(exc)) from None
    console.print(f"Resuming {args.resume} at t = {sim.time:.4g} s (frame {sim.next_frame - 1}).")
    return sim.scene, sim, Path(args.resume)


def cmd_simulate(args) -> int:
    from rich.console import Console

    from .runner import simulate
    from .simulation import SimulationBlowup
    from .sph import kernels_are_cached

    console = Console(stderr=True, quiet=args.quiet or args.progress_json)
    if not kernels_are_cached():
        console.print(
            "Compiling kernels (first run only; later runs load them from the cache, "
            "this takes about a minute)..."
        )
    started = time.perf_counter()
    if args.resume:
        scene, sim, output = _resumed_run(args, console)
    else:
        scene, sim, output = _new_run(args, console)
    progress = _JsonProgress(scene, sim) if args.progress_json else _Progress(console, scene, sim)
    code = 0
    # Ctrl-C asks the run to stop after the current step: an interrupt that lands inside a
    # compiled kernel would surface as a SystemError instead of a clean stop. A second
    # Ctrl-C interrupts at once.
    stop = {"requested": False}

    def on_interrupt(signum, frame):
        if stop["requested"]:
            raise KeyboardInterrupt
        stop["requested"] = True

    previous = signal.signal(signal.SIGINT, on_interrupt)
    try:
        with progress:
            stats = simulate(
                scene,
                output,
                force=args.force,
                simulation=sim,
                on_frame=progress.frame,
                on_step=progress.step,
                should_stop=lambda: stop["requested"],
            )
        if stats.status == "stopped":
            console.print(f"[yellow]Stopped by Ctrl-C at t = {sim.time:.3f} s.[/]")
            code = EXIT_INTERRUPTED
    except SimulationBlowup as exc:
        stats = sim.stats
        print(f"kapka: error: {exc}", file=sys.stderr)
        code = EXIT_BLOWUP
    except KeyboardInterrupt:
        stats = sim.stats
        console.print(f"[yellow]Stopped by Ctrl-C at t = {sim.time:.3f} s.[/]")
        code = EXIT_INTERRUPTED
    except OSError as exc:  # FileExistsError included
        raise UserError(f"{output}: cannot write recording: {exc}") from None
    finally:
        signal.signal(signal.SIGINT, previous)
    _print_summary(scene, stats, output, time.perf_counter() - started + sim.elapsed_before)
    return code


class _Progress:
    """Rich progress bar over simulated time, updated a few times a second."""

    def __init__(self, console, scene, sim):
        from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

        self.sim = sim
        self.duration = scene.simulation.duration
        self.bar = Progress(
            TextColumn("[bold]{task.description}"),
            BarColumn(),
            TextColumn("t = {task.completed:.3f}/{task.total:.3f} s"),
            TextColumn("{task.fields[rate]:>8} steps/s"),
            TextColumn("{task.fields[particles]} particles"),
            TextColumn("{task.fields[solver]}"),
            TextColumn("ETA"),
            TimeRemainingColumn(),
            console=console,
            transient=False,
            disable=console.quiet,
        )
        self.task = self.bar.add_task(
            scene.name, total=self.duration, rate="-", particles=sim.particle_count, solver=""
        )
        self._last = 0.0
        self._last_steps = 0
        self._last_time = time.perf_counter()

    def __enter__(self):
        self.bar.__enter__()
        return self

    def __exit__(self, *exc):
        self.bar.__exit__(*exc)

    def step(self, sim) -> None:
        now = time.perf_counter()
        if now - self._last_time >= 0.25:
            self._update(now)

    def frame(self, frame, sim) -> None:
        self._update(time.perf_counter())

    def _update(self, now: float) -> None:
        sim = self.sim
        elapsed = now - self._last_time
        rate = (sim.steps - self._last_steps) / elapsed if elapsed > 0 else 0.0
        self.bar.update(
            self.task,
            completed=min(sim.time, self.duration),
            rate=f"{rate:,.0f}",
            particles=f"{sim.particle_count:,}",
            solver=_solver_text(sim),
        )
        self._last_time, self._last_steps = now, sim.steps


def _solver_text(sim) -> str:
    """What the solver achieved in the last step: its iterations, if any, and density error."""
    error = f"err {100 * sim.density_error:.3f}%"
    iterations = "+".join(f"{v:.0f}" for v in sim.solver.diagnostics.values())
    return f"it {iterations} {error}" if iterations else error


class _JsonProgress:
    """Progress as one JSON object per line on stdout, a few times a second."""

    def __init__(self, scene, sim):
        self.sim = sim
        self.duration = scene.simulation.duration
        self._started = time.perf_counter()
        self._last = 0.0

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self._emit(time.perf_counter())

    def step(self, sim) -> None:
        now = time.perf_counter()
        if now - self._last >= 0.2:
            self._emit(now)

    def frame(self, frame, sim) -> None:
        self.step(sim)

    def _emit(self, now: float) -> None:
        sim, elapsed = self.sim, now - self._started
        fraction = min(sim.time / self.duration, 1.0)
        eta = elapsed * (1 - fraction) / fraction if fraction > 0 else None
        print(
            json.dumps(
                {
                    "time": sim.time,
                    "duration": self.duration,
                    "steps": sim.steps,
                    "steps_per_s": sim.steps / elapsed if elapsed > 0 else 0.0,
                    "particles": sim.particle_count,
                    "eta_s": eta,
                    **sim.solver.diagnostics,
                    "density_error": sim.density_error,
                }
            ),
            flush=True,
        )
        self._last = now


def _print_summary(scene, stats, output: Path, wall: float) -> None:
    walls = (
        f"{stats.boundary_particles:,} wall particles"
        if stats.boundary_particles
        else f"walls: {scene.walls.method}"
    )
    lines = [
        f"{stats.status}: {scene.name}, {stats.particles:,} particles "
        f"({stats.particles_lost} lost), {walls}",
        f"  {stats.steps:,} steps, {stats.simulated_time:.3f} s simulated in "
        f"{stats.wall_time:.1f} s ({wall:.1f} s with set-up), "
        f"{stats.particle_steps_per_second / 1e6:.2f} M particle-steps/s",
        f"  largest density error {100 * stats.max_density_error:.2f}% "
        f"(largest average {100 * stats.max_mean_density_error:.3f}%)",
        f"  recording: {output} ({stats.frames} frames)",
    ]
    if stats.particles_in or stats.particles_out:
        lines.append(
            f"  {stats.particles_in:,} particles came in through the inlets, "
            f"{stats.particles_out:,} left through the outlets"
        )
    if stats.wall_crossings:
        lines.append(f"  {stats.wall_crossings:,} times a particle ended a step inside a wall")
    if stats.wall_contacts:
        lines.append(
            f"  {stats.wall_contacts:,} times the walls' contact stopped a particle their "
            "pressure did not"
        )
    if stats.particles_lost:
        lines.append(
            f"  warning: {stats.particles_lost} particles left the domain and were removed"
        )
    print("\n".join(lines))


# --------------------------------------------------------------------------- info, scenes


def cmd_info(args) -> int:
    from .recording import Recording, RecordingError
    from .scene.schema import Settings

    try:
        with Recording.open(args.file) as rec:
            info = rec.info()
            scene_toml = rec.scene_toml
    except RecordingError as exc:
        raise UserError(str(exc)) from None
    scene = tomllib.loads(scene_toml)
    if args.json:
        data = info.as_dict()
        data["scene"] = scene
        print(json.dumps(data, indent=2))
        return 0
    state = "completed" if info.completed else f"cut short ({info.status})"
    rows = [
        ("file", info.path),
        ("scene", f"{info.scene_name} ({info.dimension}D)"),
        ("frames", f"{info.frames}"),
        ("particles", f"{info.particles:,}"),
        ("simulated time", f"{info.simulated_time:.4g} s"),
        ("run", state),
    ]
    if info.message:
        rows.append(("message", info.message))
    s = info.summary
    if info.completed or info.status in ("stopped", "failed"):
        rows += [
            ("steps", f"{int(s['steps']):,}"),
            ("wall time", f"{s['wall_time']:.1f} s"),
            ("particles lost", f"{int(s['particles_lost'])}"),
            ("largest density error", f"{100 * s['max_density_error']:.2f}%"),
        ]
    fluid = scene.get("fluid", {})
    for key in (
        "viscosity",
        "stiffness",
        "surface_tension",
        "rest_density",
        "particle_radius",
        "spacing",
    ):
        if key in fluid:
            rows.append((f"fluid.{key}", f"{fluid[key]:g}"))
    settings = scene.get("simulation", {})
    rows.append(("simulation.solver", settings.get("solver", Settings().solver)))
    rows.append(("simulation.duration", f"{settings.get('duration', 0):g} s"))
    if "output_rate" in settings:  # the frame rate exports and movies play at
        rows.append(("simulation.output_rate", f"{settings['output_rate']:g} frames/s"))
    rows += [("kapka version", info.kapka_version), ("created", info.created)]
    width = max(len(k) for k, _ in rows)
    print("\n".join(f"{k:<{width}}  {v}" for k, v in rows))
    return 0


def cmd_repair(args) -> int:
    from .recording import RecordingError, repair

    source = Path(args.file)
    target = Path(args.output) if args.output else source.with_name(f"{source.stem}_repaired.nk")
    try:
        frames = repair(source, target, force=args.force)
    except (RecordingError, FileExistsError) as exc:
        raise UserError(str(exc)) from None
    except OSError as exc:
        raise UserError(f"{target}: cannot write: {exc}") from None
    print(f"repaired: {frames} frames -> {target}")
    return 0


def cmd_probes(args) -> int:
    from .export.frames import ExportError
    from .export.probes import format_table, probe_table, write_csv
    from .recording import Recording, RecordingError

    try:
        with Recording.open(args.file) as rec:
            header, rows = probe_table(rec)
        if args.csv:
            write_csv(Path(args.csv), header, rows)
            print(f"{len(rows)} frames x {len(header) - 1} probes written to {args.csv}")
            return 0
    except (RecordingError, ExportError) as exc:
        raise UserError(str(exc)) from None
    except OSError as exc:
        raise UserError(f"{args.csv}: cannot write: {exc}") from None
    print(format_table(header, rows))
    return 0


def cmd_scenes(args) -> int:
    from .scene import builtin_scene_text, builtin_scenes

    names = builtin_scenes()
    width = max(map(len, names))
    for name in names:
        description = tomllib.loads(builtin_scene_text(name)).get("description", "")
        print(f"{name:<{width}} {description}")
    return 0


def cmd_scene(args) -> int:
    from .scene import SceneError, builtin_scene_text

    try:
        print(builtin_scene_text(args.name), end="")
    except SceneError as exc:
        raise UserError(str(exc)) from None
    return 0


def cmd_gui(args) -> int:
    return _serve(args, Path(args.dir), play_file=None)


def cmd_play(args) -> int:
    path = Path(args.file)
    from .recording import Recording, RecordingError

    try:
        Recording.open(path).close()
    except RecordingError as exc:
        raise UserError(str(exc)) from None
    return _serve(args, path.parent, play_file=path)


def _serve(args, directory: Path, play_file: Path | None) -> int:
    try:
        from .gui.app import App
    except ImportError as exc:
        raise UserError(f"the GUI needs viser: pip install -e '.[gui]' ({exc})") from None
    if not directory.is_dir():
        raise UserError(f"{directory}: no such folder")
    try:
        app = App(
            args.host, args.port, directory, play_file=play_file, play_first=play_file is not None
        )
    except OSError as exc:
        raise UserError(f"cannot serve on {args.host}:{args.port}: {exc}") from None
    print(f"kapka GUI: open {app.url} in a browser (Ctrl-C to quit)", flush=True)
    try:
        app.serve_forever()
    except KeyboardInterrupt:
        print("kapka GUI: stopped")
    return 0


def _require_gpu() -> None:
    """UserError unless numba-cuda sees a GPU (before any work of --device cuda)."""
    from .sph.targets import GpuUnavailable, cuda

    try:
        cuda()
    except GpuUnavailable as exc:
        raise UserError(str(exc)) from None


def cmd_validate(args) -> int:
    from .cluster import ClusterError

    try:
        from .validate import run_validation
    except ImportError as exc:
        raise UserError(
            f"validation needs matplotlib: pip install -e '.[validate]' ({exc})"
        ) from None
    if args.device == "cuda":
        _require_gpu()
    out = Path(args.output)
    log = functools.partial(print, flush=True)
    try:
        results = run_validation(
            out, args.quick, log=log, device=args.device, scheduler=args.scheduler
        )
    except ClusterError as exc:
        raise UserError(str(exc)) from None
    for r in results:
        print(f"{r.title}: {r.line}")
    print(f"report: {out / 'report.md'}")
    return 0 if all(r.passed for r in results) else 1


def cmd_sweep(args) -> int:
    from .cluster import ClusterError
    from .scene import SceneError
    from .sweeps import SweepError, output_folder, parse_vary, sweep

    if args.workers is not None and args.workers < 1:
        raise UserError(f"--workers {args.workers}: must be at least 1")
    log = functools.partial(print, file=sys.stderr, flush=True)
    try:
        vary = parse_vary(args.vary)
        table = sweep(
            args.scene,
            vary,
            zipped=args.zip,
            output=args.output,
            overrides=args.overrides,
            scheduler=args.scheduler,
            workers=args.workers,
            progress=not args.quiet,
            log=log,
        )
    except (SweepError, SceneError, ClusterError) as exc:
        raise UserError(str(exc)) from None
    except ImportError as exc:
        raise UserError(f"sweeps need Dask and pandas: pip install -e '.[sweep]' ({exc})") from None
    columns = [*vary, "status", "tries", "steps", "wall_time"]
    columns += ["max_mean_density_error"]
    print(table[[c for c in columns if c in table]].to_string(index=False))
    print(f"summary: {output_folder(args.scene, args.output) / 'summary.csv'} ({len(table)} cases)")
    failed = table[table["status"] != "completed"]
    for _, row in failed.iterrows():
        print(f"{row['case']}: {row['status']}: {row['message']}")
    return 0 if failed.empty else 1


def cmd_bench(args) -> int:
    from .bench import run_benchmark, run_gpu_benchmark

    if min(args.particles) < 100 or args.steps < 1 or args.repeats < 1:
        raise UserError("--particles must be at least 100, --steps and --repeats at least 1")
    if args.device == "cuda":
        _require_gpu()
        run_gpu_benchmark(args.particles, args.steps)
        return 0
    if args.seconds < 0 or args.baseline_seconds < 0 or args.settle < 0:
        raise UserError("--seconds, --baseline-seconds and --settle must be 0 or positive")
    if args.baseline_seconds > 0:
        try:  # fail now, not after the first measurements
            with open(args.records, "a"):
                pass
        except OSError as exc:
            raise UserError(f"--records {args.records}: cannot write: {exc.strerror}") from None
    run_benchmark(
        args.particles,
        args.steps,
        compile_timing=not args.no_compile_timing,
        seconds=args.seconds,
        baseline_seconds=args.baseline_seconds,
        records=Path(args.records),
        settle=args.settle,
        repeats=args.repeats,
    )
    return 0


# --------------------------------------------------------------------------- export


def _require_export() -> None:
    """Fail with a one-line hint when the export extra is not installed."""
    try:
        from .export import render, surface, usd, vtk_xml  # noqa: F401
    except ImportError as exc:
        raise UserError(
            f"export, surface and render need the export extra: pip install -e '.[export]' ({exc})"
        ) from None


class _FrameBar:
    """A progress bar over frames on stderr (rich), nothing with --quiet, or JSON lines
    ``{"done": k, "total": n}`` on stdout with --progress-json."""

    def __init__(self, label: str, quiet: bool, json_lines: bool = False):
        from rich.console import Console
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeRemainingColumn,
        )

        self.json_lines = json_lines
        self.console = Console(stderr=True, quiet=quiet or json_lines)
        self.bar = Progress(
            TextColumn(f"[bold]{label}"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("frames"),
            TextColumn("{task.fields[rate]}"),
            TextColumn("ETA"),
            TimeRemainingColumn(),
            console=self.console,
            disable=quiet or json_lines,
        )
        self.task = None
        self.done = 0
        self._started = time.perf_counter()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        if self.task is not None:  # started by the first frame: no empty bar on early errors
            self.bar.__exit__(*exc)

    def __call__(self, done: int, total: int) -> None:
        if self.json_lines:
            print(json.dumps({"done": done, "total": total}), flush=True)
        if self.task is None:
            self.bar.__enter__()
            self.task = self.bar.add_task("", total=total, rate="")
        self.done = done
        rate = done / max(time.perf_counter() - self._started, 1e-9)
        self.bar.update(self.task, completed=done, rate=f"{rate:.1f}/s")

    @property
    def seconds(self) -> float:
        return time.perf_counter() - self._started


def _run_export(label: str, args, work):
    """Open the recording, run ``work(recording, frames, bar)`` with one-line errors."""
    from .export.frames import ExportError, select_frames
    from .recording import Recording, RecordingError

    try:
        with (
            Recording.open(args.file) as rec,
            _FrameBar(label, args.quiet, args.progress_json) as bar,
        ):
            selected = select_frames(args.frames, len(rec))
            out = work(rec, selected, bar)
            return out, bar.done, bar.seconds
    except (RecordingError, ExportError) as exc:
        raise UserError(str(exc)) from None
    except OSError as exc:
        raise UserError(f"cannot write: {exc}") from None


def _done(what: str, out: Path, frames: int, seconds: float) -> int:
    count = f"{frames} frame" + ("s" if frames != 1 else "")
    print(f"{what}: {count} in {seconds:.1f} s -> {out}")
    return 0


def cmd_export(args) -> int:
    _require_export()
    from .export import EXPORTERS

    exporter = EXPORTERS[args.format]
    source = Path(args.file)
    out = Path(args.output) if args.output else exporter.default_output(source)

    def work(rec, frames, bar):
        return exporter.load()(rec, out, frames, force=args.force, on_frame=bar)

    written, frames, seconds = _run_export(f"export {args.format}", args, work)
    return _done(f"exported {args.format}", written, frames, seconds)


def cmd_surface(args) -> int:
    _require_export()
    from .export import surface
    from .export.options import SurfaceOptions

    source = Path(args.file)
    stem = f"{source.stem}_surface"
    default = (
        source.with_name(f"{stem}.usdc")
        if args.format == "usd"
        else source.with_name(f"{stem}_{args.format}")
    )
    out = Path(args.output) if args.output else default

    def work(rec, frames, bar):
        return surface.export_surface(
            rec,
            out,
            frames,
            format=args.format,
            stem=stem,
            options=_options(args, SurfaceOptions),
            with_particles=args.with_particles,
            force=args.force,
            on_frame=bar,
        )

    written, frames, seconds = _run_export("surface", args, work)
    return _done(f"surface {args.format}", written, frames, seconds)


def cmd_render(args) -> int:
    _require_export()
    import dataclasses

    from .export import render
    from .export.options import SurfaceOptions, View

    source = Path(args.file)
    value_range = None
    if args.range:
        try:
            low, high = (float(v) for v in args.range.split(":"))
        except ValueError:
            raise UserError(f"--range {args.range!r}: expected LOW:HIGH, e.g. 0:3") from None
        value_range = (low, high)
    view = dataclasses.replace(_options(args, View), value_range=value_range)
    options = _options(args, SurfaceOptions)
    if args.frame is not None:
        if args.frames:
            raise UserError("give either --frame (one picture) or --frames (a movie)")
        args.frames = str(args.frame)

        def picture(rec, frames, bar):
            index = frames[0]
            out = (
                Path(args.output)
                if args.output
                else source.with_name(f"{source.stem}_{index:04d}.png")
            )
            path = render.render_picture(
                rec, index, out, view, surface_options=options, force=args.force
            )
            bar(1, 1)
            return path

        written, frames, seconds = _run_export("render", args, picture)
        return _done("rendered", written, frames, seconds)

    out = Path(args.output) if args.output else source.with_suffix(".mp4")

    def movie(rec, frames, bar):
        return render.render_movie(
            rec,
            out,
            frames,
            view,
            fps=args.fps,
            surface_options=options,
            force=args.force,
            on_frame=bar,
        )

    written, frames, seconds = _run_export("render", args, movie)
    return _done("rendered", written, frames, seconds)


COMMANDS = {
    "simulate": cmd_simulate,
    "info": cmd_info,
    "gui": cmd_gui,
    "play": cmd_play,
    "probes": cmd_probes,
    "repair": cmd_repair,
    "scenes": cmd_scenes,
    "scene": cmd_scene,
    "export": cmd_export,
    "surface": cmd_surface,
    "render": cmd_render,
    "validate": cmd_validate,
    "sweep": cmd_sweep,
    "bench": cmd_bench,
}


if __name__ == "__main__":
    sys.exit(main())
