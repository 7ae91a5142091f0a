"""``kapka validate``: run the validation cases and write a report (Markdown and PNG plots).

Each case compares kapka with an analytic solution or an experiment and ends in a pass/fail
line with its error; ``--quick`` runs coarse versions in a few minutes. The reference data are
the tables in tests/data (Martin & Moyce 1952) and the formulas in the docstrings.
"""

from __future__ import annotations

import contextvars
import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from .runner import new_simulation, simulate
from .scene import load_scene
from .simulation import SimulationBlowup
from .sph.solvers import SOLVERS

PRESSURE_TOLERANCE = 0.02  # of rho0 g H: the hydrostatic case's line (issue 11)
MM_SHIFT = 0.175  # release delay of Martin & Moyce's gate in T, as Lethe's validation uses


@dataclass
class CaseResult:
    """One validation case: a verdict line, a figure and a Markdown table."""

    title: str
    passed: bool
    line: str
    figure: str = ""
    table: list[str] = field(default_factory=list)
    notes: str = ""
    log: list[str] = field(default_factory=list)  # its progress lines, run as a Dask task


def reference_table(name: str) -> np.ndarray:
    """A packaged reference CSV (kapka/data): comment lines, a header line, numbers."""
    text = resources.files("kapka.data").joinpath(name).read_text()
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.startswith("#")]
    return np.array([[float(v) for v in ln.split(",")] for ln in lines[1:]])


def _save(fig, path: Path) -> None:
    """Write a finished figure to ``path`` and free it."""
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    _plt().close(fig)


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _tolerance(scene) -> float | None:
    """The average density error the scene's solver iterates to (None: WCSPH)."""
    name = scene.simulation.solver
    return SOLVERS[name].tolerance(scene.solver_settings(name))


DEVICE = contextvars.ContextVar("device", default="cpu")  # where run_validation runs the cases


def _run(scene, on_frame) -> tuple:
    """Simulate ``scene`` on DEVICE; returns its statistics, the simulation and "" or, for a
    run that became unstable, the reason (the case then fails with it instead of stopping).
    A case the GPU cannot run yet raises GpuUnavailable."""
    settings = dataclasses.replace(scene.simulation, device=DEVICE.get())
    scene = dataclasses.replace(scene, simulation=settings)
    sim = new_simulation(scene)
    try:
        simulate(scene, on_frame=on_frame, simulation=sim)
    except SimulationBlowup as exc:
        return sim.stats, sim, str(exc).split(": ", 1)[1]
    return sim.stats, sim, ""


def _verdict(ok: bool, failure: str) -> str:
    """A table row's verdict: pass, FAIL, or FAIL with the reason the run became unstable."""
    if ok:
        return "pass"
    return f"FAIL: {failure}" if failure else "FAIL"


# ----------------------------------------------------------------------------- hydrostatic


@dataclass
class ColumnRun:
    """One resting column of the hydrostatic case: its time-averaged profile and errors."""

    particles: int
    centres: np.ndarray  # mean heights of the binned layers kept (m), bottom first
    deviation: np.ndarray  # their mean pressure minus rho0 g (H - y), over rho0 g H
    probe: float  # the floor probe's mean / (rho0 g H) - 1
    density_error: float
    tolerance: float | None  # the solver's density tolerance (None: WCSPH)
    failure: str
    seconds: float

    @property
    def worst(self) -> float:
        """The largest |deviation| (NaN without a layer)."""
        return float(np.abs(self.deviation).max()) if self.deviation.size else math.nan

    @property
    def bottom(self) -> float:
        """The floor layer's |deviation|."""
        return float(abs(self.deviation[0])) if self.deviation.size else math.nan


def resting_column(
    dim: int, solver: str, radius: float, settings: dict | None = None, strip: int = 0
) -> ColumnRun:
    """The scene ``hydrostatic`` (0.2 m wide, 0.4 m deep; in 3D 0.2 x 0.4 x 0.2 m) at particle
    radius ``radius`` under ``solver``: pressures averaged over the last simulated second in
    bins one particle spacing tall, against rho0 g (H - y) below the top two layers (H: the
    settled surface, lowered by rho0 g H^2 / 2k by WCSPH's linear EOS), and a pressure probe on
    the floor's centre against rho0 g H; ``settings``: more of the scene's settings; ``strip``:
    the particles within that many spacings of a side wall left out of the bins."""
    floor_centre = [0.1, 0.0, 0.1][:dim]
    overrides = {
        "fluid.particle_radius": radius,
        "simulation.solver": solver,
        "probes": [{"kind": "pressure", "at": floor_centre, "name": "floor"}],
        **(settings or {}),
    }
    if dim == 3:
        overrides.update(
            {
                "dimension": 3,
                "container.min": [0, 0, 0],
                "container.max": [0.2, 0.5, 0.2],
                "blocks": [{"min": [0, 0, 0], "max": [0.2, 0.4, 0.2]}],
            }
        )
    scene = load_scene("hydrostatic", overrides)
    rho0, g, k = scene.fluid.rest_density, scene.gravity, scene.fluid.stiffness
    tolerance = _tolerance(scene)
    fill, s = 0.4, scene.spacing
    surface = fill * (1 - rho0 * g * fill / (2 * k)) if tolerance is None else fill
    far = scene.blocks[0].max
    bins = np.arange(0.0, fill + s, s)
    sums, heights = np.zeros(len(bins)), np.zeros(len(bins))
    counts, errors, floor = np.zeros(len(bins)), [], []
    since = scene.simulation.duration - 1.0

    def on_frame(frame, sim):
        if frame.time >= since - 1e-9:
            x = frame.position
            inside = np.ones(len(x), bool)
            for axis in (0, 2)[: dim - 1]:  # the side walls, at 0 and at the block's far side
                inside &= (x[:, axis] > strip * s) & (x[:, axis] < far[axis] - strip * s)
            which = np.clip(np.digitize(x[inside, 1], bins) - 1, 0, len(bins) - 1)
            np.add.at(sums, which, frame.pressure[inside])
            np.add.at(heights, which, x[inside, 1])
            np.add.at(counts, which, 1)
            errors.append(frame.density_error)
            floor.append(frame.probes[0])

    t0 = time.perf_counter()
    stats, _, failure = _run(scene, on_frame)
    keep = counts > 0
    centres = np.zeros(len(bins))
    centres[keep] = heights[keep] / counts[keep]  # mean height of the binned particles
    keep &= centres < surface - 2 * s
    profile = sums[keep] / counts[keep]
    exact = rho0 * g * (surface - centres[keep])
    head = rho0 * g * surface
    return ColumnRun(
        particles=stats.particles,
        centres=centres[keep],
        deviation=(profile - exact) / head,
        probe=float(np.mean(floor) / head - 1.0) if floor else math.nan,
        density_error=float(np.mean(errors)) if errors else math.nan,
        tolerance=tolerance,
        failure=failure,
        seconds=time.perf_counter() - t0,
    )


