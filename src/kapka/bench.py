"""Engine benchmark: the 3D dam break at fixed particle counts, kapka against SPlisHSPlasH.

``python bench/engine.py`` or ``kapka bench``. Each measurement runs in a fresh subprocess
(so peak memory is per size and caches are under control) and prints medians over the timed
steps. If ``pysplishsplash`` is installed, SPlisHSPlasH runs the same dam break (same tank,
column, particle radius, stiffness and viscosity, Akinci 2012 boundary) in the same run, and
the ratio is printed: WCSPH per step at a fixed step, DFSPH as wall time per simulated second
with the CFL step at the same tolerance. Figures, never pass/fail: these machines are shared
and noisy.
"""

from __future__ import annotations

import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

COLUMN_VOLUME = 0.4 * 0.6 * 0.6  # m^3, the dam_break scene's fluid block
WARMUP_STEPS = 5


def radius_for(particles: int) -> float:
    """Particle radius that fills the dam_break column with about ``particles`` particles."""
    return 0.5 * (COLUMN_VOLUME / particles) ** (1 / 3)


def measure_kapka(particles: int, steps: int, solver: str = "wcsph") -> dict:
    """Median step time of ``solver`` and its phases for the dam break (in this process)."""
    import resource

    from .scene import load_scene
    from .simulation import PHASES, Simulation

    overrides = {"fluid.particle_radius": radius_for(particles), "simulation.solver": solver}
    sim = Simulation(load_scene("dam_break", overrides))
    sim.compute_initial_density()
    for _ in range(WARMUP_STEPS):
        sim.step()
    step_times, phase_times = [], {p: [] for p in PHASES}
    for _ in range(steps):
        before = dict(sim.stats.phase_time)
        t0 = time.perf_counter()
        sim.step()
        step_times.append(time.perf_counter() - t0)
        for p in PHASES:
            phase_times[p].append(sim.stats.phase_time[p] - before[p])
    median = statistics.median(step_times)
    return {
        "particles": sim.particle_count,
        "boundary": int(sim.boundary_x.shape[0]),
        "step_ms": 1e3 * median,
        "phases_ms": {p: 1e3 * statistics.median(v) for p, v in phase_times.items()},
        "particle_steps_per_s": sim.particle_count / median,
        "peak_memory_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    }


def measure_kapka_seconds(particles: int, duration: float, max_error: float, solver: str) -> dict:
    """Wall time per simulated second of an incompressible solver's dam break over its first
    ``duration``, at average density error ``max_error``."""
    import numpy as np

    from .scene import load_scene
    from .simulation import Simulation

    overrides = {
        "fluid.particle_radius": radius_for(particles),
        "simulation.solver": solver,
        f"{solver}.max_error": max_error,
        "simulation.duration": duration,
    }
    Simulation(
        load_scene(
            "dam_break", {**overrides, "fluid.particle_radius": 0.03, "simulation.duration": 0.01}
        )
    ).run()  # compile first
    sim = Simulation(load_scene("dam_break", overrides))
    iterations, errors = [], []

    def on_step(s):
        iterations.append(s.solver.diagnostics.get("iterations", 0.0))
        errors.append(s.density_error)

    t0 = time.perf_counter()
    sim.run(on_step=on_step)
    wall = time.perf_counter() - t0
    return {
        "particles": sim.particle_count,
        "steps": sim.steps,
        "wall_per_sim_s": wall / duration,
        "iterations": float(np.mean(iterations)),
        "density_error": float(np.mean(errors)),
    }


UNIT_BOX_OBJ = (
    "\n".join(
        [
            "v -0.5 -0.5 -0.5",
            "v 0.5 -0.5 -0.5",
            "v 0.5 0.5 -0.5",
            "v -0.5 0.5 -0.5",
            "v -0.5 -0.5 0.5",
            "v 0.5 -0.5 0.5",
            "v 0.5 0.5 0.5",
            "v -0.5 0.5 0.5",
            "f 1 3 2",
            "f 1 4 3",
            "f 5 6 7",
            "f 5 7 8",
            "f 1 2 6",
            "f 1 6 5",
            "f 4 8 7",
            "f 4 7 3",
            "f 1 5 8",
            "f 1 8 4",
            "f 2 3 7",
            "f 2 7 6",
        ]
    )
    + "\n"
)


def _run_splishsplash(
    particles: int, workdir: Path, configuration: dict, stop_at: float
) -> list[float]:
    """Run SPlisHSPlasH on the kapka dam break; returns the wall-clock time of every step."""
    import pysplishsplash as sph

    from .scene import load_scene

    scene = load_scene("dam_break", {"fluid.particle_radius": radius_for(particles)})
    box = workdir / "UnitBox.obj"
    box.write_text(UNIT_BOX_OBJ)
    config = {
        "Configuration": {
            "particleRadius": scene.fluid.particle_radius,
            "gravitation": [0, -scene.gravity, 0],
            "boundaryHandlingMethod": 0,
            "stiffness": scene.fluid.stiffness,
            "exponent": 1,
            "enableVTKExport": False,
            "enablePartioExport": False,
            **configuration,
        },
        "Materials": [
            {
                "id": "Fluid",
                "density0": scene.fluid.rest_density,
                "viscosityMethod": 1,
                "viscosity": scene.fluid.viscosity,
            }
        ],
        "RigidBodies": [
            {
                "geometryFile": str(box.resolve()),
                "translation": [0.8, 0.4, 0.3],
                "scale": [1.6, 0.8, 0.6],
                "isDynamic": False,
                "isWall": True,
                "mapInvert": True,
                "mapThickness": 0.0,
                "mapResolution": [40, 20, 15],
            }
        ],
        "FluidBlocks": [{"denseMode": 0, "start": [0.0, 0.0, 0.0], "end": [0.4, 0.6, 0.6]}],
    }
    scene_file = workdir / "dam_break.json"
    scene_file.write_text(json.dumps(config))
    base = sph.Exec.SimulatorBase()
    base.init(
        useGui=False,
        sceneFile=str(scene_file.resolve()),
        outputDir=str((workdir / "out").resolve()),
    )
    base.setValueFloat(base.STOP_AT, stop_at)
    stamps: list[float] = []
    base.setTimeStepCB(lambda: stamps.append(time.perf_counter()))
    base.run()
    return stamps


def measure_splishsplash(particles: int, steps: int, workdir: Path) -> dict:
    """SPlisHSPlasH's WCSPH at a fixed time step, so both codes take the same small steps."""
    import numpy as np

    dt = 1e-4
    stamps = _run_splishsplash(
        particles,
        workdir,
        {"simulationMethod": 0, "timeStepSize": dt, "cflMethod": 0},
        (WARMUP_STEPS + steps + 0.5) * dt,
    )
    median = float(np.median(np.diff(stamps)[WARMUP_STEPS:]))
    count = int(round(COLUMN_VOLUME / (2 * radius_for(particles)) ** 3))  # estimate
    return {"particles": count, "step_ms": 1e3 * median, "particle_steps_per_s": count / median}


def measure_splishsplash_dfsph(
    particles: int, duration: float, max_error: float, workdir: Path
) -> dict:
    """SPlisHSPlasH's DFSPH: CFL step (its cflFactor 1 is kapka's cfl 0.4), same tolerance."""
    stamps = _run_splishsplash(
        particles,
        workdir,
        {
            "simulationMethod": 4,
            "timeStepSize": 0.001,
            "cflMethod": 1,
            "cflFactor": 1,
            "cflMaxTimeStepSize": 0.005,
            "DFSPH": {
                "minIterations": 2,
                "maxIterations": 100,
                "maxError": 100 * max_error,
                "maxIterationsV": 100,
                "maxErrorV": 0.1,
                "enableDivergenceSolver": True,
            },
        },
        duration,
    )
    return {
        "particles": 0,
        "steps": len(stamps),
        "wall_per_sim_s": (stamps[-1] - stamps[0]) / duration,
    }


def _child(kind: str, *args) -> dict:
    """Run one measurement in a subprocess; its last stdout line is the JSON result."""
    env = dict(os.environ)
    if kind.startswith("splishsplash"):
        glvnd = "/lib/x86_64-linux-gnu/libGLdispatch.so.0"  # its import crashes without it
        if os.path.exists(glvnd):
            env["LD_PRELOAD"] = glvnd
    code = f"from kapka.bench import _child_main; _child_main({kind!r}, *{args!r})"
    with tempfile.TemporaryDirectory() as tmp:
        result = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp, env=env
        )
    lines = [ln for ln in result.stdout.splitlines() if ln.startswith("{")]
    if result.returncode != 0 or not lines:
        tail = (result.stderr or result.stdout).strip().splitlines()[-1:] or ["no output"]
        raise RuntimeError(f"{kind} benchmark failed: {tail[0]}")
    row = json.loads(lines[-1])
    reported = re.search(r"Number of fluid particles: (\d+)", result.stdout)
    if kind.startswith("splishsplash") and reported:  # its own count, from the C++ library
        row["particles"] = int(reported.group(1))
        if "step_ms" in row:
            row["particle_steps_per_s"] = row["particles"] / (row["step_ms"] / 1e3)
    return row


