"""The results table (`results.csv`): one row per finished run, written as each run finishes.

Each row is appended and flushed to disk at once, so a sweep that is interrupted keeps every run it
finished. A row that brings new columns makes the file be rewritten once with the wider header (to a
temporary file, then renamed over the old one: no moment without a whole table). A last line cut
short by a crash is ignored when the table is read (reading never writes, so `sweep report` may read a
running sweep's table) and removed by the next write.

Cells: empty = none, `true`/`false`, numbers as Python writes them (floats round-trip exactly),
lists and tables as JSON, other text as is.
"""

from __future__ import annotations

import csv
import io
import json
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from flock_mav.atomic import atomic_write
from flock_mav.errors import FlockMavError

LEAD_COLUMNS = ("run_id", "point_id", "index", "seed")
RUN_COLUMNS = ("status", "error", "wall_s", "worker")
TEXT_COLUMNS = frozenset({"run_id", "point_id", "status", "error", "worker"})
"""Columns read back as text whatever they look like (a run id can be all digits)."""
NONDETERMINISTIC = frozenset({"wall_s", "worker", "engine.wall_s", "engine.us_per_activation"})
"""Columns that measure the machine, not the run: left out when rows are compared."""


def _group(column: str) -> int:
    if column in LEAD_COLUMNS:
        return 0
    if column.startswith("param."):
        return 1
    if column in RUN_COLUMNS:
        return 2
    return 3


def encode(value: Any) -> str:
    """One cell's text."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        return repr(value)
    if isinstance(value, list | tuple | dict):
        return json.dumps(value, separators=(",", ":"))
    return str(value).replace("\r", " ").replace("\n", " | ")


def decode(text: str) -> Any:
    """A cell's value (the inverse of `encode` for what sweeps write)."""
    if text == "":
        return None
    if text in ("true", "false"):
        return text == "true"
    if text[0] in "[{":
        try:
            return json.loads(text)
        except json.JSONDecodeError:
            return text
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text


class ResultsTable:
    """results.csv of one sweep folder: read what is there, append rows, drop rows."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.columns: list[str] = []
        self.rows: list[dict[str, Any]] = []
        self.dropped_partial = False
        if self.path.exists():
            self._read()

    def _read(self) -> None:
        data = self.path.read_text(encoding="utf-8")
        if data and not data.endswith("\n"):  # a row cut short by a crash: not a finished run
            data = data[: data.rfind("\n") + 1]
            self.dropped_partial = True
        reader = csv.reader(io.StringIO(data))
        header = next(reader, None)
        if header is None:
            return
        if list(header[: len(LEAD_COLUMNS)]) != list(LEAD_COLUMNS):
            raise FlockMavError(f"{self.path}: not a sweep results table (header starts {header[:4]})")
        self.columns = header
        for i, cells in enumerate(reader, start=2):
            if len(cells) != len(header):
                raise FlockMavError(f"{self.path}: line {i} has {len(cells)} cells, the header {len(header)}")
            self.rows.append({c: (v or None) if c in TEXT_COLUMNS else decode(v)
                              for c, v in zip(header, cells, strict=True)})

    def finished(self, statuses: Iterable[str] = ("ok", "failed", "timeout")) -> set[str]:
        """Ids of runs with a row whose status is one of `statuses`."""
        wanted = set(statuses)
        return {str(r["run_id"]) for r in self.rows if r.get("status") in wanted}

    def append(self, row: Mapping[str, Any]) -> None:
        """Add one run's row to memory and to disk (flushed and synced before returning)."""
        row = dict(row)
        new = [c for c in row if c not in self.columns]
        self.rows.append(row)
        if new or not self.path.exists() or self.dropped_partial:  # the writer repairs a cut-short end
            self.columns = sorted([*self.columns, *new], key=_group)  # stable: order of appearance per group
            self._rewrite()
            return
        with open(self.path, "a", encoding="utf-8", newline="") as f:
            f.write(self._line(row))
            f.flush()
            os.fsync(f.fileno())

    def drop(self, run_ids: Iterable[str]) -> int:
        """Remove the rows of these runs (to run them again); returns how many went."""
        gone = set(run_ids)
        before = len(self.rows)
        self.rows = [r for r in self.rows if str(r["run_id"]) not in gone]
        if len(self.rows) != before:
            self._rewrite()
        return before - len(self.rows)

    def _line(self, row: Mapping[str, Any]) -> str:
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow([encode(row.get(c)) for c in self.columns])
        return buf.getvalue()

    def _rewrite(self) -> None:
        self.dropped_partial = False
        if not self.columns:
            self.columns = [*LEAD_COLUMNS]
        with atomic_write(self.path, newline="") as f:
            f.write(",".join(_quote(c) for c in self.columns) + "\n")
            for row in self.rows:
                f.write(self._line(row))


def _quote(name: str) -> str:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="").writerow([name])
    return buf.getvalue()


def comparable(row: Mapping[str, Any]) -> dict[str, Any]:
    """A row without the columns that measure the machine (for comparing backends and reruns)."""
    return {k: v for k, v in row.items() if k not in NONDETERMINISTIC}