HYDROSTATIC_RADII = (0.01, 0.005)  # m: the hydrostatic case's two resolutions (quick: the first)
# every solver at its defaults, and WCSPH with the density diffusion of DualSPHysics' default
HYDROSTATIC_RUNS = (
    *((solver, solver, {}) for solver in SOLVERS),
    ("wcsph + diffusion", "wcsph", {"wcsph.density_diffusion": 0.1}),
)


def hydrostatic(out: Path, quick: bool, log: Callable[[str], None]) -> CaseResult:
    """Resting column, 2D and 3D, every solver and WCSPH with density diffusion
    (``HYDROSTATIC_RUNS``), at two resolutions (:func:`resting_column`).

    Every run passes when, at each resolution, every bin below the top two particle layers,
    the floor's included, is within ``PRESSURE_TOLERANCE`` (2%) of rho0 g H, and so is the
    floor probe (issue 11); when its profile error is smaller at the finer resolution than at
    the coarser (convergence); and, with a tolerance (DFSPH, IISPH), when its average density
    error stays below that tolerance plus 0.05%.
    """
    plt = _plt()
    radii = HYDROSTATIC_RADII[:1] if quick else HYDROSTATIC_RADII
    panels = [(dim, *run) for dim in (2, 3) for run in HYDROSTATIC_RUNS]
    fig, axes = plt.subplots(1, len(panels), figsize=(4 * len(panels), 4.5), sharey=True)
    rows, passed = [], True
    for ax, (dim, label, solver, settings) in zip(axes, panels, strict=True):
        coarser = None
        for radius, marker in zip(radii, "os", strict=False):
            run = resting_column(dim, solver, radius, settings)
            ok = run.worst < PRESSURE_TOLERANCE and abs(run.probe) < PRESSURE_TOLERANCE
            ok &= not run.failure
            if run.tolerance is not None:
                ok &= run.density_error < run.tolerance + 0.0005
            change = "-"
            if coarser is not None:
                ok &= run.worst < coarser
                change = f"{100 * (run.worst - coarser):+.2f}%"
            coarser = run.worst
            passed &= ok
            rows.append(
                f"| {dim}D | {label} | {1000 * radius:g} mm ({run.particles:,}) | "
                f"{100 * run.worst:.2f}% | {change} | {100 * run.bottom:.2f}% | "
                f"{100 * run.probe:+.2f}% | {100 * run.density_error:.4f}% | "
                f"{_verdict(ok, run.failure)} |"
            )
            log(
                f"  hydrostatic {dim}D {label} r = {1000 * radius:g} mm: profile error "
                f"{100 * run.worst:.2f}% of rho0 g H, floor layer {100 * run.bottom:.2f}%, floor "
                f"probe {100 * run.probe:+.2f}%, density error {100 * run.density_error:.4f}% "
                f"({run.seconds:.0f} s)"
            )
            ax.plot(
                100 * run.deviation,
                run.centres,
                marker + "-",
                ms=3,
                lw=0.5,
                mfc="none",
                label=f"r = {1000 * radius:g} mm",
            )
        for line in (-100 * PRESSURE_TOLERANCE, 0.0, 100 * PRESSURE_TOLERANCE):
            ax.axvline(line, color="k", lw=0.8, ls="-" if line == 0.0 else "--")
        ax.set_title(f"{dim}D {label.upper()}")
        ax.set_xlabel("p - rho0 g (H - y) [% of rho0 g H]")
    axes[0].set_ylabel("y [m]")
    axes[0].legend()
    _save(fig, out / "hydrostatic.png")
    return CaseResult(
        "Hydrostatic column",
        passed,
        f"{'PASS' if passed else 'FAIL'}: every solver's profile below the top two layers, "
        "the floor layer included, and its floor probe within 2% of rho0 g H at "
        f"{' and '.join(f'r = {1000 * r:g} mm' for r in radii)}"
        f"{', the profile error shrinking with r' if len(radii) > 1 else ''}; DFSPH's and "
        "IISPH's average density error below their tolerance + 0.05%",
        "hydrostatic.png",
        [
            "| case | solver | particle radius (particles) | max profile error (of rho0 g H) | "
            "change from the coarser | floor layer | floor probe against rho0 g H | "
            "average density error | verdict |",
            "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
            *rows,
        ],
        "Pressures averaged over the last simulated second in bins one particle spacing tall. "
        "DFSPH's and IISPH's walls are the fluid's mirror image with WCSPH's hydrostatic head "
        "(kapka.sph.solvers.pressure_terms); DFSPH's pressure is rho0 times its solvers' "
        "kappa. IISPH solves to 0.01% (SPlisHSPlasH's default): at the paper's 0.1% its 3D "
        "column moves and reads 9.5-36% low at its floor from run to run. The floor "
        "probe is the Shepard-normalised wall point rule of kapka.sph.probes. In 2D the "
        "profile error grows with resolution: with h = 2 D a layer's only neighbours along "
        "gravity are the layers above and below it, so its own pressure cancels from its force "
        "and odd and even layers form two columns whose offset only the floor sets, the "
        "staircase of the plot, while above the floor's layers the column loses its lattice "
        "(manual section 8; issue 11). WCSPH's density diffusion "
        "(wcsph.density_diffusion, kapka.sph.density_diffusion; off by default) smooths it "
        "away.",
    )


