"""GPU against CPU on the built-in scenes: ``python bench/gpu_equality.py [--steps 100]``.

Runs every built-in scene that ``--device cuda`` accepts (or those named) for the same
number of steps on the CPU and on the GPU, from the same start, and prints per scene how far
the GPU run has drifted: the largest position difference in particle diameters, and the
largest velocity, density and pressure differences relative to the CPU run's largest value,
with the step lengths of both. The two runs must list the same particles (ids compared).
Without a GPU it runs in numba-cuda's CUDA simulator (``NUMBA_ENABLE_CUDASIM=1``), where
only tiny scenes finish: ``--set fluid.particle_radius=0.03`` and few steps.
"""

import argparse
import time

import numpy as np

import kapka
from kapka.gpu_simulation import GpuSimulation, gpu_problem
from kapka.scene import builtin_scenes
from kapka.scene.loading import parse_overrides
from kapka.simulation import Simulation


def drift(scene, steps: int) -> dict:
    """Both runs of ``scene`` over ``steps`` steps, and their differences at the end."""
    runs = {}
    for name, make in (("cpu", Simulation), ("gpu", GpuSimulation)):
        sim = make(scene)
        start = time.perf_counter()
        sim.compute_initial_density()
        dts = [sim.step() for _ in range(steps)]
        runs[name] = (sim.frame(), dts, time.perf_counter() - start)
    (a, dt_a, wall_a), (b, dt_b, wall_b) = runs["cpu"], runs["gpu"]
    if not np.array_equal(a.ids, b.ids):
        raise SystemExit(f"{scene.source}: the GPU run lost or reordered particles")

    def relative(x, y):
        return float(np.abs(x - y).max() / max(np.abs(x).max(), 1e-30))

    return {
        "particles": a.ids.shape[0],
        "position (diameters)": float(
            np.abs(a.position - b.position).max() / (2 * scene.fluid.particle_radius)
        ),
        "velocity": relative(a.velocity, b.velocity),
        "density": relative(a.density, b.density),
        "pressure": relative(a.pressure, b.pressure),
        "dt": relative(np.array(dt_a), np.array(dt_b)),
        "cpu s": wall_a,
        "gpu s": wall_b,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenes", nargs="*", help="built-in scenes (all the GPU runs if none)")
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--set", dest="overrides", action="append", default=[])
    args = parser.parse_args()
    overrides = dict(parse_overrides(args.overrides, "--set"))
    names = args.scenes or builtin_scenes()
    print(f"{args.steps} steps per run; differences at the end, relative to the CPU's largest")
    for name in names:
        try:
            scene = kapka.load_scene(name, overrides)
        except kapka.SceneError as exc:
            print(f"{name}: not run ({exc})")
            continue
        problem = gpu_problem(scene)
        if problem:
            print(f"{name}: not run ({problem})")
            continue
        figures = drift(scene, args.steps)
        print(name + ": " + ", ".join(f"{k} {v:.3g}" for k, v in figures.items()), flush=True)


if __name__ == "__main__":
    main()
