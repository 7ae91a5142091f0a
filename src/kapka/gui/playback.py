"""Frames read ahead of the player in a thread, so that playing does not wait for the file,
the clock that says which frame is due, and the lock over the GUI's file reads."""

from __future__ import annotations

import threading
import time
from pathlib import Path

from ..recording import Recording
from ..simulation import Frame

# every read of a recording in the GUI holds this lock (the tabs' threads share the files)
FILES = threading.RLock()
AHEAD = 24  # frames kept ready after the one shown
BEHIND = 4  # frames kept before it (stepping back)


class SharedFiles:
    """One open Recording per file for the whole GUI. A file opened twice in one process
    while its writer appends (the Simulate tab following its run, the Play tab showing it)
    fails to read through the second handle ("can't insert duplicate key"), so the tabs
    share one handle, closed when the last of them lets it go."""

    def __init__(self):
        self._open: dict[Path, list] = {}  # file -> [recording, users]

    def open(self, path: Path) -> Recording:
        with FILES:
            key = Path(path).resolve()
            if key in self._open:
                self._open[key][1] += 1
                self._open[key][0].refresh()
            else:
                self._open[key] = [Recording.open(path), 1]
            return self._open[key][0]

    def close(self, recording: Recording) -> None:
        with FILES:
            key = Path(recording.path).resolve()
            entry = self._open.get(key)
            if entry is None or entry[0] is not recording:
                return
            entry[1] -= 1
            if entry[1] == 0:
                del self._open[key]
                recording.close()


SHARED = SharedFiles()


class FrameReader:
    """Reads the frames after the one last asked for while the player shows them."""

    def __init__(self, recording: Recording, surfaces=None):
        self.recording = recording
        self.surfaces = surfaces  # a function frame -> surface mesh, or None: points only
        self._ready: dict[tuple[int, bool], object] = {}
        self._wanted = 0
        self._surface = False
        self._closed = False
        self._wake = threading.Condition()
        threading.Thread(target=self._read_ahead, daemon=True).start()

    def frame(self, index: int) -> Frame:
        """Frame ``index`` (read now unless it is ready), and read on from it."""
        return self._get(index, False)

    def surface(self, index: int):
        """Frame ``index`` and its surface mesh, reconstructed ahead like the frames."""
        return self._get(index, True)

    def _get(self, index: int, surface: bool):
        with self._wake:
            self._wanted, self._surface = index, surface
            item = self._ready.get((index, surface))
            self._wake.notify()
        return item if item is not None else self._load(index, surface)

    def _load(self, index: int, surface: bool):
        with FILES:
            if self._closed:  # the recording may be closed: read nothing more
                return None
            frame = self.recording.frame(index)
        item = (frame, self.surfaces(frame)) if surface else frame
        with self._wake:
            self._ready[(index, surface)] = item
        return item

    def _next_missing(self, last: int) -> tuple[int, bool] | None:
        for index in range(self._wanted, min(self._wanted + AHEAD, last) + 1):
            if (index, self._surface) not in self._ready:
                return index, self._surface
        return None

    def _read_ahead(self) -> None:
        while True:
            # the frame count reads the file, which another tab may refresh or close: under
            # FILES, before _wake (close() takes _wake holding FILES)
            with FILES:
                if self._closed:
                    return
                last = self.recording.frame_count - 1
            with self._wake:
                missing = self._next_missing(last)
                if missing is None:
                    if not self._closed:
                        self._wake.wait(timeout=0.5)
                    continue
                low, high = self._wanted - BEHIND, self._wanted + AHEAD
                for key in [k for k in self._ready if not low <= k[0] <= high]:
                    del self._ready[key]
            self._load(*missing)

    def close(self) -> None:
        """Stop reading ahead. It takes FILES (re-entrant: a caller may hold it already), so
        no read is in flight once it returns and the recording may close."""
        with FILES, self._wake:
            self._closed = True
            self._wake.notify()


class PlayClock:
    """Which frame is due: frames advance at ``rate`` per second of wall time from where
    playing started; a player that falls behind skips to the frame due, never runs ahead."""

    def __init__(self):
        self.start(0, 1.0)

    def start(self, index: int, rate: float) -> None:
        self.index, self.rate, self.since = index, rate, time.monotonic()

    def due(self) -> int:
        return self.index + int((time.monotonic() - self.since) * self.rate)

    def wait(self, index: int) -> float:
        """Seconds until frame ``index`` is due."""
        return self.since + (index - self.index) / self.rate - time.monotonic()