# ----------------------------------------------------------------------------- dam break


def front_convergence(fronts: list[np.ndarray]) -> tuple[list[float], float, np.ndarray | None]:
    """Self-convergence of fronts at the same times, one array per resolution, each twice as
    fine as the one before: the largest relative change from each to the next, the order
    p = log2(e_1 / e_2) of the last two largest changes e and the Richardson limit
    Z_fine + (Z_fine - Z_mid) / (2^p - 1) (NaN and None with fewer than three, or with a
    change that did not shrink)."""
    pairs = list(zip(fronts[:-1], fronts[1:], strict=True))
    changes = [float(np.max(np.abs(f / c - 1))) for c, f in pairs]
    steps = [float(np.max(np.abs(f - c))) for c, f in pairs]
    if len(steps) < 2 or not 0 < steps[-1] < steps[-2]:
        return changes, math.nan, None
    order = math.log2(steps[-2] / steps[-1])
    fine, mid = fronts[-1], fronts[-2]
    return changes, order, fine + (fine - mid) / (2**order - 1)


def dam_break(out: Path, quick: bool, log: Callable[[str], None]) -> CaseResult:
    """Martin & Moyce (1952), n^2 = 2: surge front Z(T) and residual column H(tau), every
    solver at three resolutions (two for --quick). Pass: front within 10% for T in [0.5, 2.5]
    after the gate delay (the unshifted error is reported too), the residual column within
    10%, and, with three resolutions, each solver's front changing less from a/50 to a/100
    than from a/25 to a/50 (:func:`front_convergence`)."""
    plt = _plt()
    front_ref = reference_table("mm1952_n2eq2_a2.25in_front_table2.csv")
    height_ref = reference_table("mm1952_n2eq2_a2.25in_height_table6.csv")
    a = 0.05715
    resolutions = (25, 50) if quick else (25, 50, 100)
    fig, (ax_front, ax_height) = plt.subplots(1, 2, figsize=(13, 4.8))
    ax_front.plot(front_ref[:, 0], front_ref[:, 1], "ks", label="Martin & Moyce 1952")
    ax_height.plot(height_ref[:, 0], height_ref[:, 1], "ks", label="Martin & Moyce 1952")
    rows, passed, limit_leads = [], True, []
    window = (front_ref[:, 0] >= 0.5) & (front_ref[:, 0] <= 2.5)
    t_ref, z_ref = front_ref[window].T
    for solver in SOLVERS:
        at_reference = []  # the front at the table's times, one row per resolution
        for n in resolutions:
            scene = load_scene(
                "dam_break_2d",
                {
                    "simulation.solver": solver,
                    "fluid.particle_radius": a / (2 * n),
                    "probes": [{"kind": "height", "at": [a / 40, 0.0], "name": "back_wall"}],
                },
            )
            g = scene.gravity
            times, fronts, heights = [], [], []

            def on_frame(frame, sim, times=times, fronts=fronts, heights=heights):
                times.append(frame.time)
                fronts.append(frame.position[:, 0].max() / a)
                heights.append(frame.probes[0] / (2 * a))

            t0 = time.perf_counter()
            stats, _, failure = _run(scene, on_frame)
            t = np.array(times)
            big_t, tau = t * math.sqrt(2 * g / a), t * math.sqrt(g / a)
            at_reference.append(np.interp(t_ref - MM_SHIFT, big_t, fronts))
            shifted = np.abs(at_reference[-1] - z_ref) / z_ref
            raw = np.abs(np.interp(t_ref, big_t, fronts) - z_ref) / z_ref
            h_mask = height_ref[:, 0] <= tau[-1]
            h_err = (
                np.abs(np.interp(height_ref[h_mask, 0], tau, heights) - height_ref[h_mask, 1])
                / height_ref[h_mask, 1]
            )
            changes, order, limit = front_convergence(at_reference)
            change = f"{100 * changes[-1]:.1f}%" if changes else "-"
            converging = len(changes) < 2 or not math.isnan(order)
            ok = (
                shifted.max() < 0.10
                and h_err.max(initial=0.0) < 0.10
                and converging
                and not failure
            )
            passed &= ok
            label = f"{solver.upper()} a/{n}"
            verdict = _verdict(ok, failure)
            rows.append(
                f"| {solver} | a/{n} ({stats.particles:,}) | {100 * shifted.max():.1f}% |"
                f" {100 * raw.max():.1f}% | {change} | {100 * h_err.max(initial=0.0):.1f}% |"
                f" {verdict} |"
            )
            log(
                f"  dam break {label}: front error {100 * shifted.max():.1f}% "
                f"(unshifted {100 * raw.max():.1f}%, change {change}) "
                f"({time.perf_counter() - t0:.0f} s)"
            )
            ax_front.plot(big_t + MM_SHIFT, fronts, label=label)
            ax_height.plot(tau, heights, label=label)
        if limit is not None:
            error = np.abs(limit - z_ref) / z_ref
            limit_leads.append(error.max() > shifted.max())
            rows.append(
                f"| {solver} | limit (Richardson, order {order:.2f}) | {100 * error.max():.1f}% "
                f"(T = {t_ref[error.argmax()]:.2f}) | - | - | - | - |"
            )
    ax_front.set(
        xlabel="T = t sqrt(2g/a) (+ 0.175 gate delay)",
        ylabel="Z = z/a",
        xlim=(0, 3.5),
        ylim=(1, 4.5),
        title="surge front",
    )
    ax_height.set(
        xlabel="tau = t sqrt(g/a)",
        ylabel="H = h/(2a)",
        xlim=(0, 3),
        title="residual column at the back wall",
    )
    ax_front.legend(fontsize=8)
    ax_height.legend(fontsize=8)
    _save(fig, out / "dam_break.png")
    return CaseResult(
        "2D dam break (Martin & Moyce 1952)",
        passed,
        f"{'PASS' if passed else 'FAIL'}: surge front within 10% for T in [0.5, 2.5], "
        "residual column within 10%, fronts converging with resolution",
        "dam_break.png",
        [
            "| solver | resolution (particles) | front error (gate delay applied) | front error "
            "(raw) | front change from the coarser | residual height error | verdict |",
            "| --- | --- | --- | --- | --- | --- | --- |",
            *rows,
        ],
        "Martin & Moyce released the column with a gate that took a finite time; like Lethe's "
        "validation of the same case, simulated times are shifted by T = 0.175. The residual "
        "height is measured by a height probe at x = a/40. The walls take water's viscosity "
        "(no slip at their surface); the fluid's 1e-4 m^2/s is a numerical viscosity. With the "
        "walls at that 1e-4 as well, their boundary layer held the column at the back wall "
        "(residual error 71% / 118% at a/50 / a/100 under WCSPH). Front change: the largest "
        "change of the front at the table's times from the next coarser resolution, relative; "
        "the limit row extrapolates the three resolutions to zero spacing (Richardson, with "
        "the order their changes show)."
        + (
            " Every solver's limit is farther from the experiment than its finest run: what "
            "remains is a difference between the model and the experiment, not the resolution; "
            "it is largest early (the limit rows' T), while the gate opens, which a constant "
            "shift only approximates (issue 11 asks for 5% at a/100)."
            if limit_leads and all(limit_leads)
            else ""
        ),
    )