def _child_main(kind: str, *args) -> None:
    measure = {
        "kapka": measure_kapka,
        "kapka_seconds": measure_kapka_seconds,
        "splishsplash": lambda *a: measure_splishsplash(*a, Path.cwd()),
        "splishsplash_dfsph": lambda *a: measure_splishsplash_dfsph(*a, Path.cwd()),
    }
    print(json.dumps(measure[kind](*args)), flush=True)


def start_time(cache_dir: str) -> float:
    """Seconds from launching Python to the end of the first step of the cube scene."""
    code = (
        "import kapka; sim = kapka.Simulation(kapka.load_scene('cube')); "
        "sim.compute_initial_density(); sim.step(); print('first step done', flush=True)"
    )
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, env=env)
    return time.perf_counter() - t0


def splishsplash_available() -> bool:
    import importlib.util

    return importlib.util.find_spec("pysplishsplash") is not None


def _side_by_side(kind: str, *args) -> dict | None:
    try:
        return _child(kind, *args)
    except RuntimeError as exc:
        print(f"  SPlisHSPlasH   {exc}")
        return None


def run_benchmark(
    sizes: list[int],
    steps: int,
    compile_timing: bool = True,
    seconds: float = 0.25,
    max_error: float = 5e-4,
) -> list[dict]:
    """Measure and print; returns the rows."""
    import numba

    from .sph.solvers import SOLVERS
    from .sph.solvers.incompressible import IncompressibleSolver

    incompressible = [name for name, s in SOLVERS.items() if issubclass(s, IncompressibleSolver)]
    print(
        f"kapka engine benchmark: 3D dam break; every solver: {steps} timed steps after "
        f"{WARMUP_STEPS} warm-up steps, median per step; {', '.join(incompressible)}: the "
        f"first {seconds} s simulated at {100 * max_error:g}% average density error; Numba "
        f"{numba.__version__}, {numba.config.NUMBA_NUM_THREADS} threads"
    )
    if compile_timing:
        with tempfile.TemporaryDirectory() as cache:
            cold = start_time(cache)
            warm = start_time(cache)
        print(f"start to first step: cold (compiling) {cold:.1f} s, warm (cached) {warm:.2f} s")
    rows = []
    baseline = splishsplash_available()
    if not baseline:
        print("(pysplishsplash is not installed: no side-by-side baseline in this run)")
    for n in sizes:
        row = {"target": n}
        for solver in SOLVERS:
            k = _child("kapka", n, steps, solver)
            row[solver] = k
            ph = k["phases_ms"]
            if len(row) == 2:  # after the first solver: the scene's sizes
                print(
                    f"\n~{n:,} particles: kapka {k['particles']:,} fluid + {k['boundary']:,} wall"
                )
            print(
                f"  {solver.upper():<6}kapka       {k['step_ms']:8.2f} ms/step  "
                f"{k['particle_steps_per_s'] / 1e6:6.2f} M particle-steps/s  "
                f"peak memory {k['peak_memory_mb']:.0f} MB"
            )
            print("    " + ", ".join(f"{name} {ms:.2f} ms" for name, ms in ph.items() if ms > 0))
        s = _side_by_side("splishsplash", n, steps) if baseline else None
        if s is not None:
            k = row["wcsph"]
            row["splishsplash"] = s
            print(
                f"  WCSPH SPlisHSPlasH  {s['step_ms']:8.2f} ms/step  "
                f"{s['particle_steps_per_s'] / 1e6:6.2f} M particle-steps/s  "
                f"({s['particles']:,} fluid)"
            )
            print(
                f"  WCSPH kapka / SPlisHSPlasH: "
                f"{k['particle_steps_per_s'] / s['particle_steps_per_s']:.2f}x"
            )
        if seconds <= 0:
            rows.append(row)
            continue
        for solver in incompressible:
            d = _child("kapka_seconds", n, seconds, max_error, solver)
            row[f"{solver}_seconds"] = d
            print(
                f"  {solver.upper():<6}kapka       {d['wall_per_sim_s']:8.1f} s per simulated "
                f"second  ({d['steps']} steps, {d['iterations']:.1f} iterations/step, average "
                f"density error {100 * d['density_error']:.4f}%)"
            )
        sd = _side_by_side("splishsplash_dfsph", n, seconds, max_error) if baseline else None
        if sd is not None:
            row["splishsplash_dfsph"] = sd
            print(
                f"  DFSPH SPlisHSPlasH  {sd['wall_per_sim_s']:8.1f} s per simulated second"
                f"  ({sd['steps']} steps)"
            )
            print(
                f"  DFSPH SPlisHSPlasH / kapka wall time: "
                f"{sd['wall_per_sim_s'] / row['dfsph_seconds']['wall_per_sim_s']:.2f}x"
            )
        rows.append(row)
    return rows
