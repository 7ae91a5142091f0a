"""Run a scene to a recording: the functions the command line and the GUI both call.

``simulate`` runs a scene from its start, or on from a recorded frame: ``resumed`` gives the
simulation that goes on with a recording's last intact frame (appending to it), ``branched``
one that starts a new recording from any frame of another, its scene possibly changed.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Callable
from pathlib import Path

from .recording import Recording, RecordingError, RecordingWriter, WriterThread
from .scene import Scene, SceneError
from .simulation import Frame, RunStats, Simulation


def new_simulation(scene: Scene) -> Simulation:
    """The simulation of ``scene`` on its ``simulation.device``: the CPU's, or the GPU's
    (kapka.gpu_simulation; GpuUnavailable says why it cannot run there)."""
    if scene.simulation.device == "cuda":
        from .gpu_simulation import GpuSimulation

        return GpuSimulation(scene)
    return Simulation(scene)


def simulate(
    scene: Scene,
    output: str | os.PathLike | None = None,
    *,
    force: bool = False,
    on_frame: Callable[[Frame, Simulation], None] | None = None,
    on_step: Callable[[Simulation], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
    simulation: Simulation | None = None,
) -> RunStats:
    """Simulate ``scene``; record every frame to ``output`` (an ``.nk`` file) if given.

    A ``simulation`` made by :func:`resumed` appends to the recording it continues (its
    ``output``); one made by :func:`branched` starts a new one.

    The recording is closed with its final status whatever happens: "completed", "stopped"
    (``should_stop`` returned true, or Ctrl-C), or "failed" with the blow-up message, which
    is then raised again as :class:`~kapka.simulation.SimulationBlowup`.
    """
    sim = simulation or new_simulation(scene)
    writer = None
    if output is not None and sim.next_frame > 0:
        writer = RecordingWriter.append_to(output, scene, sim.next_frame, sim.boundary_x)
    elif output is not None:
        writer = RecordingWriter(output, scene, force=force, boundary=sim.boundary_x)
    if writer is not None and sim.writes_behind:
        writer = WriterThread(writer)

    def frame_out(frame: Frame, s: Simulation) -> None:
        if writer is not None:
            writer.write(frame, s.stats.particles_lost, s.stats.wall_time)
        if on_frame is not None:
            on_frame(frame, s)

    try:
        return sim.run(on_frame=frame_out, on_step=on_step, should_stop=should_stop)
    finally:
        if writer is not None:
            writer.close(sim.stats)


def resumed(
    path: str | os.PathLike, duration: float | None = None, device: str | None = None
) -> Simulation:
    """The simulation of the recording ``path`` (stopped, failed or killed) at its last
    intact frame, to go on as if it had not been interrupted (run it with
    ``simulate(sim.scene, path, simulation=sim)``); ``duration`` (s) extends or shortens
    the recorded scene's, ``device`` changes where it runs (cpu or cuda)."""
    path = Path(path)
    with Recording.open(path) as rec:
        n = rec.frame_count
        if n == 0:
            raise RecordingError(f"{path}: no intact frame to resume from")
        scene = rec.scene
        frame = rec.frame(n - 1, state=True)
    if frame.state is None:
        raise RecordingError(
            f"{path}: recorded by a kapka without the state a continuation needs; start a "
            f"new run from its last frame instead: kapka simulate SCENE --from {path}"
        )
    changes = {"duration": duration, "device": device}
    changes = {key: value for key, value in changes.items() if value is not None}
    if changes:
        simulation = dataclasses.replace(scene.simulation, **changes)
        scene = dataclasses.replace(scene, simulation=simulation)
    end = scene.simulation.duration
    if frame.time >= end - 1e-9 * max(1.0, end):
        raise RecordingError(
            f"{path}: nothing to resume, its last frame is at the end of its "
            f"simulation.duration = {end:g} s; give a longer one to go on "
            f"(--set simulation.duration=...)"
        )
    sim = new_simulation(scene)
    sim.continue_from(frame, resume=True)
    return sim


def branched(scene: Scene, source: str | os.PathLike, index: int = -1) -> Simulation:
    """A new run of ``scene`` that starts from frame ``index`` of the recording ``source``
    (its particles, at its time): the scene may change any parameter but the particles'
    size and the dimension, and must hold the particles."""
    source = Path(source)
    with Recording.open(source) as rec:
        n = rec.frame_count
        if not -n <= index < n:
            raise RecordingError(
                f"--frame {index}: {source} has {n} frames" + (f" (0 to {n - 1})" if n else "")
            )
        frame = rec.frame(index, state=True)  # its inlets' layers, where it has them
        recorded = rec.scene
    label = f"{scene.source} (branched from {source})"
    if scene.dimension != recorded.dimension:
        raise SceneError(
            f"{label}: dimension = {scene.dimension}, but {source} is {recorded.dimension}D"
        )
    radius, kept = scene.fluid.particle_radius, recorded.fluid.particle_radius
    if not math.isclose(radius, kept, rel_tol=1e-6):
        raise SceneError(
            f"{label}: fluid.particle_radius = {radius:g} m, but {source} has particles of "
            f"{kept:g} m; a branch keeps the recorded particles"
        )
    end = scene.simulation.duration
    if frame.time >= end - 1e-9 * max(1.0, end):
        raise SceneError(
            f"{label}: simulation.duration = {end:g} s ends before frame {frame.index}'s "
            f"time {frame.time:g} s"
        )
    sim = new_simulation(scene)
    sim.continue_from(frame, resume=False)
    outside = sim.particles_in_solids()
    if outside:
        raise SceneError(
            f"{label}: {outside} of {sim.particle_count} particles of frame {frame.index} "
            "lie outside the container or inside an obstacle"
        )
    return sim