# ----------------------------------------------------------------------------- energy


def inviscid_energy(out: Path, quick: bool, log: Callable[[str], None]) -> CaseResult:
    """Water without viscosity in a closed tank can only lose energy: Martin & Moyce's dam
    break with no viscosity in the fluid or at the walls, every solver at two resolutions, and
    (full report) Kleefsman's 3D dam break against a box. Pass: the run completes (the energy
    budget never stops it), no particle is lost and the energy (kinetic, gravitational,
    compression, kapka.simulation) never rises above its start by more than the resolution's
    band (the whole fluid one particle diameter higher), and no particle ends a step inside a
    wall."""
    plt = _plt()
    a = 0.05715
    inviscid = {"fluid.viscosity": 0.0, "walls.viscosity": 0.0, "simulation.duration": 1.0}
    runs = [
        (
            f"{solver.upper()} 2D a/{n}",
            "dam_break_2d",
            solver,
            {"fluid.particle_radius": a / (2 * n)},
        )
        for solver in SOLVERS
        for n in ((25, 50) if quick else (50, 100))
    ]
    if not quick:
        runs += [
            (f"{solver.upper()} 3D box", "dam_break_obstacle", solver, {"simulation.duration": 2.0})
            for solver in SOLVERS
        ]
    fig, ax = plt.subplots(figsize=(7, 4.5))
    rows, passed = [], True
    for label, name, solver, overrides in runs:
        scene = load_scene(name, {**inviscid, **overrides, "simulation.solver": solver})
        times, energies = [], []

        def on_frame(frame, sim, times=times, energies=energies):
            times.append(frame.time)
            energies.append(sim.energy())

        t0 = time.perf_counter()
        stats, sim, failure = _run(scene, on_frame)
        e = np.array(energies) / energies[0]
        gained = e.max() > 1.0 + sim.energy_band() / energies[0]
        ok = not (failure or stats.particles_lost or gained or stats.wall_crossings)
        verdict = _verdict(ok, failure)
        passed &= ok
        rows.append(
            f"| {label} | {stats.particles:,} | {e.max():.3f} | {e[-1]:.3f} (t = {times[-1]:.2f} s)"
            f" | {stats.particles_lost} | {stats.wall_crossings:,} | {stats.wall_contacts:,} |"
            f" {verdict} |"
        )
        log(
            f"  energy {label}: largest {e.max():.3f}, last {e[-1]:.3f} of the start, "
            f"{stats.particles_lost} lost, {verdict} ({time.perf_counter() - t0:.0f} s)"
        )
        ax.plot(times, e, label=label)
    ax.set(xlabel="t (s)", ylabel="E / E(0)", title="energy without viscosity")
    ax.legend(fontsize=8)
    _save(fig, out / "energy.png")
    return CaseResult(
        "Energy without viscosity",
        passed,
        f"{'PASS' if passed else 'FAIL'}: no gain of energy, no particle lost or inside a wall, "
        "run completes",
        "energy.png",
        [
            "| run | particles | largest E / E(0) | last E / E(0) | lost | wall crossings |"
            " wall contacts | verdict |",
            "| --- | --- | --- | --- | --- | --- | --- | --- |",
            *rows,
        ],
        "E counts kinetic, gravitational (from the floor) and WCSPH's compression energy. "
        "Without viscosity WCSPH's dissipation is its artificial viscosity "
        "(wcsph.artificial_viscosity = 0.02); without it the a/25 case doubled its energy in "
        "0.6 s. Wall crossings: times a particle ended a step inside a wall; wall contacts: "
        "times the walls' contact (half a particle radius off a wall) stopped a particle that "
        "their pressure did not, a film or jet below the rest density (kapka.sph.boundary."
        "koschier2017).",
    )


