"""Recordings (``.nk`` files): HDF5 written frame by frame in single-writer/multiple-reader mode.

The layout is documented in docs/recording-format.md. Every growable dataset is created before
the switch to SWMR mode (SWMR allows no new datasets or attributes afterwards); particle arrays
are flat with a per-frame offset and count, so the particle count may change between frames.
A frame's particle rows are written and flushed before its entry in ``frames/``, so a reader
that trusts only complete ``frames/`` entries never sees a half-written frame, even after the
writer was killed.
"""

from __future__ import annotations

import datetime as _dt
import functools
import os
import queue
import threading
import tomllib
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from . import __version__
from .files import atomic_output
from .scene import Scene, SceneError, scene_from_dict
from .simulation import Frame, RunStats
from .sph.fields import (
    FRAME_FIELDS,
    PARTICLE_FIELDS,
    RELEASE_FIELD,
    STATE_FRAME_FIELDS,
    STATE_PARTICLE_FIELDS,
)
from .sph.solvers import SOLVERS

FORMAT_NAME = "kapka recording"
FORMAT_VERSION = 3  # 2: fields declared by the solver; 3: the state a continuation needs
# the frame table's columns that place a frame; the others are its figures (Frame.values)
FRAME_PLACEMENT = ("time", "step", "wall_time", "offset", "count", "particles_lost")
SUMMARY_FIELDS = (
    "steps",
    "wall_time",
    "particles_lost",
    "max_density_error",
    "max_mean_density_error",
)
TABLES = ("probes", "bodies", "state/bodies")  # (F, ...) datasets, a row per frame
STATUS_LENGTH = 16
MESSAGE_LENGTH = 1024


class RecordingError(ValueError):
    """A file that is missing, not a kapka recording, or damaged beyond reading."""


