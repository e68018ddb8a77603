"""Progress of a running sweep: runs done and failed, runs per minute, estimated time left.

On a terminal one line is redrawn in place; otherwise (a log, CI) a line is printed at most every
`interval_s` as runs finish. A failed run is announced at once, with its error. Progress is a courtesy:
a stream that cannot be written (a closed pipe, `2>&1 | head -1`, a terminal gone) is given up, and
the sweep goes on (its results table is what matters).
"""

from __future__ import annotations

import contextlib
import errno
import math
import os
import sys
import time
from typing import Any, TextIO

from flock_mav.sweep.expand import RunSpec


def format_duration(seconds: float | None) -> str:
    """`1h 02m`, `3m 20s`, `12s`; `-` when unknown."""
    if seconds is None or not math.isfinite(seconds):
        return "-"
    s = int(round(seconds))
    if s >= 3600:
        return f"{s // 3600}h {s % 3600 // 60:02d}m"
    if s >= 60:
        return f"{s // 60}m {s % 60:02d}s"
    return f"{s}s"


class StatusStream:
    """A text stream for status lines that gives up, silently, on the first failed write or flush."""

    def __init__(self, stream: TextIO) -> None:
        self.stream = stream
        self.broken = False

    def write(self, text: str) -> int:
        """Write, unless the stream failed before; never raises OSError."""
        if not self.broken:
            try:
                self.stream.write(text)
            except (OSError, ValueError) as exc:  # ValueError: the stream was closed
                self._give_up(exc)
        return len(text)

    def flush(self) -> None:
        """Flush, unless the stream failed before; never raises OSError."""
        if not self.broken:
            try:
                self.stream.flush()
            except (OSError, ValueError) as exc:
                self._give_up(exc)

    def isatty(self) -> bool:
        """Whether the stream is a terminal (False once given up)."""
        try:
            return not self.broken and bool(getattr(self.stream, "isatty", lambda: False)())
        except (OSError, ValueError):
            return False

    def _give_up(self, exc: Exception) -> None:
        self.broken = True
        if not (isinstance(exc, BrokenPipeError) or getattr(exc, "errno", None) == errno.EIO):
            return
        # The reader is gone for good: what is still buffered, and anything else written to this file
        # later (an error message, the interpreter's flush at exit), goes nowhere instead of failing
        # again (Python's docs on SIGPIPE).
        with contextlib.suppress(OSError, ValueError, AttributeError):
            fd = self.stream.fileno()
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, fd)
            os.close(devnull)


def status_stream(stream: TextIO | StatusStream | None) -> StatusStream:
    """`stream` (default stderr) as a StatusStream (itself if it is one)."""
    if isinstance(stream, StatusStream):
        return stream
    return StatusStream(stream or sys.stderr)


class Progress:
    """Counts and prints; `clock` is injectable for tests."""

    def __init__(self, name: str, total: int, finished_before: int, stream: TextIO | StatusStream | None = None,
                 interval_s: float = 10.0, clock: Any = time.monotonic) -> None:
        self.name = name
        self.total = total
        self.before = finished_before
        self.stream = status_stream(stream)
        self.tty = self.stream.isatty()
        self.interval_s = interval_s
        self.clock = clock
        self.t0 = clock()
        self.done = 0
        self.failed = 0
        self.running = 0
        self._last = -1e18
        self._drawn = False
        self._last_line = ""

    @property
    def rate_per_min(self) -> float | None:
        """Runs finished per minute in this session."""
        elapsed = self.clock() - self.t0
        return 60.0 * self.done / elapsed if self.done and elapsed > 0 else None

    @property
    def eta_s(self) -> float | None:
        """Seconds until every run has finished, at this session's rate."""
        rate = self.rate_per_min
        remaining = self.total - self.before - self.done
        if remaining <= 0:
            return 0.0
        return None if rate is None else 60.0 * remaining / rate

    def line(self) -> str:
        """`sweep NAME: 40/120 runs, 2 failed, 2 running, 4.1 runs/min, ETA 19m 30s`."""
        rate = self.rate_per_min
        return (f"sweep {self.name}: {self.before + self.done}/{self.total} runs, {self.failed} failed, "
                f"{self.running} running, {'-' if rate is None else f'{rate:.3g}'} runs/min, "
                f"ETA {format_duration(self.eta_s)}")

    def started(self, spec: RunSpec) -> None:
        self.running += 1
        self._show()

    def finished(self, row: dict[str, Any], label: str) -> None:
        self.running = max(0, self.running - 1)
        self.done += 1
        if row.get("status") != "ok":
            self.failed += 1
            self._print(f"  {row.get('status')}: {label}: {row.get('error')}")
        self._show()

    def _show(self, force: bool = False) -> None:
        now = self.clock()
        if self.tty:
            self.stream.write("\r\033[K" + self.line())
            self.stream.flush()
            self._drawn = True
        elif (force and self.line() != self._last_line) or now - self._last >= self.interval_s:
            self._last = now
            self._last_line = self.line()
            self._print(self._last_line)

    def _print(self, text: str) -> None:
        if self.tty and self._drawn:
            self.stream.write("\r\033[K")
            self._drawn = False
        self.stream.write(text + "\n")
        self.stream.flush()

    def close(self) -> None:
        """The final line."""
        if self.tty:
            self._print(self.line())
        else:
            self._show(force=True)
