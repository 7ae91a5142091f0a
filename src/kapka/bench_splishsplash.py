"""kapka against SPlisHSPlasH on SPlisHSPlasH's own dam break, as its users run it.

SPlisHSPlasH (the ``pysplishsplash`` package, the ``bench`` extra) runs its bundled
``DamBreakModel.json`` unchanged but for the particle radius that sets the size: DFSPH at
0.05 % average density error, CFL step, volume-map walls (Bender et al. 2019); a second row
runs the same scene with its Akinci 2012 boundary particles. kapka runs its copy of that
geometry, the built-in scene ``dam_break_box``, with its own walls and as many particles as
SPlisHSPlasH sampled (the same water). Every run happens in a
fresh process and folder (so SPlisHSPlasH builds its volume map, which it caches, every time)
and prints a sanity line (steps, time-step range, largest speed, average density error) so a
broken start shows. The average density error is measured alike in both codes: the mean
compression (rho/rho0 - 1, where positive) of the summation densities of each step. Every run's
raw record (configuration, steps, times, errors) is appended
to a JSON-lines file so that any figure quoted can be traced and rerun. With ``repeats``
(``kapka bench --repeats``) each code runs several times in turn and the printed ratios are
those of the medians (:func:`run_comparison`).
"""

from __future__ import annotations

import json
import platform
import statistics
import time
from importlib import metadata
from pathlib import Path

SCENE = "DamBreakModel.json"
BLOCK_VOLUME = 1.0  # m^3, the scene's fluid block
BOUNDARIES = {"volume maps": 2, "Akinci": 0}  # SPlisHSPlasH's boundaryHandlingMethod
BASELINE_LIMIT = 300_000  # particles; above, kapka runs alone
# WCSPH rows: both codes with the linear EOS p = k (rho/rho0 - 1) of SPlisHSPlasH's bundled
# WCSPH scene, at the stiffness k >= rho0 (10 sqrt(2 g H))^2 that kapka asks for this 1 m
# column, so that both reach about 1% average density error
WCSPH_STIFFNESS = 2.0e6
HERE = "bench_splishsplash"  # this module, as the benchmark's child processes name it


def radius_for(particles: int) -> float:
    """Particle radius that fills the 1 m^3 block with about ``particles`` particles."""
    return 0.5 * (BLOCK_VOLUME / particles) ** (1 / 3)


def bundled_scene() -> Path:
    """SPlisHSPlasH's DamBreakModel.json as pysplishsplash installs it."""
    for file in metadata.distribution("pysplishsplash").files or []:
        if file.name == SCENE:
            return Path(file.locate()).resolve()
    raise FileNotFoundError(f"pysplishsplash installs no {SCENE}")