# ----------------------------------------------------------------------------- Poiseuille


def poiseuille_velocity(y, t: float, width: float, nu: float, force: float, terms: int = 100):
    """Plane Poiseuille flow started from rest (Morris, Fox & Zhu 1997, Eq. 21): plates at
    y = 0 and y = width, body force ``force`` along x,
    u(y, t) = F y (L - y) / (2 nu) - sum_n 4 F L^2 / (nu pi^3 (2n+1)^3) sin((2n+1) pi y / L)
    exp(-(2n+1)^2 pi^2 nu t / L^2)."""
    y = np.asarray(y, float)
    u = force / (2 * nu) * y * (width - y)
    for n in range(terms):
        m = 2 * n + 1
        u -= (
            4 * force * width**2 / (nu * math.pi**3 * m**3)
            * np.sin(m * math.pi * y / width)
            * math.exp(-(m**2) * math.pi**2 * nu * t / width**2)
        )  # fmt: skip
    return u


def poiseuille(out: Path, quick: bool, log: Callable[[str], None]) -> CaseResult:
    """Plane Poiseuille flow (kapka's poiseuille_2d scene: Morris et al. 1997's channel,
    periodic along x), every solver at two or three resolutions, against the analytic
    u(y, t). Pass: the steady profile (t = 1 s, ten decay times) within 2% of u_max."""
    plt = _plt()
    counts = (10, 20) if quick else (10, 20, 40)
    channel = load_scene("poiseuille_2d")
    width = channel.container.max[1] - channel.container.min[1]
    nu, force = channel.fluid.viscosity, channel.gravity_vector[0]
    u_max = force * width**2 / (8 * nu)
    fig, (ax_profile, ax_error) = plt.subplots(1, 2, figsize=(12, 4.5))
    rows, passed = [], True
    for solver in SOLVERS:
        for n in counts:
            scene = load_scene(
                "poiseuille_2d",
                {"simulation.solver": solver, "fluid.particle_radius": width / (2 * n)},
            )
            times, errors = [], []
            last = {}

            def on_frame(frame, sim, times=times, errors=errors, last=last):
                y, u = frame.position[:, 1], frame.velocity[:, 0]
                exact = poiseuille_velocity(y, frame.time, width, nu, force)
                times.append(frame.time)
                errors.append(float(np.abs(u - exact).max()) / u_max)
                last.update(y=y, u=u, t=frame.time)

            t0 = time.perf_counter()
            stats, _, failure = _run(scene, on_frame)
            steady, worst = errors[-1], max(errors[1:], default=math.nan)
            ok = steady < 0.02 and not failure and not stats.particles_lost
            passed &= ok
            rows.append(
                f"| {solver} | {n} ({stats.particles:,}) | {stats.steps:,} | "
                f"{100 * steady:.2f}% | {100 * worst:.2f}% | {_verdict(ok, failure)} |"
            )
            log(
                f"  Poiseuille {solver} {n} layers: steady error {100 * steady:.2f}%, "
                f"largest {100 * worst:.2f}% of u_max ({time.perf_counter() - t0:.0f} s)"
            )
            ax_error.plot(times, 100 * np.array(errors), label=f"{solver.upper()} {n} layers")
            if n == counts[-1]:
                ax_profile.plot(last["u"] / u_max, last["y"] / width, ".", ms=3,
                                label=f"{solver.upper()} {n} layers")  # fmt: skip
    y = np.linspace(0.0, width, 101)
    for t in (0.05, 0.1, 0.2, 1.0):
        exact = poiseuille_velocity(y, t, width, nu, force) / u_max
        ax_profile.plot(exact, y / width, "k-", lw=0.8)
    ax_profile.set(xlabel="u / u_max", ylabel="y / L", title="profile at t = 1 s (lines: exact)")
    ax_error.set(xlabel="t (s)", ylabel="largest error (% of u_max)", title="error over time")
    ax_profile.legend(fontsize=8)
    ax_error.legend(fontsize=7)
    _save(fig, out / "poiseuille.png")
    return CaseResult(
        "Poiseuille flow (Morris et al. 1997)",
        passed,
        f"{'PASS' if passed else 'FAIL'}: steady profile within 2% of u_max for every solver "
        "and resolution",
        "poiseuille.png",
        [
            "| solver | layers across (particles) | steps | steady error (t = 1 s) | largest "
            "error over the run | verdict |",
            "| --- | --- | --- | --- | --- | --- |",
            *rows,
        ],
        "Water (nu = 1e-6 m^2/s) between plates 1 mm apart, driven by a body force along the "
        "periodic x axis (Re = 1). Errors are the largest deviation of any particle's u from "
        "the analytic series at that time, in units of the steady centre speed. The walls' "
        "friction mirrors the velocity into the wall (no slip at its surface); the Laplacian "
        "is Morris et al.'s, normalised on the particles' lattice (kapka.sph.viscosity). The "
        "incompressible solvers let the sheared lattice's layers shift by about 1% of a "
        "spacing, which costs them accuracy at the finest resolution.",
    )


