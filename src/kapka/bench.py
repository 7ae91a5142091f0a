"""Engine benchmark: every solver's step on the 3D dam break, then kapka against SPlisHSPlasH.

``python bench/engine.py`` or ``kapka bench``. Each measurement runs in a fresh subprocess
(so peak memory is per size and caches are under control) and prints means over the timed
steps (WCSPH's full neighbour searches come every few steps: a median would leave them out).
The comparison with SPlisHSPlasH runs its own bundled dam break as its users run it
(kapka.bench_splishsplash) when ``pysplishsplash`` is installed (the ``bench`` extra).
Figures, never pass/fail: these machines are shared and noisy.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from importlib import import_module
from pathlib import Path

COLUMN_VOLUME = 0.4 * 0.6 * 0.6  # m^3, the dam_break scene's fluid block
WARMUP_STEPS = 5


def radius_for(particles: int) -> float:
    """Particle radius that fills the dam_break column with about ``particles`` particles."""
    return 0.5 * (COLUMN_VOLUME / particles) ** (1 / 3)


def measure_kapka(
    particles: int, steps: int, solver: str = "wcsph", device: str = "cpu", settle: float = 0.0
) -> dict:
    """Mean step time of ``solver`` and its phases for the dam break (in this process), on
    ``device`` (cpu or cuda), after ``settle`` simulated seconds of the flow, and the wall
    time per simulated second of the timed steps."""
    import resource

    from .runner import new_simulation
    from .scene import load_scene
    from .simulation import PHASES

    overrides = {
        "fluid.particle_radius": radius_for(particles),
        "simulation.solver": solver,
        "simulation.device": device,
    }
    sim = new_simulation(load_scene("dam_break", overrides))
    sim.compute_initial_density()
    while sim.time < settle:
        sim.step()
    for _ in range(WARMUP_STEPS):
        sim.step()
    searches = sim.lists.builds
    step_times, phase_times = [], {p: [] for p in PHASES}
    started, dts = sim.time, []
    for _ in range(steps):
        before = dict(sim.stats.phase_time)
        t0 = time.perf_counter()
        sim.step()
        step_times.append(time.perf_counter() - t0)
        dts.append(sim.last_dt)
        for p in PHASES:
            phase_times[p].append(sim.stats.phase_time[p] - before[p])
    # the mean, not the median: WCSPH's full neighbour searches come every few steps only
    mean = statistics.fmean(step_times)
    return {
        "particles": sim.particle_count,
        "boundary": int(sim.boundary_x.shape[0]),
        "step_ms": 1e3 * mean,
        "phases_ms": {p: 1e3 * statistics.fmean(v) for p, v in phase_times.items()},
        "particle_steps_per_s": sim.particle_count / mean,
        "wall_per_sim_s": sum(step_times) / (sim.time - started),
        "dt_range": [min(dts), max(dts)],
        "settle": settle,
        # full neighbour searches a step (kapka.sph.verlet; a GPU run searches every step)
        "searches_per_step": (sim.lists.builds - searches) / steps if device == "cpu" else 1.0,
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


def _child(kind: str, *args) -> dict:
    """Run one measurement (``function`` of this module or ``module:function`` of kapka) in a
    fresh subprocess and folder; its last stdout line is the JSON result."""
    env = dict(os.environ)
    if "splishsplash" in kind:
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
    return json.loads(lines[-1])


def _child_main(kind: str, *args) -> None:
    module, _, name = kind.rpartition(":")
    namespace = import_module(f"kapka.{module}") if module else sys.modules[__name__]
    print(json.dumps(getattr(namespace, name)(*args)), flush=True)


def start_time(cache_dir: str | None, solver: str = "wcsph") -> float:
    """Seconds from launching Python to the end of the first step of the cube scene under
    ``solver``, with Numba's cache in ``cache_dir`` (an empty one: a first-ever run; None: the
    installation's own cache)."""
    code = (
        "import kapka; sim = kapka.Simulation(kapka.load_scene('cube', "
        f"{{'simulation.solver': {solver!r}}})); assert sim.solver.name == {solver!r}; "
        "sim.compute_initial_density(); sim.step(); print('first step done', flush=True)"
    )
    env = dict(os.environ) if cache_dir is None else dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, env=env)
    return time.perf_counter() - t0


def start_times(solvers) -> dict[str, tuple[float, float]]:
    """(cold, warm) :func:`start_time` of each solver: its first-ever run, in an empty cache of
    its own (what a user's first run of that solver compiles), then a second run from that
    cache."""
    times = {}
    for solver in solvers:
        with tempfile.TemporaryDirectory() as cache:
            times[solver] = start_time(cache, solver), start_time(cache, solver)
    return times


