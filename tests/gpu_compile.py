"""Compile every GPU kernel of each solver's run for an NVIDIA H100 (compute capability 9.0)
without a GPU, through numba-cuda's NVVM: the loops a CPU step runs, with the argument types
that step gave them (kapka.sph.targets), and the GPU-only kernels. Prints one line per kernel;
run by tests/test_gpu.py outside the CUDA simulator."""

import sys

import numba
from numba import types as nt
from numba.cuda import compile_ptx

import kapka
from kapka import inlets
from kapka.simulation import Simulation
from kapka.sph import array_ops, gpu_grid, gpu_reductions, grid, periodic, targets
from kapka.sph.boundary import combined

CC = (9, 0)


def loops_of_a_step(overrides: dict) -> dict:
    """The two-target loops one CPU step of each solver (and its checks) calls, with their
    argument types."""
    seen = {}
    call = targets.TwoTargets.__call__

    def record(loop, *args):
        types = tuple(numba.typeof(a) for a in args)
        seen.setdefault((loop.body.__name__, str(types)), (loop, types))
        return call(loop, *args)

    targets.TwoTargets.__call__ = record
    try:
        runs = [{"simulation.solver": solver} for solver in ("wcsph", "dfsph", "iisph")]
        runs += [
            {"fluid.surface_tension": 0.07, "fluid.surface_tension_model": model}
            for model in ("akinci2013", "becker2007", "morris2000")
        ]
        runs += [{"walls.method": "akinci2012"}]  # the boundary particles' loops
        runs += [  # the adhesion's sums on both boundaries
            {
                "fluid.surface_tension": 0.07,
                "fluid.surface_tension_model": "akinci2013",
                "walls.adhesion": 0.1,
                "walls.method": method,
            }
            for method in ("akinci2012", "koschier2017")
        ]
        runs += [{"wcsph.density_diffusion": 0.1}]  # the continuity equation's loops
        scenes = [("cube", overrides | run) for run in runs] + [("poiseuille_2d", {})]
        for name, scene_overrides in scenes:
            sim = Simulation(kapka.load_scene(name, scene_overrides))
            sim.compute_initial_density()
            sim.step()
            sim.step()  # DFSPH's divergence solve and warm start from the second step on
            sim.particles_in_solids()
            sim.energy()
    finally:
        targets.TwoTargets.__call__ = call
    return seen


def device_only_loops() -> list:
    """The two-target loops that only a GPU run calls (its host runs NumPy instead)."""
    f32, f64, i32, i64 = nt.float32[::1], nt.float64[::1], nt.int32[::1], nt.int64[::1]
    vec, u8 = nt.float32[:, ::1], nt.uint8[::1]
    s = nt.float64
    return [
        (grid.gather_values, (i32, i64, i32)),
        (periodic._wrap_all, (vec, f64, f64)),
        (array_ops._add_scaled, (vec, vec, s)),
        (array_ops._add_scaled_values, (f32, f32, s)),
        (array_ops._scale, (f32, s)),
        (array_ops._scaled, (f32, f32, s)),
        (array_ops._scaled_sum, (f32, f32, f32, s)),
        (array_ops._affine_sum, (f64, f32, f32, s, s)),
        (array_ops._zero_where_below, (f32, i32, nt.int64)),
        (array_ops._zero_where_below, (f32, f32, s)),
        (array_ops._positive_sum, (f32,)),
        (array_ops._positive_sum, (f64,)),
        (array_ops._zero_rows, (vec,)),
        (array_ops._zero_values, (f32,)),
        (grid.gather_values, (f64, i64, f64)),  # release times follow the sort
        (grid.gather_rows, (vec, i64, vec)),  # the held particles
        (inlets.outlet_flags, (vec, nt.float64[:, :, ::1], u8, u8)),
        (inlets.released_in, (f64, s, s, u8)),
        (inlets.flagged_energy, (vec, vec, u8, s, f64, f64)),
        (inlets.move_held, (vec, vec, i64, vec, vec, s)),
        (grid.gather_values, (nt.boolean[::1], i64, u8)),  # the cells within the walls' reach
        (combined.add_values, (i32, i32)),  # density map + mesh particles
        (combined.zero_values_at, (f64, i64)),
        (combined.zero_rows_at, (nt.float64[:, ::1], i64)),
        (combined.add_values_at, (f64, f64, i64)),
        (combined.add_rows_at, (nt.float64[:, ::1], nt.float64[:, ::1], i64)),
    ]


def gpu_only() -> list:
    i64, f32, f64, i32 = nt.int64[::1], nt.float32[::1], nt.float64[::1], nt.int32[::1]
    vec = nt.float32[:, ::1]
    return [
        (gpu_grid.count_cells, (i64, nt.int64, i64)),
        (gpu_grid.block_scan, (i64, i64)),
        (gpu_grid.add_offsets, (i64, i64)),
        (gpu_grid.scatter, (i64, nt.int64, i64, i64, i64)),
        (gpu_grid.order_cells, (i64, i64)),
        (gpu_grid.zero, (i64,)),
        (gpu_grid._flags, (i32, i64)),
        (gpu_grid._compact, (i32, i64, i64)),
        (gpu_reductions._squares, (vec, vec, f64, f64, i32)),
        (gpu_reductions._excess, (f32, nt.float64, f64)),
        (gpu_reductions._column, (vec, nt.int64, f64)),
    ]


def main(overrides: dict) -> None:
    loops = list(loops_of_a_step(overrides).values()) + device_only_loops()
    for loop, types in loops:
        code = targets.ptx(loop, types, CC)
        print(f"{loop.body.__name__} {len(code)}")
    for kernel, types in gpu_only():
        code, _ = compile_ptx(kernel.py_func, types, cc=CC)
        print(f"{kernel.py_func.__name__} {len(code)}")


if __name__ == "__main__":
    import json

    main(json.loads(sys.argv[1]))