class RecordingWriter:
    """Appends frames of one run to a new ``.nk`` file (or, through :meth:`append_to`, to
    the intact frames of an existing one); ``close(stats)`` ends it."""

    def __init__(
        self,
        path: str | os.PathLike,
        scene: Scene,
        *,
        force: bool = False,
        boundary: np.ndarray | None = None,
        chunk_rows: int = 65536,
    ):
        self.path = Path(path)
        if self.path.exists() and not force:
            raise FileExistsError(f"{self.path} exists; use --force to overwrite it")
        if self.path.exists():
            self.path.unlink()
        d = scene.dimension
        self._file = f = h5py.File(self.path, "w", libver="latest")
        f.attrs.update(
            {
                "format": FORMAT_NAME,
                "format_version": FORMAT_VERSION,
                "kapka_version": __version__,
                "created": _dt.datetime.now().isoformat(timespec="seconds"),
                "scene_name": scene.name,
                "scene_toml": scene.to_toml(),
                "dimension": d,
                "particle_radius": scene.fluid.particle_radius,
                "output_rate": scene.simulation.output_rate,
                "rest_density": scene.fluid.rest_density,
            }
        )
        f.create_dataset("status", data=np.array([b"running"], dtype=f"S{STATUS_LENGTH}"))
        f.create_dataset("message", data=np.array([b""], dtype=f"S{MESSAGE_LENGTH}"))
        f.create_dataset("summary", data=np.zeros(len(SUMMARY_FIELDS)))
        f["summary"].attrs["fields"] = ",".join(SUMMARY_FIELDS)
        solver = SOLVERS[scene.simulation.solver]
        self.frame_fields = FRAME_FIELDS + solver.frame_fields
        self.particle_fields = PARTICLE_FIELDS + solver.particle_fields
        self.state_frame_fields = STATE_FRAME_FIELDS + solver.state_values
        settings = scene.solver_settings(scene.simulation.solver)
        self.state_particle_fields = STATE_PARTICLE_FIELDS + solver.state_fields(settings)
        if scene.inlets:
            self.state_particle_fields += (RELEASE_FIELD,)
        for group, fields, rows in (
            (f.create_group("frames"), self.frame_fields, 1024),
            (f.create_group("particles"), self.particle_fields, chunk_rows),
            (f.create_group("state/frames"), self.state_frame_fields, 1024),
            (f.create_group("state/particles"), self.state_particle_fields, chunk_rows),
        ):
            for field in fields:
                shape = field.shape(d)
                ds = group.create_dataset(
                    field.name,
                    shape=(0, *shape),
                    maxshape=(None, *shape),
                    dtype=field.dtype,
                    chunks=(rows, *shape),
                )
                ds.attrs.update({"unit": field.unit, "description": field.doc})
        names = scene.probe_names()
        if names:  # SWMR allows no new datasets later: the probe table exists from the start
            probes = f.create_dataset(
                "probes",
                shape=(0, len(names)),
                dtype=np.float64,
                maxshape=(None, len(names)),
                chunks=(1024, len(names)),
            )
            probes.attrs["names"] = ",".join(names)
            probes.attrs["kinds"] = ",".join(p.kind for p in scene.probes)
        if scene.bodies:  # each body's pose per frame, and its motion for a continuation
            k = len(scene.bodies)
            for name, width, fields in (
                ("bodies", 7, "x,y,z,qw,qx,qy,qz"),
                ("state/bodies", 6, "vx,vy,vz,wx,wy,wz"),
            ):
                ds = f.create_dataset(
                    name, shape=(0, k, width), dtype=np.float64, maxshape=(None, k, width),
                    chunks=(256, k, width),
                )  # fmt: skip
                ds.attrs["fields"] = fields
        walls = np.zeros((0, d), np.float32) if boundary is None else boundary[:, :d]
        f.create_dataset("boundary/position", data=np.asarray(walls, np.float32))
        f.swmr_mode = True
        f.flush()
        self.frames_written = 0
        self._rows = 0

    @classmethod
    def append_to(
        cls, path: str | os.PathLike, scene: Scene, frames: int, boundary=None
    ) -> RecordingWriter:
        """A writer that goes on after the first ``frames`` intact frames of the recording
        ``path`` (of ``scene``'s layout): they are copied into a new file beside it, which
        then replaces it, so that a file whose writer was killed (which HDF5 opens for
        reading only) can grow, and a failure on the way leaves the original as it was."""
        path = Path(path)
        temp = path.with_name(f".{path.name}.resuming")
        writer = cls(temp, scene, force=True, boundary=boundary)
        try:
            with Recording.open(path) as rec:
                writer._copy_frames(rec._file, frames)
            os.replace(temp, path)
        except BaseException:
            writer._file.close()
            temp.unlink(missing_ok=True)
            raise
        writer.path = path
        return writer

    def _copy_frames(self, source: h5py.File, frames: int, block: int = 1 << 20) -> None:
        """Append the first ``frames`` frames of ``source`` (the same layout), in blocks of
        rows."""
        if frames == 0:
            return
        for name, count in growing(source, frames):
            ds, src = self._file[name], source[name]
            ds.resize(count, axis=0)
            for lo in range(0, count, block):
                ds[lo : min(lo + block, count)] = src[lo : min(lo + block, count)]
            ds.flush()
        self.frames_written, self._rows = frames, particle_rows(source, frames)

    def write(self, frame: Frame, particles_lost: int = 0, wall_time: float = 0.0) -> None:
        """Append one frame and flush it to disk."""
        f = self._file
        n = frame.position.shape[0]
        start, stop = self._rows, self._rows + n
        tables = [(f["particles"], self.particle_fields, frame.particles)]
        if frame.state is not None:  # written before the frame's entry, as its particles
            tables.append((f["state/particles"], self.state_particle_fields, frame.state))
        for group, fields, values in tables:
            for field in fields:
                ds = group[field.name]
                ds.resize(stop, axis=0)
                ds[start:stop] = values[field.name]
                ds.flush()
        self._rows = stop
        k = self.frames_written
        if frame.state is not None:
            for field in self.state_frame_fields:
                ds = f["state/frames"][field.name]
                ds.resize(k + 1, axis=0)
                ds[k] = frame.state[field.name]
                ds.flush()
        rows = [("probes", frame.probes), ("bodies", frame.bodies)]
        if frame.state is not None:
            rows.append(("state/bodies", frame.state.get("bodies")))
        for name, values in rows:
            if values is not None:
                ds = f[name]
                ds.resize(k + 1, axis=0)
                ds[k] = values
                ds.flush()
        entry = {
            "time": frame.time,
            "step": frame.step,
            "wall_time": wall_time,
            "offset": start,
            "count": n,
            "particles_lost": particles_lost,
            **frame.values,
        }
        for field in self.frame_fields:
            ds = f["frames"][field.name]
            ds.resize(k + 1, axis=0)
            ds[k] = entry[field.name]
            ds.flush()
        self.frames_written = k + 1

    def close(self, stats: RunStats | None = None) -> None:
        """Write the final status and summary and close the file."""
        f = self._file
        if not f.id.valid:
            return
        if stats is not None:
            f["status"][0] = stats.status.encode()[:STATUS_LENGTH]
            f["message"][0] = stats.message.encode()[:MESSAGE_LENGTH]
            f["summary"][:] = [
                stats.steps,
                stats.wall_time,
                stats.particles_lost,
                stats.max_density_error,
                stats.max_mean_density_error,
            ]
        f.close()