# ----------------------------------------------------------------------------- droplet


def quadrupole(points: np.ndarray, dimension: int = 3) -> float:
    """The n = 2 deformation about the centre along the last axis (z in 3D, y in 2D):
    <z^2> - (<x^2> + <y^2>) / 2, or <y^2> - <x^2> (0 for a ball or disc and for a cube or
    square, whose deformation is n = 4 and higher)."""
    x = points[:, :dimension] - points[:, :dimension].mean(axis=0)
    square = (x**2).mean(axis=0)
    return float(square[-1] - square[:-1].mean())


def _vertex(t: np.ndarray, q: np.ndarray, k: int) -> tuple[float, float]:
    """Time and value of the parabola through the samples k - 1, k, k + 1 at its vertex."""
    bend = q[k - 1] - 2.0 * q[k] + q[k + 1]
    shift = 0.5 * (q[k - 1] - q[k + 1]) / bend if bend else 0.0
    step = 0.5 * (t[k + 1] - t[k - 1])
    return float(t[k] + shift * step), float(q[k] - 0.25 * (q[k - 1] - q[k + 1]) * shift)


def first_swing(t: np.ndarray, q: np.ndarray) -> tuple[float, float]:
    """(period, decay) of an oscillation released from its largest deformation q[0]: the
    period from the first opposite extreme to the next same-signed one (twice their time
    apart), each extreme the vertex of the parabola through its three samples; the decay per
    half period the ratio of the swing between those two extremes to the swing from q[0] to
    the first, whatever value the oscillation is centred on; NaN if there is none."""
    sign = np.sign(q[0])
    turn = [k for k in range(1, len(q) - 1) if sign * q[k] <= sign * q[k - 1]
            and sign * q[k] < sign * q[k + 1] and sign * q[k] < 0]  # fmt: skip
    if not turn:
        return math.nan, math.nan
    low = turn[0]
    back = [k for k in range(low + 1, len(q) - 1) if sign * q[k] >= sign * q[k - 1]
            and sign * q[k] > sign * q[k + 1]]  # fmt: skip
    if not back:
        return math.nan, math.nan
    (t_low, q_low), (t_high, q_high) = _vertex(t, q, low), _vertex(t, q, back[0])
    return 2.0 * (t_high - t_low), (q_high - q_low) / (q[0] - q_low)


DROP_MODEL = "morris2000"  # the surface tension the droplet case judges: the scenes' default
DROP_RADIUS = 0.016  # m: the drop's volume-equivalent radius R
DROP_STRETCH = 1.1  # its start, stretched along its last axis by this, the others shrunk


def _drop_run(dimension: int, model: str, diameter: float) -> tuple:
    """One run of the droplet case in ``dimension`` under the surface tension ``model`` at
    particle size ``diameter``, released as Rayleigh's n = 2 shape at an amplitude of about
    10%: an ellipsoid (ellipse) block of the volume (area) of a ball (disc) of DROP_RADIUS,
    DROP_STRETCH times longer along z (y), shrunk across to keep its volume. Its scene,
    statistics, frame times, quadrupole moments and "" or why it became unstable."""
    across = DROP_STRETCH ** (-1.0 / (dimension - 1))
    half = DROP_RADIUS * np.array([across] * (dimension - 1) + [DROP_STRETCH])
    centre, side = 0.03, 0.06
    overrides = {
        "fluid.particle_radius": diameter / 2,
        "fluid.surface_tension_model": model,
        "blocks": [{"min": list(centre - half), "max": list(centre + half), "shape": "ellipsoid"}],
        "simulation.duration": 1.2,
        "simulation.output_rate": 200.0,
    }
    if dimension == 2:
        overrides |= {"dimension": 2, "container.min": [0.0, 0.0], "container.max": [side, side]}
    scene = load_scene("droplet", overrides)
    times, moments = [], []

    def on_frame(frame, sim):
        times.append(frame.time)
        moments.append(quadrupole(frame.position, dimension))

    stats, _, failure = _run(scene, on_frame)
    return scene, stats, np.array(times), np.array(moments), failure


