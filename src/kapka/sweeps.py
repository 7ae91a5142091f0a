"""Parameter sweeps: many runs of one scene with some of its fields varied (``kapka sweep``).

A sweep is the cartesian product of the ``--vary KEY=V1,V2,...`` lists (or, ``zipped``, their
values side by side). Every case is checked as a scene before anything runs, then runs as a
Dask task (kapka.cluster) that records to ``DIR/NAME.nk``, NAME spelling out its parameters.
The summary (``summary.csv``, ``summary.parquet`` and, for one numeric parameter,
``summary.png``) is read back from the recordings, so a rerun of the same sweep skips every
case whose recording completed with the same scene and runs the others again: failed,
stopped and interrupted ones. Each case counts its tries in ``DIR/.NAME.tries`` (the process
of each), which the summary reports.
"""

from __future__ import annotations

import itertools
import math
import os
import re
import time
import uuid
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .cluster import RETRIES, dashboard, dask_client, failure, share_cores
from .files import atomic_output
from .recording import Recording, RecordingError
from .scene import Scene, load_scene
from .scene.loading import parse_overrides

SUMMARY_FILES = ("summary.csv", "summary.parquet")


class SweepError(ValueError):
    """A sweep that cannot run as given; one line that says why."""


@dataclass(frozen=True)
class Case:
    """One run of a sweep: its varied ``parameters`` and the whole scene they make."""

    name: str
    parameters: dict
    scene: Scene

    def path(self, out: Path) -> Path:
        return Path(out) / f"{self.name}.nk"

    def tries_path(self, out: Path) -> Path:
        return Path(out) / f".{self.name}.tries"


def split_values(text: str) -> list[str]:
    """``V1,V2,...`` split at the commas outside brackets (a value may be a TOML array)."""
    values, depth, start = [], 0, 0
    for k, char in enumerate(text):
        depth += {"[": 1, "]": -1}.get(char, 0)
        if char == "," and depth == 0:
            values.append(text[start:k])
            start = k + 1
    values.append(text[start:])
    return [v.strip() for v in values]


def parse_vary(items: list[str]) -> dict[str, list]:
    """``KEY=V1,V2,...`` strings as {key: [values]} (TOML values, as ``--set`` takes them)."""
    vary: dict[str, list] = {}
    for item in items:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key or not text.strip():
            raise SweepError(f"--vary {item}: expected KEY=V1,V2,... (fluid.viscosity=0.01,0.1)")
        if key in vary:
            raise SweepError(f"--vary {key}: given twice")
        texts = split_values(text)
        if "" in texts:
            raise SweepError(f"--vary {item}: an empty value")
        vary[key] = [value for _, value in parse_overrides([f"{key}={v}" for v in texts], "")]
    return vary


def combinations(vary: dict[str, list], zipped: bool = False) -> list[dict]:
    """The cases' parameters: every combination of the values, or (``zipped``) the first
    values together, the second together, ..."""
    if not vary:
        raise SweepError("a sweep needs at least one --vary KEY=V1,V2,...")
    keys = list(vary)
    if zipped:
        lengths = {len(values) for values in vary.values()}
        if len(lengths) > 1:
            counts = ", ".join(f"{k}: {len(v)}" for k, v in vary.items())
            raise SweepError(f"--zip: the --vary lists differ in length ({counts})")
        rows = zip(*vary.values(), strict=True)
    else:
        rows = itertools.product(*vary.values())
    return [dict(zip(keys, row, strict=True)) for row in rows]


def case_name(parameters: dict) -> str:
    """A file name that spells out ``parameters``: ``fluid.viscosity=0.01_fluid.eos=tait``."""
    parts = []
    for key, value in parameters.items():
        text = re.sub(r"[^A-Za-z0-9.+-]+", "-", _text(value)).strip("-")
        parts.append(f"{key}={text}")
    return "_".join(parts)


def _text(value) -> str:
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, list):
        return "x".join(_text(v) for v in value)
    return str(value)