class WriterThread:
    """A :class:`RecordingWriter` that writes in a thread of its own, so that the next steps
    run while a frame goes to disk (a GPU run, whose host thread mostly waits for the device,
    hands its frames here). ``write`` returns at once unless ``depth`` frames are waiting;
    ``close`` writes those still waiting, then closes the file; an error on the way is raised
    by the ``write`` or ``close`` after it."""

    def __init__(self, writer: RecordingWriter, depth: int = 2):
        self.writer = writer
        self._waiting: queue.Queue = queue.Queue(maxsize=depth)
        self._error: BaseException | None = None  # the failed write; none is tried after it
        self._reported = False
        self._thread = threading.Thread(target=self._work, name="kapka-recorder", daemon=True)
        self._thread.start()

    @property
    def frames_written(self) -> int:
        return self.writer.frames_written

    def _work(self) -> None:
        while (item := self._waiting.get()) is not None:
            if self._error is None:
                try:
                    self.writer.write(*item)
                except BaseException as exc:  # raised again in the simulation's thread
                    self._error = exc

    def _raise(self) -> None:
        if self._error is not None and not self._reported:
            self._reported = True
            raise self._error

    def write(self, frame: Frame, particles_lost: int = 0, wall_time: float = 0.0) -> None:
        """Hand ``frame`` to the thread (its arrays must not change afterwards)."""
        self._raise()
        self._waiting.put((frame, particles_lost, wall_time))

    def close(self, stats: RunStats | None = None) -> None:
        """Write the waiting frames, then the final status and summary, and close the file."""
        if self._thread.is_alive():
            self._waiting.put(None)
            self._thread.join()
        try:
            self._raise()
        finally:
            self.writer.close(stats)


@dataclass
class RecordingInfo:
    """What ``kapka info`` prints about a recording."""

    path: str
    frames: int
    particles: int
    simulated_time: float
    status: str
    completed: bool
    message: str
    scene_name: str
    dimension: int
    kapka_version: str
    created: str
    summary: dict

    def as_dict(self) -> dict:
        return dict(self.__dict__)


