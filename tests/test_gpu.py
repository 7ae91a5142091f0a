"""The GPU backend (--device cuda): the same answers as the CPU, one-line errors without a GPU.

Without a GPU these run in numba-cuda's CUDA simulator (tests/conftest.py): the generated
kernels, the GPU-only sort and reductions and the device-resident simulation run in Python
threads, the per-particle bodies as their CPU code, so a simulated run must equal the CPU's
to within round-off (ROUND_OFF). On a machine with a GPU (NUMBA_ENABLE_CUDASIM=0) the same
tests compare with the tolerance of float32 round-off growth. The bodies' compilation for the
device is checked apart, through numba-cuda's NVVM (test_every_kernel_compiles_for_an_h100).
"""

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import assert_one_line_error, kapka_cli

import kapka
from kapka.scene import builtin_scenes
from kapka.simulation import Simulation
from kapka.sph.grid import GridGeometry, NeighbourSearch
from kapka.sph.targets import simulated

cuda = pytest.importorskip("numba.cuda")
pytest.importorskip("numba_cuda")

# a 48-particle block falling past a box obstacle in a small tank: few cells, so that the
# simulator's threads finish in seconds
TANK = {
    "simulation.duration": 0.1,
    "container.max": [0.24, 0.3, 0.2],
    "fluid.particle_radius": 0.02,
    "blocks.0.min": [0.04, 0.1, 0.04],
    "blocks.0.count": [4, 4, 3],
    "obstacles": [{"min": [0.14, 0.0, 0.0], "max": [0.24, 0.06, 0.2]}],
}
# In the simulator the per-particle bodies run as standalone CPU functions, in the CPU's loops
# inlined, which fastmath may contract differently; the incompressible solvers' array updates
# between kernels are NumPy's on the host and float64 loops on the device
# (kapka.sph.array_ops). On a GPU, FMA contraction and the reductions' order add float32
# round-off that grows over the steps. Any orchestration error (a wrong neighbour, order or
# array) shows orders of magnitude above these.
ROUND_OFF = 1e-5 if simulated() else 1e-4
DIFFUSION = {"simulation.solver": "wcsph", "wcsph.density_diffusion": 0.1}


def gpu_simulation(scene):
    from kapka.gpu_simulation import GpuSimulation

    return GpuSimulation(scene)


def test_the_gpu_sort_lists_the_cpus_neighbours_in_the_cpus_order():
    from kapka.sph.gpu_grid import GpuNeighbourSearch

    rng = np.random.default_rng(1)
    x = (rng.random((200, 3)) * [0.6, 0.6, 0.3]).astype(np.float32)
    x[5] = [2.0, 2.0, 2.0]  # outside the domain: dropped by both
    h = 0.08
    domain = GridGeometry.covering([0, 0, 0], [0.6, 0.6, 0.3], h / 2, 3)
    assert domain.cell_count > 1024  # two levels of the GPU's block scan
    cpu = NeighbourSearch(domain, h)
    inside, order, start = cpu.sort(x)
    xs = np.ascontiguousarray(x[inside][order])
    nbr, count = cpu.neighbours(xs, xs, start)

    gpu = GpuNeighbourSearch(domain, h)
    n, gpu_order, gpu_start = gpu.sort(cuda.to_device(x))
    assert n == inside.sum() == 199
    np.testing.assert_array_equal(gpu_order.copy_to_host()[:n], np.flatnonzero(inside)[order])
    gpu_nbr, gpu_count = gpu.neighbours(cuda.to_device(xs), gpu_start, cuda.to_device(np.arange(n)))
    gpu_count, gpu_nbr = gpu_count.copy_to_host(), gpu_nbr.copy_to_host()
    np.testing.assert_array_equal(gpu_count, count)
    for i in range(n):
        np.testing.assert_array_equal(gpu_nbr[i, : count[i]], nbr[i, : count[i]])


@pytest.mark.parametrize("n", [1, 5, 1024, 3000])
def test_the_gpu_scan_and_compaction_match_numpy(n):
    from kapka.sph.gpu_grid import exclusive_scan, flatnonzero

    values = np.random.default_rng(n).integers(0, 3, n).astype(np.int64)
    scanned = cuda.to_device(values)
    exclusive_scan(scanned)
    np.testing.assert_array_equal(scanned.copy_to_host(), np.cumsum(values) - values)
    flags = (values == 2).astype(np.int32)
    np.testing.assert_array_equal(
        flatnonzero(cuda.to_device(flags)).copy_to_host(), np.flatnonzero(flags)
    )


