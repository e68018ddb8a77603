"""A run's name and verdict for the top of a report: the mission's criteria, pass or fail, from summary.json.

Only what the run itself says is shown: the runner's summary.json judges a mission (its criteria and
their figures); a loose log or an engine trace has no criteria, and says so instead of a verdict.
"""

from __future__ import annotations

import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from flock_mav.protocol.identity import vehicle_name
from flock_mav.review.record import RunRecord


@dataclass(frozen=True)
class Criterion:
    """One mission criterion as summary.json judged it."""

    name: str
    ok: bool | None
    """None: not judged (the run ended before the event it judges; `value` says why)."""
    value: str


@dataclass(frozen=True)
class Verdict:
    """The report's heading: what the run is, whether it passed and by which criteria."""

    name: str
    ok: bool | None
    """True or False from summary.json; None when the run has no criteria (loose logs, engine traces)."""
    subtitle: str
    criteria: list[Criterion] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    """Interruptions, errors and process exits the summary records."""


def value_text(v: Any) -> str:
    """A criterion's figure in a few words (floats to 4 significant digits, dicts and lists inline)."""
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.4g}" if abs(v) < 1e4 else f"{v:.0f}"
    if isinstance(v, dict):
        return ", ".join(_field_text(str(k), x) for k, x in v.items() if x is not None)
    if isinstance(v, list):
        return "; ".join(value_text(x) for x in v)
    return "-" if v is None else str(v)


_UNITS = {"_s": "s", "_m": "m", "_mps": "m/s"}
"""Name suffixes that carry a unit (the project's naming rule): shown after the value instead."""


def _who(r: dict[str, Any]) -> Any:
    """The crashed vehicle as the summary names it ("sysid 3 (index 2)"; older summaries: the index)."""
    return r.get("vehicle", r.get("robot"))


def _field_text(key: str, v: Any) -> str:
    if key == "reform_after_crash" and isinstance(v, list):
        return "; ".join(f"re-formed {value_text(r.get('reform_time'))} s after the crash of {_who(r)}"
                         if r.get("reform_time") is not None else f"not re-formed after the crash of {_who(r)}"
                         for r in v if isinstance(r, dict))
    for suffix, unit in _UNITS.items():
        if key.endswith(suffix) and isinstance(v, int | float) and not isinstance(v, bool):
            return f"{key.removesuffix(suffix).replace('_', ' ')} {value_text(v)} {unit}"
    return f"{key.replace('_', ' ')} {value_text(v)}"


def run_name(record: RunRecord) -> str:
    """The run's name: the mission's (summary.json, else the run folder's mission file: a killed run
    has no summary), else the folder or file the logs share."""
    summary = (record.summary or {}).get("run_summary") or {}
    if isinstance(summary.get("mission"), str):
        return summary["mission"]
    if record.mission_text:
        try:
            name = tomllib.loads(record.mission_text).get("name")
        except tomllib.TOMLDecodeError:
            name = None
        if isinstance(name, str) and name:
            return name
    if not record.paths:
        return "run"
    if len(record.paths) == 1:
        return Path(record.paths[0]).name
    common = Path(os.path.commonpath([str(Path(p).resolve()) for p in record.paths]))
    return common.name or str(common)


def _subtitle(record: RunRecord) -> str:
    parts = [f"{len(record.robots)} {'vehicles' if record.time_unit == 's' else 'robots'}"]
    if record.algorithm:
        parts.append(f"{record.algorithm} ({record.model or '?'}, k = {record.k})" if record.k is not None
                     else record.algorithm)
    unit = " s" if record.time_unit == "s" else " engine time units"
    parts.append(f"{record.end_t - record.start_t:.4g}{unit} ({record.source})")
    if record.crashes:
        su = " s" if record.time_unit == "s" else ""
        t0 = record.handover_t if record.handover_t is not None and record.time_unit == "s" else None
        base = "mission t = " if t0 is not None else ""  # mission time, 0 at the handover, as the summary says
        who = vehicle_name if record.time_unit == "s" else record.label  # MAVLink vehicles as the CLI names them
        parts.append("crashes: " + ", ".join(f"{who(c.robot)} at {base}{c.t - (t0 or 0.0):.4g}{su}"
                                             for c in record.crashes))
    return " · ".join(parts)


def verdict(record: RunRecord) -> Verdict:
    """The verdict of a reviewed run, from its summary.json when it has one."""
    summary = (record.summary or {}).get("run_summary") or {}
    criteria = summary.get("criteria")
    name, sub = run_name(record), _subtitle(record)
    if not isinstance(criteria, dict):
        return Verdict(name, None, sub)
    rows = [Criterion(str(k), None if c.get("ok") is None else bool(c.get("ok")), value_text(c.get("value")))
            for k, c in criteria.items() if isinstance(c, dict)]
    notes = []
    if summary.get("interrupted"):
        notes.append(f"interrupted by {summary['interrupted']}")
    if summary.get("error"):
        notes.append(f"error: {summary['error']}")
    for e in summary.get("process_exits") or []:
        when = e.get("mission_t_s")
        notes.append(f"{e.get('process')} exited with code {e.get('returncode')}"
                     + ("" if when is None else f" at mission t = {when} s"))
    ok = summary.get("ok")
    return Verdict(name, bool(ok) if ok is not None else all(c.ok is True for c in rows), sub, rows, notes)