def measure_splishsplash(
    particles: int, duration: float, boundary: str, solver: str = "dfsph"
) -> dict:
    """SPlisHSPlasH's DamBreakModel at ``particles`` for ``duration`` simulated seconds, run
    in the current folder (a fresh one: its volume map is built, not loaded from a cache).
    ``solver`` "wcsph" swaps its DFSPH for its WCSPH at ``WCSPH_STIFFNESS``, its CFL step
    capped at the acoustic bound 0.4 D / c (its CFL condition has no speed of sound)."""
    import numpy as np
    import pysplishsplash as sph

    source = bundled_scene()
    scene = json.loads(source.read_text())
    config = scene["Configuration"]
    config["particleRadius"] = radius_for(particles)
    config["boundaryHandlingMethod"] = BOUNDARIES[boundary]
    config["enableVTKExport"] = False
    config["enablePartioExport"] = False
    if solver == "wcsph":
        config["simulationMethod"] = 0
        config["WCSPH"] = {"stiffness": WCSPH_STIFFNESS, "exponent": 1}
        sound = (WCSPH_STIFFNESS / 1000.0) ** 0.5
        config["cflMaxTimeStepSize"] = 0.4 * 2 * config["particleRadius"] / sound
    for body in scene["RigidBodies"]:  # its paths are relative to the bundled scene
        body["geometryFile"] = str((source.parent / body["geometryFile"]).resolve())
    workdir = Path.cwd()
    scene_file = workdir / "scene.json"
    scene_file.write_text(json.dumps(scene, indent=1))
    steps: list[tuple] = []  # per step: wall clock, time, dt, iterations, speed, error, count

    def on_step():
        simulation = sph.Simulation.getCurrent()
        fluid = simulation.getFluidModel(0)
        n = fluid.numActiveParticles()
        velocity = np.asarray(fluid.getFieldBuffer("velocity"))[:n]
        density = np.asarray(fluid.getFieldBuffer("density"))[:n]
        rho0 = fluid.getDensity0()
        clock = sph.TimeManager.getCurrent()
        steps.append(
            (
                time.perf_counter(),
                clock.getTime(),
                clock.getTimeStepSize(),
                (  # the parameter's id is set once the solver exists
                    simulation.getTimeStep().getValueInt(sph.TimeStepDFSPH.SOLVER_ITERATIONS)
                    if solver == "dfsph"
                    else 0
                ),
                float(np.sqrt((velocity.astype(np.float64) ** 2).sum(axis=1).max())),
                float(np.maximum(density / rho0 - 1.0, 0.0).mean()),
                n,
            )
        )

    base = sph.Exec.SimulatorBase()
    base.init(useGui=False, sceneFile=str(scene_file), outputDir=str(workdir / "out"))
    base.setValueFloat(base.STOP_AT, duration)
    base.setTimeStepCB(on_step)
    started = time.perf_counter()
    base.run()
    finished = time.perf_counter()
    stamps, times, dts, iterations, speeds, errors, counts = (
        list(c) for c in zip(*steps, strict=True)
    )
    # set-up: scene, fluid sampling and the volume map, before the first step's callback,
    # less that first step (taken as the median step)
    step_wall = float(np.median(np.diff(stamps))) if len(stamps) > 1 else 0.0
    setup = stamps[0] - started - step_wall
    return _record(
        code=f"SPlisHSPlasH {metadata.version('pysplishsplash')} {solver.upper()}",
        boundary=boundary,
        configuration=config,
        particles=counts[-1],
        simulated=times[-1],
        run_wall=finished - started - setup,
        setup=setup,
        dts=dts,
        iterations=iterations,
        speed=max(speeds),
        errors=errors,
    )


def measure_kapka(
    particles: int, duration: float, solver: str = "dfsph", per_axis: int | None = None
) -> dict:
    """kapka's ``solver`` on ``dam_break_box``, SPlisHSPlasH's geometry, at ``particles``
    (WCSPH at ``WCSPH_STIFFNESS``). With ``per_axis`` the block holds that many particles
    along each axis, centred where the scene's block is: SPlisHSPlasH fills the block with
    one particle fewer per axis than kapka's lattice (27,000 against 29,791 at 30k), so the
    comparison gives kapka the particles SPlisHSPlasH simulated, and the same water."""
    import numpy as np

    from .scene import load_scene
    from .simulation import Simulation

    radius = radius_for(particles)
    overrides = {
        "fluid.particle_radius": radius,
        "simulation.duration": duration,
        "simulation.output_rate": 1.0 / duration,  # two frames: start and end
        "simulation.solver": solver,
        "fluid.stiffness": WCSPH_STIFFNESS,
    }
    if per_axis is not None:
        block = load_scene("dam_break_box").blocks[0]
        size = per_axis * 2.0 * radius
        lower = [(lo + hi - size) / 2 for lo, hi in zip(block.min, block.max, strict=True)]
        overrides["blocks"] = [{"min": lower, "count": [per_axis] * 3}]
    warm = {**overrides, "fluid.particle_radius": 0.1, "simulation.duration": 0.01}
    warm.pop("blocks", None)  # the scene's own block, coarse
    Simulation(load_scene("dam_break_box", warm)).run()  # load the compiled kernels first
    scene = load_scene("dam_break_box", overrides)
    started = time.perf_counter()
    sim = Simulation(scene)
    sim.compute_initial_density()
    setup = time.perf_counter() - started
    dts, iterations, speeds, errors = [], [], [], []
    rho0 = scene.fluid.rest_density

    def on_step(s):
        dts.append(s.last_dt)
        iterations.append(s.solver.diagnostics.get("iterations", 0))
        speeds.append(float(np.sqrt((s.v.astype(np.float64) ** 2).sum(axis=1).max())))
        errors.append(float(np.maximum(s.rho / rho0 - 1.0, 0.0).mean()))

    run_started = time.perf_counter()
    sim.run(on_step=on_step)
    run_wall = time.perf_counter() - run_started
    return _record(
        code=f"kapka {solver.upper()}",
        boundary=sim.boundary.label,
        configuration=scene.to_dict(),
        particles=sim.particle_count,
        simulated=sim.time,
        run_wall=run_wall,
        setup=setup,
        dts=dts,
        iterations=iterations,
        speed=max(speeds),
        errors=errors,
    )


