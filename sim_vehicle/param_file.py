"""Parameter files: ArduPilot's `.parm` (`NAME VALUE` per line, `#` comments) and `[params]` tables.

The names and ranges are the autopilot's (sim_vehicle/params.py). A value out of range or an unknown
name is an error naming the file and line, not a silent clamp. Read-only parameters (the system
ids, SYSID_ENFORCE) are skipped in `.parm` files, which `param save` writes whole, and refused in a
hand-written `[params]` table.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from flock_mav.errors import ParameterError
from sim_vehicle.params import INDEX, TABLE

_SPLIT = re.compile(r"[\s,]+")


@dataclass(frozen=True)
class ParmFile:
    """A parsed `.parm` file: its settings in order, and the read-only names it skipped (with lines)."""

    values: tuple[tuple[str, float], ...]
    skipped: tuple[tuple[int, str], ...]


def check_value(name: str, value: Any, where: str) -> float:
    """`value` of parameter `name` as a float, or a ParameterError at `where` saying what is wrong."""
    k = INDEX.get(name)
    if k is None:
        raise ParameterError(where, f"unknown parameter {name}; known: {', '.join(sorted(INDEX))}")
    p = TABLE[k]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(where, f"{name} must be a number", value)
    v = float(value)
    if not math.isfinite(v) or not p.low <= v <= p.high:
        raise ParameterError(where, f"{name} must be within [{p.low:g}, {p.high:g}]", value)
    return v


def parse_parm(text: str, source: str) -> ParmFile:
    """The settings of a `.parm` file's text (MAVProxy's `param save` and ArduPilot's defaults format;
    comma-separated lines as Mission Planner writes them are read too)."""
    values: list[tuple[str, float]] = []
    skipped: list[tuple[int, str]] = []
    for n, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        where = f"{source}:{n}"
        parts = [x for x in _SPLIT.split(line) if x]
        if len(parts) != 2:
            raise ParameterError(where, "expected NAME VALUE", raw.strip())
        name, text_value = parts[0].upper(), parts[1]
        try:
            number = float(text_value)
        except ValueError:
            raise ParameterError(where, f"{name}: value is not a number", text_value) from None
        if name in INDEX and TABLE[INDEX[name]].read_only:
            skipped.append((n, name))
            continue
        values.append((name, check_value(name, number, where)))
    return ParmFile(tuple(values), tuple(skipped))


def load_parm(path: str | Path) -> ParmFile:
    """Parse the `.parm` file at `path` (errors name the file and the line)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ParameterError(str(p), f"cannot read the parameter file: {exc}") from None
    return parse_parm(text, str(p))


def params_table(table: Any, prefix: str = "params") -> tuple[tuple[str, float], ...]:
    """A world's or mission's `[params]` table, checked (read-only names refused)."""
    if not isinstance(table, dict):
        raise ParameterError(prefix, "must be a table of NAME = value")
    out = []
    for name, value in table.items():
        where = f"{prefix}.{name}"
        v = check_value(str(name), value, where)
        if TABLE[INDEX[str(name)]].read_only:
            raise ParameterError(where, f"{name} is read-only (set by the simulator)")
        out.append((str(name), v))
    return tuple(out)


def merged(*layers: tuple[tuple[str, float], ...]) -> tuple[tuple[str, float], ...]:
    """Parameter settings with later layers winning, in first-seen order."""
    out: dict[str, float] = {}
    for layer in layers:
        out.update(layer)
    return tuple(out.items())