# omega^2 rho R^3 / sigma of the n = 2 mode: n (n^2 - 1) in 2D, (n - 1) n (n + 2) in 3D
RAYLEIGH = {2: 6.0, 3: 8.0}


def droplet(out: Path, quick: bool, log: Callable[[str], None]) -> CaseResult:
    """A drop of water, R = 1.6 cm, without gravity, released 10% longer along one axis,
    oscillates about a ball in Rayleigh's (1879) n = 2 mode, omega^2 = 8 sigma / (rho R^3), and
    in 2D about a disc, omega^2 = 6 sigma / (rho R^3), its amplitude decaying. Measured from
    the quadrupole moment of the particles (:func:`quadrupole`) at two (quick) or three
    particle sizes in 3D and 2D, under the surface tension of
    kapka.sph.surface_tension.morris2000; Akinci et al.'s cohesion at the two coarser 3D sizes
    is reported beside it. Pass: every judged run's period within 10% of Rayleigh's, its
    amplitude decaying."""
    plt = _plt()
    sizes = {3: (0.002, 0.0015, 0.0012), 2: (0.002, 0.0015, 0.001)}
    runs = [(d, DROP_MODEL, size) for d in (3, 2) for size in sizes[d][: 2 if quick else 3]]
    if not quick:
        runs += [(3, "akinci2013", size) for size in sizes[3][:2]]
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5), sharey=True)
    rows, passed, rayleigh = [], True, {}
    for dimension, model, diameter in runs:
        t0 = time.perf_counter()
        scene, stats, t, q, failure = _drop_run(dimension, model, diameter)
        period, decay = first_swing(t, q)
        fluid = scene.fluid
        if dimension == 3:
            big_r = (3 * stats.particles * diameter**3 / (4 * math.pi)) ** (1 / 3)
        else:
            big_r = math.sqrt(stats.particles * diameter**2 / math.pi)
        mode = RAYLEIGH[dimension]
        omega2 = mode * fluid.surface_tension / (fluid.rest_density * big_r**3)
        rayleigh[dimension] = 2 * math.pi / math.sqrt(omega2)
        sigma = fluid.rest_density * big_r**3 * (2 * math.pi / period) ** 2 / mode
        judged = model == "morris2000"
        error = period / rayleigh[dimension] - 1
        ok = abs(error) < 0.10 and decay < 1.0 and not failure
        passed &= ok or not judged
        rows.append(
            f"| {dimension}D | {model} | {diameter * 1e3:.1f} mm ({stats.particles:,}) | "
            f"{big_r / diameter:.1f} | {period:.3f} s | {rayleigh[dimension]:.3f} s | "
            f"{error:+.1%} | {decay:.2f} | {sigma:.3g} N/m | "
            f"{_verdict(ok, failure) if judged else 'reported'} |"
        )
        log(
            f"  droplet {dimension}D {model} {diameter * 1e3:.1f} mm: period {period:.3f} s, "
            f"Rayleigh {rayleigh[dimension]:.3f} s, decay {decay:.2f} "
            f"({time.perf_counter() - t0:.0f} s)"
        )
        ax = axes[3 - dimension]
        ax.plot(
            t, q / q[0], "-" if judged else "--", label=f"{model}, {stats.particles:,} particles"
        )
    t = np.linspace(0.0, 1.2, 400)
    for dimension, ax in zip((3, 2), axes, strict=True):
        period = rayleigh[dimension]
        ax.plot(t, np.cos(2 * math.pi * t / period), ":", color="black", label="Rayleigh's period")
        ax.set(xlabel="t [s]", title=f"n = 2 mode of a water drop, {dimension}D")
        ax.legend(fontsize=8)
    axes[0].set(ylabel="quadrupole / start")
    _save(fig, out / "droplet.png")
    return CaseResult(
        "Droplet oscillation (Rayleigh 1879)",
        passed,
        f"{'PASS' if passed else 'FAIL'}: the n = 2 period within 10% of Rayleigh's with a "
        "decaying amplitude at every particle size, in 3D and 2D "
        "(kapka.sph.surface_tension.morris2000)",
        "droplet.png",
        [
            "| case | surface tension | particle size (particles) | R / D | period (n = 2) | "
            "Rayleigh's | error | amplitude ratio per half period | sigma_eff = rho R^3 "
            "omega^2 / (8 or 6) | verdict |",
            "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
            *rows,
        ],
        "Water: sigma = 0.0728 N/m, nu = 1e-5 m^2/s, WCSPH at k = 2e4 Pa, a drop of R = 1.6 cm "
        "(volume-equivalent; a disc's area in 2D) released as the ellipsoid (ellipse) block 10% "
        "longer along z (y), shrunk across to keep its volume. Rayleigh: omega^2 = 8 sigma / "
        "(rho R^3) in 3D, 6 sigma / (rho R^3) in 2D. The period is taken from the first "
        "opposite extreme of the quadrupole moment to the next (each the vertex of a parabola "
        "through three frames, 5 ms apart); sigma_eff is the surface tension that the measured "
        "period implies. morris2000 is the continuum surface force: sigma times the "
        "curvature, each surface particle carrying its share of the area. Akinci et al.'s "
        "cohesion (akinci2013, scaled so that its surface energy on the lattice is sigma) "
        "binds the particles into an elastic solid (its pull holds about 250 Pa across the "
        "drop's surface, against a Laplace jump 2 sigma / R of 9 Pa), which rings faster than "
        "surface tension alone would, the more so the finer the particles: it is reported, not "
        "judged.",
    )