def _record(
    *,
    code,
    boundary,
    configuration,
    particles,
    simulated,
    run_wall,
    setup,
    dts,
    iterations,
    speed,
    errors,
) -> dict:
    import resource

    return {
        "code": code,
        "boundary": boundary,
        "particles": int(particles),
        "simulated_s": float(simulated),
        "steps": len(dts),
        "dt_min": float(min(dts)),
        "dt_max": float(max(dts)),
        "iterations_per_step": float(sum(iterations) / len(iterations)),
        "largest_speed": float(speed),
        "average_density_error": float(sum(errors) / len(errors)),
        "setup_s": float(setup),
        "run_s": float(run_wall),
        "wall_per_sim_s": float(run_wall / simulated),
        "wall_per_sim_s_with_setup": float((run_wall + setup) / simulated),
        "particle_steps_per_s": float(particles * len(dts) / run_wall),
        "peak_memory_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "configuration": configuration,
        "machine": f"{platform.machine()}, {platform.python_version()}",
    }


def sanity(row: dict) -> str:
    """One line that shows whether the run started sound."""
    return (
        f"sanity: {row['steps']} steps, dt {row['dt_min']:.2e} to {row['dt_max']:.2e} s, "
        f"{row['iterations_per_step']:.1f} iterations/step, largest speed "
        f"{row['largest_speed']:.2f} m/s, average density error "
        f"{100 * row['average_density_error']:.4f}%"
    )


def figures(row: dict) -> str:
    return (
        f"{row['wall_per_sim_s']:7.1f} s per simulated second, "
        f"{row['wall_per_sim_s_with_setup']:7.1f} s with set-up ({row['setup_s']:.1f} s), "
        f"{row['particle_steps_per_s'] / 1e6:.2f} M particle-steps/s, "
        f"peak {row['peak_memory_mb']:.0f} MB"
    )


