"""The tlog format: records of an 8-byte big-endian Unix time in microseconds and one raw frame.

What MAVProxy writes and `pymavlink.mavutil.mavlink_connection("x.tlog")` reads; no header, so a
file cut anywhere is readable up to its last whole record.
"""

from __future__ import annotations

import contextlib
import os
import struct
import sys
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

from flock_mav.protocol.codec import next_candidate

_STAMP = struct.Struct(">Q")


def record(t_unix_us: int, frame: bytes) -> bytes:
    """One tlog record."""
    return _STAMP.pack(t_unix_us) + frame


class TlogWriter:
    """Appends records with one write() per batch, so a killed process leaves whole records.

    `write` puts records on disk at once; `add` queues them until `flush` (a caller that batches
    must flush at a bounded interval, or the queue grows and a killed process loses it).
    A failed write (a full disk, a removed device) never stops the process that logs: the log ends
    there, whole to its last record, `error` says why (once, on stderr too) and `lost` counts what
    was not written.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_APPEND, 0o644)
        self._pending: list[bytes] = []
        self.records = 0
        self.lost = 0
        self.error: str | None = None

    def add(self, t_unix_us: int, frame: bytes) -> None:
        """Queue one record (written at the next flush)."""
        self._pending.append(_STAMP.pack(t_unix_us))
        self._pending.append(frame)
        self.records += 1

    def add_many(self, t_unix_us: int, frames: Iterable[bytes]) -> None:
        """Queue several frames with the same time stamp."""
        stamp = _STAMP.pack(t_unix_us)
        for f in frames:
            self._pending.append(stamp)
            self._pending.append(f)
            self.records += 1

    def write(self, t_unix_us: int, frames: Sequence[bytes]) -> None:
        """Write records of `frames`, all stamped t_unix_us, to the file now (one write())."""
        if not frames:
            return
        if self._fd < 0:
            self.lost += len(frames) if self.error else 0
            return
        stamp = _STAMP.pack(t_unix_us)
        self.records += len(frames)
        self._write(stamp + stamp.join(frames), len(frames))

    def flush(self) -> None:
        """Write every queued record to the file (to the OS: it survives the process being killed)."""
        if self._pending and self._fd >= 0:
            data = b"".join(self._pending)
            count = len(self._pending) // 2
            self._pending.clear()
            self._write(data, count)
        elif self._pending and self.error:
            self.records -= len(self._pending) // 2
            self.lost += len(self._pending) // 2
            self._pending.clear()

    def _write(self, data: bytes, count: int) -> None:
        view = memoryview(data)
        try:
            while view:
                n = os.write(self._fd, view)
                view = view[n:]
        except OSError as exc:
            if view.nbytes != len(data):  # part of a record is on disk: cut the file back to whole records
                with contextlib.suppress(OSError):
                    os.ftruncate(self._fd, os.lseek(self._fd, 0, os.SEEK_END) - (len(data) - view.nbytes))
            self.records -= count
            self.lost += count
            self.error = f"{self.path}: write failed ({exc.strerror or exc}); the log ends here"
            with contextlib.suppress(OSError, ValueError):
                print(f"tlog {self.error}", file=sys.stderr, flush=True)
            with contextlib.suppress(OSError):
                os.close(self._fd)
            self._fd = -1

    def close(self) -> None:
        """Flush and close; further writes are dropped."""
        if self._fd >= 0:
            self.flush()
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


def read_records(path: str | Path) -> Iterator[tuple[int, bytes]]:
    """(t_unix_us, frame) of each whole record of a tlog written by TlogWriter.

    Stops at a truncated last record; skips bytes that are not a record start (resync).
    """
    data = Path(path).read_bytes()
    i = 0
    n = len(data)
    while i + _STAMP.size < n:
        start, total = next_candidate(data, i + _STAMP.size)
        if start < 0:
            return
        if start != i + _STAMP.size:
            i = start - _STAMP.size
            continue
        yield _STAMP.unpack_from(data, i)[0], data[start : start + total]
        i = start + total


def read_messages(path: str | Path, parser: Any) -> Iterator[tuple[int, Any]]:
    """(t_unix_us, message) of each record whose frame `parser` (our dialect) decodes."""
    for t_us, frame in read_records(path):
        try:
            msg = parser.decode(bytearray(frame))
        except Exception:
            continue
        yield t_us, msg