def test_the_gpu_reductions_match_the_cpus_and_see_a_nan():
    from kapka.sph.gpu_reductions import compression, max_norms
    from kapka.sph.time_step import max_norms as cpu_max_norms

    rng = np.random.default_rng(3)
    v, a = (rng.normal(size=(500, 3)).astype(np.float32) for _ in range(2))
    rho = (1000.0 + 20.0 * rng.normal(size=500)).astype(np.float32)
    np.testing.assert_allclose(
        max_norms(cuda.to_device(v), cuda.to_device(a)), cpu_max_norms(v, a), rtol=1e-6
    )
    excess = np.maximum(rho - 1000.0, 0.0)
    np.testing.assert_allclose(
        compression(cuda.to_device(rho), 1000.0), (excess.mean(), excess.max()), rtol=1e-6
    )
    v[7, 1] = np.nan
    assert all(np.isnan(max_norms(cuda.to_device(v), cuda.to_device(a))))


@pytest.mark.parametrize(
    "solver, tension",
    [
        ("wcsph", None),
        ("dfsph", None),
        ("iisph", None),
        ("wcsph", "akinci2013"),
        ("dfsph", "becker2007"),
    ],
)
def test_a_gpu_run_follows_the_cpu_run_step_for_step(solver, tension):
    overrides = {"simulation.solver": solver}
    if tension:  # a strong pull, so that it moves the particles within the few steps
        overrides |= {"fluid.surface_tension": 0.5, "fluid.surface_tension_model": tension}
    scene = kapka.load_scene("cube", TANK | overrides)
    tolerance = ROUND_OFF
    a, b = follow(scene, tolerance, steps=3)
    assert np.abs(a.velocity).max() > 0.01  # it moved: the comparison is not of a fluid at rest


@pytest.mark.parametrize("solver", ["wcsph", "dfsph"])
def test_a_periodic_channel_follows_the_cpu_run(solver):
    """The Poiseuille scene: periodic along x (wrapped cells, nearest images, positions put
    back through the opposite face, gravity's work along the axis)."""
    scene = kapka.load_scene("poiseuille_2d", {"simulation.solver": solver})
    scene = dataclasses.replace(
        scene, blocks=[dataclasses.replace(scene.blocks[0], velocity=[0.2, 0.0])]
    )
    tolerance = ROUND_OFF
    a, b = follow(scene, tolerance, steps=3)
    assert (a.position[:, 0] < 6e-4).all() and (b.position[:, 0] < 6e-4).all()


CYLINDER = [{"mesh": "cylinder", "scale": 0.5, "translate": [0.17, 0.0, 0.1]}]  # 6 particles


ADHESION = {
    "walls.adhesion": 0.1,
    "fluid.surface_tension": 0.07,
    "fluid.surface_tension_model": "akinci2013",
}


@pytest.mark.parametrize(
    ("solver", "walls"),
    [
        ("wcsph", {"walls.method": "akinci2012"}),
        ("dfsph", {"obstacles": CYLINDER}),
        ("wcsph", {"walls.method": "akinci2012"} | ADHESION),
        ("wcsph", {"obstacles": CYLINDER} | ADHESION),
    ],
)
def test_boundary_particles_follow_the_cpu_run(solver, walls):
    """Akinci 2012 walls, and a mesh obstacle's particles beside the density map's box
    walls (kapka.sph.boundary.combined), with and without adhesion to them (its pull in the
    steps, its potential in the compared energy)."""
    scene = kapka.load_scene("cube", TANK | {"simulation.solver": solver} | walls)
    a, b = follow(scene, ROUND_OFF, steps=3)
    sim = Simulation(scene)
    sim.compute_initial_density()
    particles = getattr(sim.boundary, "parts", (sim.boundary,))[-1]  # Akinci's
    assert particles.x.shape[0] > 0 and particles.near.shape[0] > 0  # in the fluid's reach


# a jet at 50 m/s into a tank whose outlet takes the lower corner of a small block at once:
# within a few steps layers are emitted, held, moved and let go, and particles leave
INFLOW = {
    "simulation.duration": 0.1,
    "container.max": [0.4, 0.3, 0.2],
    "fluid.particle_radius": 0.02,
    "blocks.0.min": [0.04, 0.04, 0.04],
    "blocks.0.count": [3, 3, 3],
    "inlets": [{"centre": [0.3, 0.15, 0.1], "width": 0.08, "velocity": [-50.0, 0.0, 0.0]}],
    "outlets": [{"min": [0.0, 0.0, 0.0], "max": [0.1, 0.1, 0.2]}],
}