# ----------------------------------------------------------------------------- solver cost


def solver_cost(out: Path, quick: bool, log: Callable[[str], None]) -> CaseResult:
    """3D dam break at one resolution: wall time per simulated second, steps and average
    density error of every solver."""
    radius, duration = (0.012, 0.1) if quick else (0.008, 0.4)
    rows = []
    for solver in SOLVERS:
        scene = load_scene(
            "dam_break",
            {
                "simulation.solver": solver,
                "fluid.particle_radius": radius,
                "simulation.duration": duration,
            },
        )
        errors, iterations = [], []

        def on_frame(frame, sim, errors=errors, iterations=iterations):
            if frame.index:
                errors.append(frame.density_error)
                iterations.append(frame.values.get("iterations", 0.0))

        t0 = time.perf_counter()
        stats, _, failure = _run(scene, on_frame)
        wall = time.perf_counter() - t0
        rows.append(
            f"| {solver} | {stats.particles:,} | {stats.steps:,} | "
            f"{wall / duration:.1f} s | {100 * float(np.mean(errors or [math.nan])):.4f}% | "
            f"{float(np.mean(iterations or [math.nan])):.1f} |"
            + (f" unstable: {failure} |" if failure else "")
        )
        log(f"  cost {solver}: {wall / duration:.1f} s per simulated second, {stats.steps} steps")
    return CaseResult(
        "Solver cost, 3D dam break",
        True,
        "reported (no pass/fail)",
        "",
        [
            "| solver | particles | steps | wall time per simulated second | average density "
            "error | density solver iterations per step |",
            "| --- | --- | --- | --- | --- | --- |",
            *rows,
        ],
    )


CASES = (hydrostatic, dam_break, inviscid_energy, poiseuille, droplet, solver_cost)


def run_validation(
    out: Path,
    quick: bool,
    log: Callable[[str], None] = print,
    device: str = "cpu",
    scheduler: str | None = None,
) -> list[CaseResult]:
    """Run every case on ``device``, write ``out/report.md`` with its plots, return the
    results; a case the GPU does not run yet fails with the reason. With ``scheduler`` (a
    Dask scheduler's address) each case is a task on that cluster (kapka.cluster; ``out``
    must be a folder its workers share), its log lines printed when it ends."""
    out.mkdir(parents=True, exist_ok=True)
    names = [case.__name__ for case in CASES]
    if scheduler is None:
        results = [run_case(name, out, quick, device, log) for name in names]
    else:
        results = _on_dask(scheduler, names, out, quick, device, log)
    write_report(results, out, quick)
    return results


def run_case(
    name: str, out: Path, quick: bool, device: str, log: Callable[[str], None] | None = None
) -> CaseResult:
    """The validation case ``name`` (of CASES) on ``device``."""
    from .cluster import share_cores
    from .sph.targets import GpuUnavailable

    share_cores()  # on a local cluster's worker: its share of the cores
    case = {c.__name__: c for c in CASES}[name]
    title = name.replace("_", " ")
    lines = []
    log = log or lines.append
    log(f"{title}...")
    token = DEVICE.set(device)
    try:
        result = case(out, quick, log)
    except GpuUnavailable as exc:
        result = CaseResult(title.capitalize(), False, f"FAIL: {exc}")
    finally:
        DEVICE.reset(token)
    result.log = lines
    return result


def _on_dask(scheduler, names, out, quick, device, log) -> list[CaseResult]:
    from .cluster import RETRIES, dask_client, failure

    with dask_client(scheduler) as client:
        futures = [
            client.submit(run_case, name, Path(out).resolve(), quick, device, retries=RETRIES)
            for name in names
        ]
        results = []
        for name, future in zip(names, futures, strict=True):
            try:
                result = future.result()
            except Exception as exc:  # the case's task failed: the case fails with why
                title = name.replace("_", " ").capitalize()
                result = CaseResult(title, False, f"FAIL: its Dask task failed: {failure(exc)}")
            for line in result.log:
                log(line)
            results.append(result)
    return results


def write_report(results: list[CaseResult], out: Path, quick: bool) -> None:
    from . import __version__

    lines = [
        f"# kapka validation report ({'quick' if quick else 'full'})",
        "",
        f"kapka {__version__}, {time.strftime('%Y-%m-%d %H:%M')}. "
        f"{sum(r.passed for r in results)} of {len(results)} cases pass.",
        "",
    ]
    for r in results:
        lines += [f"## {r.title}", "", f"**{r.line}**", ""]
        if r.figure:
            lines += [f"![{r.title}]({r.figure})", ""]
        lines += [*r.table, ""]
        if r.notes:
            lines += [r.notes, ""]
    (out / "report.md").write_text("\n".join(lines))
