"""Work running in the background as a ``kapka`` command in a worker process.

The worker writes its files exactly as the command line does; the GUI follows it through the
JSON progress lines on the worker's stdout (``--progress-json``) and its one-line error on
stderr. A worker process keeps the page responsive whatever the kernels do, and Stop is a
plain Ctrl-C.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import threading
from dataclasses import dataclass, field, fields
from pathlib import Path


@dataclass
class JobState:
    """What the GUI shows about a job; updated by the job's reader threads."""

    status: str = "starting"  # starting | running | completed | stopped | failed
    time: float = 0.0  # a simulation: simulated time so far, of duration
    duration: float = 0.0
    steps: int = 0
    steps_per_s: float = 0.0
    particles: int = 0
    eta_s: float | None = None
    done: int = 0  # an export: frames written, of total
    total: int = 0
    message: str = ""
    summary: list[str] = field(default_factory=list)

    @property
    def fraction(self) -> float:
        """How far the job is, 0 to 1."""
        if self.duration:
            return min(1.0, self.time / self.duration)
        return self.done / self.total if self.total else 0.0


FIELDS = {f.name for f in fields(JobState)} - {"status", "message", "summary"}


class WorkerJob:
    """``python -m kapka ARGS... --progress-json`` in a subprocess."""

    def __init__(self, args: list[str], output: Path | None = None, cwd: Path | None = None):
        self.output = Path(output) if output is not None else None
        self.state = JobState()
        command = [sys.executable, "-m", "kapka", *args, "--progress-json"]
        self.process = subprocess.Popen(
            command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=cwd
        )
        self._readers = [
            threading.Thread(target=self._read_stdout, daemon=True),
            threading.Thread(target=self._read_stderr, daemon=True),
        ]
        for reader in self._readers:
            reader.start()

    def _read_stdout(self) -> None:
        for line in self.process.stdout:
            line = line.strip()
            if line.startswith("{"):
                s = self.state
                for key, value in json.loads(line).items():
                    if key in FIELDS:  # the figures the GUI shows; solvers add their own
                        setattr(s, key, value)
                if s.status == "starting":
                    s.status = "running"
            elif line:
                self.state.summary.append(line)

    def _read_stderr(self) -> None:
        for line in self.process.stderr:
            if line.startswith("kapka: error: "):
                self.state.message = line[len("kapka: error: ") :].strip()

    @property
    def running(self) -> bool:
        return self.process.poll() is None

    def poll(self) -> JobState:
        """The current state; once the worker has exited, its final status."""
        code = self.process.poll()
        if code is not None:
            for reader in self._readers:
                reader.join(timeout=1.0)
            self.state.status = {0: "completed", 130: "stopped"}.get(code, "failed")
        return self.state

    def stop(self) -> None:
        """Stop like Ctrl-C: a simulation closes its recording with the frames so far."""
        if self.running:
            self.process.send_signal(signal.SIGINT)


class SimulationJob(WorkerJob):
    """``kapka simulate SCENE -o OUTPUT --set ...``."""

    def __init__(
        self,
        scene: str,
        output: Path,
        overrides: list[str],
        force: bool = True,
        cwd: Path | None = None,
    ):
        args = ["simulate", scene, "-o", str(output)]
        for item in overrides:
            args += ["--set", item]
        super().__init__(args + (["--force"] if force else []), output, cwd)