class Recording:
    """Read access to a ``.nk`` recording, also while it is still being written."""

    def __init__(self, file: h5py.File, path: Path):
        self._file = file
        self.path = path
        attrs = file.attrs
        self.dimension = int(attrs["dimension"])
        self.kapka_version = str(attrs["kapka_version"])
        self.created = str(attrs["created"])
        self.scene_toml = str(attrs["scene_toml"])
        self.particle_radius = float(attrs["particle_radius"])
        self._frames = dict(file["frames"].items())
        group = file["particles"]
        declared = [f.name for f in PARTICLE_FIELDS if f.name in group]
        names = declared + sorted(set(group) - set(declared))  # then a solver's own
        self._particles = {name: group[name] for name in names}

    @classmethod
    def open(cls, path: str | os.PathLike) -> Recording:
        """Open a recording for reading (shared with a writer that may still be appending)."""
        path = Path(path)
        if not path.exists():
            raise RecordingError(f"{path}: no such recording")
        try:
            file = h5py.File(path, "r", libver="latest", swmr=True)
        except OSError as exc:
            raise RecordingError(f"{path}: not a readable HDF5 recording ({_short(exc)})") from None
        try:
            if file.attrs.get("format") != FORMAT_NAME:
                raise RecordingError(f"{path}: an HDF5 file, but not a kapka recording")
            version = int(file.attrs.get("format_version", 0))
            if version > FORMAT_VERSION:
                raise RecordingError(
                    f"{path}: recording format {version} is newer than this "
                    f"kapka reads ({FORMAT_VERSION}); upgrade kapka"
                )
            return cls(file, path)
        except RecordingError:
            file.close()
            raise
        except (KeyError, OSError, ValueError) as exc:
            file.close()
            raise RecordingError(f"{path}: damaged recording ({_short(exc)})") from None

    def refresh(self) -> None:
        """See frames that a live writer appended since opening."""
        for ds in (*self._frames.values(), *self._particles.values()):
            ds.refresh()
        self._file["status"].refresh()

    @property
    def frame_count(self) -> int:
        """Frames fully on disk: the shortest frame index, whose particle rows are all there."""
        n = min(ds.shape[0] for ds in self._frames.values())
        rows = min(ds.shape[0] for ds in self._particles.values())
        while n > 0 and int(self._frames["offset"][n - 1] + self._frames["count"][n - 1]) > rows:
            n -= 1
        return n

    def __len__(self) -> int:
        return self.frame_count

    @property
    def times(self) -> np.ndarray:
        return self._frames["time"][: self.frame_count]

    @property
    def frame_columns(self) -> list[str]:
        """Names of the per-frame columns (see docs/recording-format.md)."""
        return list(self._frames)

    @property
    def particle_fields(self) -> list[str]:
        """Names of the per-particle fields."""
        return list(self._particles)

    def frame_table(self, name: str) -> np.ndarray:
        """One per-frame column: time, step, wall_time, offset, count, particles_lost,
        density_error and the solver's (DFSPH: iterations, divergence_iterations)."""
        if name not in self._frames:
            raise RecordingError(
                f"{self.path}: no frame column {name!r} (it has {', '.join(self._frames)})"
            )
        return self._frames[name][: self.frame_count]

    def frame(self, index: int, state: bool = False) -> Frame:
        """Frame ``index`` (negative counts from the end), read from disk; with ``state``,
        also what a continuation needs (``Frame.state``; None where the file lacks it)."""
        n = self.frame_count
        if not -n <= index < n:
            raise IndexError(f"frame {index} out of range: {self.path} has {n} frames")
        index %= n
        start = int(self._frames["offset"][index])
        stop = start + int(self._frames["count"][index])
        return Frame(
            index=index,
            time=float(self._frames["time"][index]),
            step=int(self._frames["step"][index]),
            particles={name: ds[start:stop] for name, ds in self._particles.items()},
            values={
                name: float(ds[index])
                for name, ds in self._frames.items()
                if name not in FRAME_PLACEMENT
            },
            bodies=self.body_poses(index),
            state=self._state(index, start, stop) if state else None,
        )

    def body_poses(self, index: int) -> np.ndarray | None:
        """The rigid bodies' poses (k, 7: centre, orientation quaternion) at frame
        ``index``, read without its particles; None in a scene without bodies."""
        return self._file["bodies"][index] if "bodies" in self._file else None

    def _state(self, index: int, start: int, stop: int) -> dict | None:
        """The frame's state group rows, with its lost particles and wall time, or None
        (a file before format 3)."""
        if "state" not in self._file:
            return None
        frames, particles = self._file["state/frames"], self._file["state/particles"]
        state = {name: ds[index].item() for name, ds in frames.items() if ds.shape[0] > index}
        state |= {name: ds[start:stop] for name, ds in particles.items() if ds.shape[0] >= stop}
        if len(state) < len(frames) + len(particles):
            return None
        if "state/bodies" in self._file:
            state["bodies"] = self._file["state/bodies"][index]
        state["particles_lost"] = int(self._frames["particles_lost"][index])
        state["wall_time"] = float(self._frames["wall_time"][index])
        return state

    @property
    def probe_names(self) -> list[str]:
        if "probes" not in self._file:
            return []
        return str(self._file["probes"].attrs["names"]).split(",")

    def probe_table(self) -> tuple[np.ndarray, np.ndarray]:
        """(times (F,), values (F, P)) of the scene's probes, one row per frame."""
        if "probes" not in self._file:
            return self.times, np.zeros((self.frame_count, 0))
        ds = self._file["probes"]
        ds.refresh()
        n = min(self.frame_count, ds.shape[0])
        return self.times[:n], ds[:n]

    @property
    def boundary(self) -> np.ndarray:
        return self._file["boundary/position"][:]

    @functools.cached_property
    def scene(self) -> Scene:
        """The scene the run was made of, parsed once from the stored TOML (which the writer
        sets at creation and never changes)."""
        try:
            return scene_from_dict(tomllib.loads(self.scene_toml), f"{self.path} (scene)")
        except (tomllib.TOMLDecodeError, SceneError) as exc:
            raise RecordingError(f"{self.path}: stored scene cannot be read: {exc}") from None

    @property
    def status(self) -> str:
        return self._file["status"][0].decode()

    @property
    def message(self) -> str:
        return self._file["message"][0].decode()

    def info(self) -> RecordingInfo:
        n = self.frame_count
        status = self.status
        summary = dict(
            zip(SUMMARY_FIELDS, (float(v) for v in self._file["summary"][:]), strict=True)
        )
        message = self.message
        if status == "running":
            message = (
                "the writer did not close the file: it is still running, or was "
                "killed or crashed; all frames listed are intact"
            )
        return RecordingInfo(
            path=str(self.path),
            frames=n,
            particles=int(self._frames["count"][n - 1]) if n else 0,
            simulated_time=float(self._frames["time"][n - 1]) if n else 0.0,
            status=status,
            completed=status == "completed",
            message=message,
            scene_name=str(self._file.attrs["scene_name"]),
            dimension=self.dimension,
            kapka_version=self.kapka_version,
            created=self.created,
            summary=summary,
        )

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> Recording:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def repair(source: str | os.PathLike, target: str | os.PathLike, force: bool = False) -> int:
    """Copy the intact frames of ``source`` into a plain (non-SWMR) ``target`` that every
    HDF5 tool opens, such as a file whose writer was killed (which only a reader with
    ``swmr=True`` gets into). A file still marked ``running`` becomes ``stopped``, with a
    message saying so. Returns the frames copied."""
    source, target = Path(source), Path(target)
    if target.exists() and not force:
        raise FileExistsError(f"{target} exists; use --force to overwrite it")
    if target.resolve() == source.resolve():
        raise RecordingError(f"{target}: write the repaired copy to another file")
    with Recording.open(source) as rec:
        n = rec.frame_count
        file = rec._file
        with atomic_output(target) as temp, h5py.File(temp, "w", libver="latest") as out:
            out.attrs.update(dict(file.attrs))
            for name, count in growing(file, n):
                _copy_rows(file[name], out, name, count).attrs.update(dict(file[name].attrs))
            out.create_dataset("boundary/position", data=rec.boundary)
            status, message = rec.status, rec.message
            summary = file["summary"][:]
            if status == "running":
                status = "stopped"
                message = (
                    f"repaired by kapka {__version__}: the writer never closed the file "
                    f"(killed or crashed); {n} intact frames recovered"
                )
                steps = rec.frame_table("step")
                summary[:2] = (steps[-1], rec.frame_table("wall_time")[-1]) if n else (0, 0)
            out.create_dataset("status", data=np.array([status.encode()], f"S{STATUS_LENGTH}"))
            out.create_dataset(
                "message", data=np.array([message.encode()[:MESSAGE_LENGTH]], f"S{MESSAGE_LENGTH}")
            )
            out.create_dataset("summary", data=summary).attrs["fields"] = ",".join(SUMMARY_FIELDS)
    return n