def plan(
    scene: str | os.PathLike, vary: dict[str, list], zipped: bool = False, overrides=None
) -> list[Case]:
    """The sweep's cases, each a scene checked as ``kapka simulate`` checks one (a wrong key
    or value raises SceneError naming it) before anything runs."""
    base = dict(parse_overrides(overrides, "--set"))
    clash = sorted(set(base) & set(vary))
    if clash:
        raise SweepError(f"--set {clash[0]}: also given to --vary; give it to one of them")
    cases = []
    for parameters in combinations(vary, zipped):
        loaded = load_scene(scene, base | parameters)
        cases.append(Case(case_name(parameters), parameters, loaded))
    names = [c.name for c in cases]
    if len(set(names)) < len(names):
        raise SweepError("two cases have the same parameters; give each value once")
    return cases


def completed(case: Case, out: Path) -> bool:
    """Whether ``case`` has a completed recording of its scene in ``out``."""
    try:
        with Recording.open(case.path(out)) as rec:
            return rec.status == "completed" and rec.scene == case.scene
    except (RecordingError, OSError):
        return False


def run_case(case: Case, out: str) -> None:
    """The Dask task of one case: simulate it into its recording (nothing if a completed
    one is there: Dask may rerun a task whose result a dead worker held). A run that
    became unstable is recorded as failed, with its message; other errors raise."""
    from .runner import simulate
    from .simulation import SimulationBlowup

    out = Path(out)
    if completed(case, out):
        return
    share_cores()
    with case.tries_path(out).open("a") as tries:
        tries.write(f"{os.getpid()}\n")
    try:
        simulate(case.scene, case.path(out), force=True)
    except SimulationBlowup:
        pass


def tries(case: Case, out: Path) -> list[int]:
    """The processes that ran ``case``, one per try, oldest first."""
    path = case.tries_path(out)
    return [int(line) for line in path.read_text().split()] if path.exists() else []


def frames_expected(scene: Scene) -> int:
    s = scene.simulation
    return int(math.floor(s.duration * s.output_rate + 1e-9)) + 1


def summary_row(case: Case, out: Path, ran: bool, error: str = "") -> dict:
    """The case's line of the summary, from its recording (and ``error``, the task's own
    failure, if it had one)."""
    row = {
        **{key: _cell(value) for key, value in case.parameters.items()},
        "case": case.name,
        "status": "failed" if error else "missing",
        "message": error,
        "run": "ran" if ran else "skipped (completed before)",
        "tries": len(tries(case, out)),
    }
    try:
        rec = Recording.open(case.path(out))
    except (RecordingError, OSError) as exc:
        row["message"] = error or str(exc)
        return row
    with rec:
        info = rec.info()
        n = info.frames
        row |= {
            "status": "failed" if error else info.status,
            "message": error or info.message,
            "particles": info.particles,
            "frames": n,
            "simulated_time": info.simulated_time,
            "steps": int(info.summary["steps"]),
            "wall_time": info.summary["wall_time"],
            "max_density_error": info.summary["max_density_error"],
            "max_mean_density_error": info.summary["max_mean_density_error"],
            "mean_density_error": float(np.mean(rec.frame_table("density_error")[1:n]))
            if n > 1
            else math.nan,
        }
        _, values = rec.probe_table()
        for k, name in enumerate(rec.probe_names):
            column = values[:, k]
            for stat in ("mean", "min", "max"):
                row[f"{name} {stat}"] = float(getattr(np, stat)(column)) if n else math.nan
    return row


def _cell(value):
    """A parameter as a table cell: numbers and words as they are, arrays as text."""
    return value if isinstance(value, (bool, int, float, str)) else str(value)


def output_folder(scene: str | os.PathLike, output=None) -> Path:
    """Where a sweep of ``scene`` records: ``output``, or SCENE-sweep (the scene's name or its
    file's stem)."""
    return Path(output or f"{Path(str(scene)).stem}-sweep")