def test_inlets_and_outlets_follow_the_cpu_run():
    """Under DFSPH, whose warm start grows with the emitted layers and shrinks with the
    outlet's particles (the bookkeeping is the solvers' common code)."""
    scene = kapka.load_scene("cube", INFLOW | {"simulation.solver": "dfsph"})
    a, b = follow(scene, ROUND_OFF, steps=6)
    cpu = Simulation(scene)  # what the steps did, so that the comparison covers it
    cpu.compute_initial_density()
    for _ in range(6):
        cpu.step()
    assert cpu.stats.particles_out > 0 and cpu.stats.particles_in > 0
    assert cpu.inflow_energy > 0 and (cpu.release > cpu.time).any()


@pytest.mark.parametrize("where", ["tank", "inflow"])
def test_wcsph_with_density_diffusion_follows_the_cpu_run(where):
    """The continuity equation's fluid densities, carried from step to step (and grown with
    an inlet's layers), are the CPU's to round-off, not just to a warm start's 10%."""
    scene = kapka.load_scene("cube", (TANK if where == "tank" else INFLOW) | DIFFUSION)
    a, b = follow(scene, ROUND_OFF, steps=6)
    rho0 = scene.fluid.rest_density
    np.testing.assert_allclose(
        b.state["fluid_density"], a.state["fluid_density"], atol=ROUND_OFF * rho0
    )
    assert np.abs(a.velocity).max() > 0.01
    share = a.state["fluid_density"]
    # set for every particle but a layer the inlet emitted in the last step (its next density
    # starts it at rho0 less the wall's share)
    assert ((share > 0.5 * rho0) | (share == 0)).all() and (share > 0).mean() > 0.8


def follow(scene, tolerance: float, steps: int):
    """Run ``scene`` on the CPU and the GPU for ``steps`` steps, compare every step's length
    and iterations and the end's fields, warm start and energy; returns both last frames."""
    cpu, gpu = Simulation(scene), gpu_simulation(scene)
    for sim in (cpu, gpu):
        sim.compute_initial_density()
    for _ in range(steps):
        assert gpu.step() == pytest.approx(cpu.step(), rel=max(tolerance, 1e-12))
        assert gpu.solver.diagnostics == cpu.solver.diagnostics  # the solvers' iterations
    a, b = cpu.frame(), gpu.frame()
    np.testing.assert_array_equal(a.ids, b.ids)
    diameter = 2 * scene.fluid.particle_radius
    assert np.abs(a.position - b.position).max() <= tolerance * diameter
    assert np.abs(a.velocity - b.velocity).max() <= tolerance * max(np.abs(a.velocity).max(), 1e-9)
    assert np.abs(a.density - b.density).max() <= tolerance * scene.fluid.rest_density
    scale = max(scene.fluid.rest_density * 9.81 * 0.3, np.abs(a.pressure).max())  # a head
    assert np.abs(a.pressure - b.pressure).max() <= tolerance * scale
    # the warm start followed the particles on the GPU: an iterative solve's result, stopped
    # at the solver's tolerance, it agrees to about 1% of its largest value in the channel,
    # not to round-off; a warm start left behind by the sort would be off by its whole size
    for name in cpu.solver.carried:
        largest = np.abs(a.state[name]).max()
        np.testing.assert_allclose(b.state[name], a.state[name], atol=0.1 * largest)
    assert gpu.stats.wall_crossings == cpu.stats.wall_crossings
    cpu.check_energy(), gpu.check_energy()  # the budget's start, then its value now
    assert gpu.energy() == pytest.approx(cpu.energy(), rel=max(tolerance, 1e-6))
    assert gpu.body_work == pytest.approx(cpu.body_work, rel=max(tolerance, 1e-9), abs=1e-30)
    for name in ("particles_in", "particles_out", "particles_lost"):
        assert getattr(gpu.stats, name) == getattr(cpu.stats, name)
    for name in ("inflow_energy", "outflow_energy"):
        assert getattr(gpu, name) == pytest.approx(getattr(cpu, name), rel=max(tolerance, 1e-9))
    return a, b