def run_comparison(
    sizes: list[int], duration: float, records: Path, child, repeats: int = 1
) -> list[dict]:
    """Print the comparison at every size and append every run's record to ``records``.

    Each code runs ``repeats`` times, kapka and the baselines in turn (in the opposite order
    every other round, so that a drift of the machine's speed through the runs falls on both
    alike), and the ratios are those of the medians: on this shared machine one run of the
    same case moved between 48 and 78 s per simulated second."""
    print(
        f"\nSPlisHSPlasH's own dam break ({SCENE}: 1 m^3 block in a 4 x 3 x 1.5 m box): DFSPH "
        f"at 0.05% average density error and WCSPH at k = {WCSPH_STIFFNESS:g} Pa, the first "
        f"{duration:g} s, {repeats} run{'s' if repeats > 1 else ''} of each code; raw records: "
        f"{records}"
    )
    rows = []
    for n in sizes:
        print(f"\n~{n:,} particles (radius {radius_for(n):.4f} m)")
        alone = n > BASELINE_LIMIT
        if alone:
            print(
                f"  SPlisHSPlasH skipped above {BASELINE_LIMIT:,} particles (at its 0.5-1 M "
                "particle-steps/s a simulated second takes it hours): kapka alone, on its lattice"
            )
        for solver, boundaries in (("dfsph", tuple(BOUNDARIES)), ("wcsph", ("volume maps",))):
            compared = () if alone else boundaries
            runs = _rounds(child, n, duration, solver, compared, repeats, records)
            kapka, baselines = _medians(runs)
            of = f", medians of {repeats}" if repeats > 1 else ""
            for boundary, baseline in baselines.items():
                with_setup = kapka[1] / baseline[1]
                without = kapka[0] / baseline[0]
                print(
                    f"  {solver.upper()} kapka / SPlisHSPlasH ({boundary}) wall time{of}: "
                    f"{_ratio(with_setup)} with set-up, {_ratio(without)} without"
                )
            rows += runs
    return rows


def _rounds(child, n, duration, solver, boundaries, repeats, records) -> list[dict]:
    """``repeats`` rounds of the baselines (SPlisHSPlasH with each of ``boundaries``) and
    kapka with their particles; each run printed and its record, numbered by its round,
    appended to ``records`` as it ends (a failed later run keeps the earlier ones')."""
    runs: list[dict] = []
    per_axis = None
    for round_ in range(repeats):
        cases = [("baseline", b) for b in boundaries] + [("kapka", None)]
        for kind, boundary in cases if round_ % 2 == 0 else cases[::-1]:
            if kind == "baseline":
                row = child(f"{HERE}:measure_splishsplash", n, duration, boundary, solver)
                if per_axis is None:  # the particles SPlisHSPlasH sampled (measure_kapka)
                    per_axis = round(row["particles"] ** (1 / 3))
            else:
                row = child(f"{HERE}:measure_kapka", n, duration, solver, per_axis)
            row = {**row, "target": n, "round": round_}
            label = f"{row['code']}, {row['boundary']}"
            print(f"  {label:<38} {row['particles']:>7,} particles  {figures(row)}")
            print(f"  {'':<38} {sanity(row)}")
            append_records(records, [row])
            runs.append(row)
    return runs


def _medians(runs: list[dict]) -> tuple[tuple[float, float], dict[str, tuple[float, float]]]:
    """The medians of the runs' wall time per simulated second, without and with set-up:
    kapka's, and each baseline's by its boundary."""

    def medians(group):
        return (
            statistics.median(r["wall_per_sim_s"] for r in group),
            statistics.median(r["wall_per_sim_s_with_setup"] for r in group),
        )

    baselines: dict[str, list[dict]] = {}
    for row in runs:
        if not row["code"].startswith("kapka"):
            baselines.setdefault(row["boundary"], []).append(row)
    kapka = [row for row in runs if row["code"].startswith("kapka")]
    return medians(kapka), {boundary: medians(group) for boundary, group in baselines.items()}


def append_records(records: Path, rows) -> None:
    """Append each row, stamped with the time of the run, to the JSON-lines file ``records``
    (the benchmark's raw records, ``kapka bench --records``)."""
    stamp = time.strftime("%Y-%m-%d %H:%M")
    with open(records, "a") as out:
        for row in rows:
            out.write(json.dumps({**row, "recorded": stamp}) + "\n")


def _ratio(value: float) -> str:
    return f"{value:.2f}x ({'kapka faster' if value < 1 else 'kapka SLOWER'})"


def available() -> bool:
    try:
        bundled_scene()
    except (metadata.PackageNotFoundError, FileNotFoundError):
        return False
    return True
