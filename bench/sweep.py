"""A 4-case sweep on a local Dask cluster against the same runs one after the other:
``python bench/sweep.py [--duration 1.0] [--repeats 3]``.

The cases are the 2D hydrostatic column at two viscosities and two stiffnesses. One after
the other: ``kapka.simulate`` in this process, Numba on every core (as ``kapka simulate``
runs). The sweep: ``kapka.sweep`` with its default local cluster (a worker per case up to
the cores, the cores shared out among the workers' Numba threads), its start-up included.
Prints the wall time of each repeat, the medians and the speed-up, and a sanity line of
steps and density errors so that a broken run shows.
"""

import argparse
import shutil
import statistics
import tempfile
import time
from pathlib import Path

import kapka
from kapka.sweeps import plan

VARY = {"fluid.viscosity": [0.01, 0.02], "fluid.stiffness": [3.92e5, 2e5]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=1.0, help="simulated s per case")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    overrides = {"simulation.duration": args.duration}
    cases = plan("hydrostatic", VARY, overrides=overrides)
    kapka.simulate(cases[0].scene)  # compiled once, as after any first run
    one_by_one, swept = [], []
    for k in range(args.repeats):
        folder = Path(tempfile.mkdtemp(prefix="kapka-sweep-bench-"))
        try:
            start = time.perf_counter()
            runs = [kapka.simulate(c.scene, folder / f"{c.name}.nk") for c in cases]
            one_by_one.append(time.perf_counter() - start)
            start = time.perf_counter()
            table = kapka.sweep("hydrostatic", VARY, overrides=overrides, output=folder / "s")
            swept.append(time.perf_counter() - start)
        finally:
            shutil.rmtree(folder)
        steps = [r.steps for r in runs]
        print(
            f"repeat {k + 1}: one after the other {one_by_one[-1]:.1f} s, sweep {swept[-1]:.1f} s"
            f" | sanity: steps {steps} (sweep {list(table['steps'])}), statuses "
            f"{sorted(set(table['status']))}, largest average density error "
            f"{table['max_mean_density_error'].max():.2e}"
        )
    a, b = statistics.median(one_by_one), statistics.median(swept)
    print(
        f"{len(cases)} cases of {args.duration:g} s: one after the other {a:.1f} s, "
        f"sweep {b:.1f} s (medians of {args.repeats}); speed-up {a / b:.2f}x"
    )


if __name__ == "__main__":
    main()