def particle_rows(file: h5py.File, frames: int) -> int:
    """The particle rows the first ``frames`` frames of ``file`` fill."""
    if frames == 0:
        return 0
    table = file["frames"]
    return int(table["offset"][frames - 1] + table["count"][frames - 1])


def growing(file: h5py.File, frames: int) -> list[tuple[str, int]]:
    """Every dataset of ``file`` that grows with the frames, and the rows its first
    ``frames`` frames fill: the frame table, the particle rows, the state groups and the
    per-frame tables (probes, bodies)."""
    rows = particle_rows(file, frames)
    out = []
    for group, count in (
        ("frames", frames),
        ("particles", rows),
        ("state/frames", frames),
        ("state/particles", rows),
    ):
        if group in file:
            out += [(f"{group}/{name}", count) for name in file[group]]
    return out + [(name, frames) for name in TABLES if name in file]


def _copy_rows(ds: h5py.Dataset, out: h5py.File, name: str, rows: int) -> h5py.Dataset:
    """The first ``rows`` rows of ``ds`` as a growable dataset of the same layout."""
    return out.create_dataset(
        name, data=ds[:rows], maxshape=(None, *ds.shape[1:]), chunks=ds.chunks
    )


def _short(exc: Exception) -> str:
    return str(exc).split("\n")[0][:200]