def sweep(
    scene: str | os.PathLike,
    vary: dict[str, list],
    *,
    zipped: bool = False,
    output: str | os.PathLike | None = None,
    overrides=None,
    scheduler: str | None = None,
    workers: int | None = None,
    progress: bool = False,
    log=None,
):
    """Run the sweep of ``scene`` over ``vary`` ({key: [values]}) on Dask and return its
    summary as a pandas DataFrame (also written to ``output``; default ``SCENE-sweep``).

    ``scheduler``: the address of a running Dask scheduler; without one a local cluster of
    ``workers`` processes (default: one per case up to the cores) runs the cases.
    ``progress``: bars on the terminal (a bar per case, one overall); ``log``: a callable
    that gets the dashboard's address and what is skipped.
    """
    import pandas as pd

    cases = plan(scene, vary, zipped, overrides)
    out = output_folder(scene, output)
    out.mkdir(parents=True, exist_ok=True)
    say = log or (lambda message: None)
    skipped = [case for case in cases if completed(case, out)]
    todo = [case for case in cases if case not in skipped]
    if skipped:
        say(f"{len(skipped)} of {len(cases)} cases completed before: skipped")
    errors: dict[str, str] = {}
    if todo:
        with dask_client(scheduler, workers, len(todo)) as client:
            say(f"Dask dashboard: {dashboard(client)}")
            errors = _run_all(client, todo, out, progress)
    rows = [summary_row(c, out, c in todo, errors.get(c.name, "")) for c in cases]
    table = pd.DataFrame(rows)
    write_summary(table, out, vary)
    return table


def _run_all(client, cases: list[Case], out: Path, progress: bool) -> dict[str, str]:
    """Submit every case, follow them until each finished; {case name: failure} of those
    whose task failed."""
    run = uuid.uuid4().hex[:8]
    futures = {
        client.submit(run_case, case, str(out), key=f"{case.name}-{run}", retries=RETRIES): case
        for case in cases
    }
    errors = {}
    with _Bars(cases, out, progress) as bars:
        while futures:
            for future in [f for f in futures if f.done()]:
                case = futures.pop(future)
                exc = future.exception() if future.status == "error" else None
                if exc is not None:
                    errors[case.name] = failure(exc)
                future.release()  # its worker may die now without rerunning it
                bars.finish(case)
            bars.update()
            time.sleep(0.25)
    return errors


class _Bars:
    """Rich progress bars on stderr: one per case (its recorded frames, read from its file
    as it grows) and one over the cases; nothing unless ``shown``."""

    def __init__(self, cases: list[Case], out: Path, shown: bool):
        self.out, self.cases, self.bar = out, list(cases), None
        if not shown:
            return
        from rich.console import Console
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

        self.bar = Progress(
            TextColumn("{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            console=Console(stderr=True),
        )
        self.total = self.bar.add_task("[bold]sweep (cases)", total=len(cases))
        self.tasks = {
            c.name: self.bar.add_task(c.name, total=frames_expected(c.scene)) for c in cases
        }

    def __enter__(self):
        if self.bar is not None:
            self.bar.__enter__()
        return self

    def __exit__(self, *exc):
        if self.bar is not None:
            self.bar.__exit__(*exc)

    def update(self) -> None:
        if self.bar is None:
            return
        for case in self.cases:
            try:
                with Recording.open(case.path(self.out)) as rec:
                    frames = rec.frame_count
            except (RecordingError, OSError):
                continue
            self.bar.update(self.tasks[case.name], completed=frames)

    def finish(self, case: Case) -> None:
        if self.bar is None:
            return
        self.cases.remove(case)
        self.bar.update(self.tasks[case.name], completed=frames_expected(case.scene))
        self.bar.advance(self.total)


def write_summary(table, out: Path, vary: dict[str, list]) -> None:
    """summary.csv and summary.parquet in ``out``; summary.png when one parameter varies
    and its values are numbers."""
    with atomic_output(out / "summary.csv") as temp:
        table.to_csv(temp, index=False)
    with atomic_output(out / "summary.parquet") as temp:
        table.to_parquet(temp, index=False)
    (key, values), *more = vary.items()
    numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)
    if more or not numeric or "wall_time" not in table:
        return
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    done = table[table["status"] == "completed"].sort_values(key)
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.5))
    for ax, column, label in (
        (axes[0], "wall_time", "wall time (s)"),
        (axes[1], "max_mean_density_error", "largest average density error"),
    ):
        ax.plot(done[key], done[column], "o-")
        ax.set_xlabel(key)
        ax.set_ylabel(label)
    fig.suptitle(f"{len(done)} of {len(table)} cases completed")
    fig.tight_layout()
    with atomic_output(out / "summary.png") as temp:
        fig.savefig(temp, dpi=90, format="png")
    plt.close(fig)