def test_kapka_simulate_device_cuda_records_the_cpus_frames(tmp_path):
    short = TANK | {"simulation.duration": 0.002, "simulation.output_rate": 1000.0}
    (tmp_path / "tank.toml").write_text(kapka.load_scene("cube", short).to_toml())
    for device in ("cpu", "cuda"):
        args = ("simulate", "tank.toml", "--device", device, "-o", f"{device}.nk", "--quiet")
        result = kapka_cli(*args, cwd=tmp_path)
        assert result.returncode == 0, result.stderr
    with (
        kapka.Recording.open(tmp_path / "cpu.nk") as a,
        kapka.Recording.open(tmp_path / "cuda.nk") as b,
    ):
        assert a.frame_count == b.frame_count == 3
        assert b.scene.simulation.device == "cuda"
        for k in range(a.frame_count):
            fa, fb = a.frame(k), b.frame(k)
            assert np.abs(fa.position - fb.position).max() <= ROUND_OFF * 0.04


def test_frames_come_back_through_reused_pinned_buffers_without_aliasing_them():
    sim = gpu_simulation(kapka.load_scene("cube", TANK))
    sim.compute_initial_density()
    first = sim.frame(0)
    kept = first.position.copy()
    buffers = dict(sim._pinned)
    assert buffers and all(b.flags.c_contiguous for b in buffers.values())
    for _ in range(3):
        sim.step()
    second = sim.frame(1)
    assert all(sim._pinned[key] is buffer for key, buffer in buffers.items())  # reused
    np.testing.assert_array_equal(first.position, kept)  # the earlier frame did not change
    assert np.abs(second.position - first.position).max() > 0


def test_a_scene_the_gpu_cannot_run_yet_is_refused_in_one_line(tmp_path):
    result = kapka_cli(
        "simulate",
        "float",
        "--device",
        "cuda",
        cwd=tmp_path,
    )
    assert_one_line_error(result, "--device cuda does not run rigid bodies yet")
    assert not (tmp_path / "simulation.nk").exists()


@pytest.mark.skipif(not simulated(), reason="this machine has a GPU")
@pytest.mark.parametrize("command", [["simulate", "cube"], ["validate", "--quick"], ["bench"]])
def test_without_a_gpu_device_cuda_is_a_one_line_error(tmp_path, command):
    env = dict(os.environ, NUMBA_ENABLE_CUDASIM="0")
    result = subprocess.run(
        [sys.executable, "-m", "kapka", *command, "--device", "cuda"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env=env,
        timeout=300,
    )
    if "numba-cuda" in result.stderr and "install" in result.stderr:
        assert_one_line_error(result, "pip install 'kapka[gpu]'")
    else:
        assert_one_line_error(result, "--device cuda: no CUDA GPU found")
    assert not any(tmp_path.iterdir())  # no recording, no report


def test_every_kernel_compiles_for_an_h100():
    pytest.importorskip("nvidia.cuda_nvcc", reason="NVVM (numba-cuda[cu12]) is not installed")
    script = Path(__file__).with_name("gpu_compile.py")
    env = dict(os.environ, NUMBA_ENABLE_CUDASIM="0")
    result = subprocess.run(
        [sys.executable, str(script), json.dumps(TANK)],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
    )
    assert result.returncode == 0, result.stderr[-3000:]
    compiled = dict(line.split() for line in result.stdout.splitlines())
    for body in (
        "kappa_step_of",
        "apply_kappa_of",
        "density_and_factor_of",
        "pressure_update_of",
        "surface_normal_of",
        "pair_force_of",
        "colour_gradient_of",
        "smooth_of",
        "curvature_force_of",
        "area_of",
        "energy_of",
        "acceleration_of",
        "pair_row_of",
        "density_and_pressure_of",
        "fluid_share_of",
        "density_rate_of",
        "total_density_of",
        "wall_force_of",
        "adhesion_sum_of",
        "solid_sum_of",
        "neighbours_of",
        "periodic_neighbours_of",
        "wrap_of",
        "add_scaled_row",
        "affine_value",
        "project_particle",
        "block_scan",
        "scatter",
    ):
        assert int(compiled[body]) > 1000, body  # PTX of a real kernel, not an empty one


def test_the_gui_and_the_cli_refuse_the_same_scenes_for_the_gpu():
    from kapka.gpu_simulation import gpu_refusal

    assert gpu_refusal(kapka.load_scene("cube", TANK)) is None
    message = gpu_refusal(kapka.load_scene("float", {"simulation.solver": "wcsph"}))
    assert message.startswith("--device cuda does not run rigid bodies yet"), message
    accepted = {name for name in builtin_scenes() if not gpu_refusal(kapka.load_scene(name))}
    assert accepted == {  # as the manual lists them
        "cube", "dam_break", "dam_break_2d", "dam_break_box", "dam_break_obstacle", "droplet",
        "hydrostatic", "poiseuille_2d", "pour", "ramp",
    }  # fmt: skip