def record_start_times(times: dict[str, tuple[float, float]], records: Path) -> None:
    """Append one raw record per solver of :func:`start_times` to the JSON-lines ``records``
    (the comparison's file), so that a quoted start time can be traced to its run."""
    import numba

    from . import __version__
    from .bench_splishsplash import append_records

    rows = [
        {
            "code": f"kapka {__version__} {solver.upper()}",
            "measure": "start to first step",
            "configuration": {"scene": "cube", "simulation.solver": solver},
            "cold_s": cold,
            "warm_s": warm,
            "numba": numba.__version__,
            "threads": numba.config.NUMBA_NUM_THREADS,
        }
        for solver, (cold, warm) in times.items()
    ]
    append_records(records, rows)


def run_gpu_benchmark(sizes: list[int], steps: int) -> list[dict]:
    """WCSPH on the GPU against the CPU, the same dam break in the same run (``kapka bench
    --device cuda``): particle-steps per second and wall time per simulated second."""
    import numba

    from .gpu_simulation import GPU_SOLVERS

    print(
        f"kapka GPU benchmark: 3D dam break, {steps} timed steps after {WARMUP_STEPS} warm-up "
        f"steps, mean per step (the CPU's WCSPH keeps its neighbour lists, from the start "
        f"where it never searches afresh); CPU: Numba {numba.__version__}, "
        f"{numba.config.NUMBA_NUM_THREADS} threads"
    )
    rows = []
    for n in sizes:
        for solver in GPU_SOLVERS:
            row = {"target": n, "solver": solver}
            for device in ("cuda", "cpu"):
                k = row[device] = _child("measure_kapka", n, steps, solver, device)
                print(
                    f"  ~{n:,} {solver.upper():<6}{device:<5} {k['particles']:>10,} particles "
                    f"{k['step_ms']:9.2f} ms/step  {k['particle_steps_per_s'] / 1e6:8.2f} M "
                    f"particle-steps/s  {k['wall_per_sim_s']:8.1f} s per simulated second  "
                    f"(dt {k['dt_range'][0]:.2e}-{k['dt_range'][1]:.2e} s)"
                )
            ratio = row["cpu"]["step_ms"] / row["cuda"]["step_ms"]
            print(f"  ~{n:,} {solver.upper()}: the GPU is {ratio:.1f}x the CPU")
            rows.append(row)
    return rows


def run_benchmark(
    sizes: list[int],
    steps: int,
    compile_timing: bool = True,
    seconds: float = 0.25,
    max_error: float = 5e-4,
    baseline_seconds: float = 0.3,
    records: Path = Path("bench-records.jsonl"),
    settle: float = 0.2,
    repeats: int = 1,
) -> list[dict]:
    """Measure and print; returns the rows."""
    import numba

    from . import bench_splishsplash
    from .sph.solvers import SOLVERS
    from .sph.solvers.incompressible import IncompressibleSolver

    incompressible = [name for name, s in SOLVERS.items() if issubclass(s, IncompressibleSolver)]
    kept = [name for name, s in SOLVERS.items() if s.neighbour_skin > 0]  # lists over steps
    kept_names = ", ".join(name.upper() for name in kept)
    cost = f"the first {seconds} s simulated at {100 * max_error:g}% average density error"
    print(
        f"kapka engine benchmark: 3D dam break; every solver: {steps} timed steps after "
        f"{WARMUP_STEPS} warm-up steps, mean per step, {kept_names}'s from t = {settle:g} s (the "
        f"falling column's flow, where its neighbour lists last a few steps), the others' "
        f"from the start; {', '.join(incompressible)}: "
        f"{cost if seconds > 0 else 'no cost runs (--seconds 0)'}; Numba "
        f"{numba.__version__}, {numba.config.NUMBA_NUM_THREADS} threads"
    )
    if compile_timing:
        print(
            "start to first step of `cube`, cold (compiling, an empty cache) and warm (cached); "
            f"raw records: {records}"
        )
        times = start_times(SOLVERS)
        for solver, (cold, warm) in times.items():
            print(f"  {solver.upper():<6}cold {cold:5.1f} s, warm {warm:5.2f} s")
        record_start_times(times, records)
    rows = []
    for n in sizes:
        row = {"target": n}
        for solver in SOLVERS:
            k = _child("measure_kapka", n, steps, solver, "cpu", settle if solver in kept else 0)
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
            phases = ", ".join(f"{name} {ms:.2f} ms" for name, ms in ph.items() if ms > 0)
            print(f"    {phases}; full neighbour searches {k['searches_per_step']:.2f} a step")
        for solver in incompressible if seconds > 0 else ():
            d = _child("measure_kapka_seconds", n, seconds, max_error, solver)
            row[f"{solver}_seconds"] = d
            print(
                f"  {solver.upper():<6}kapka       {d['wall_per_sim_s']:8.1f} s per simulated "
                f"second  ({d['steps']} steps, {d['iterations']:.1f} iterations/step, average "
                f"density error {100 * d['density_error']:.4f}%)"
            )
        rows.append(row)
    if baseline_seconds <= 0:
        return rows
    if not bench_splishsplash.available():
        print("\n(pysplishsplash is not installed, pip install -e '.[bench]': no comparison)")
        return rows
    bench_splishsplash.run_comparison(sizes, baseline_seconds, records, _child, repeats)
    return rows
