"""The process table, read from /proc (Linux): parents, children, descendants, liveness, CPU, memory,
command lines. The walks over a table (`descendants`, `children`) are plain functions of a snapshot,
so callers can test them on a made-up one.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import NamedTuple

PAGE = os.sysconf("SC_PAGE_SIZE")
TICKS = os.sysconf("SC_CLK_TCK")

Proc = tuple[int, int]
"""A process: pid and start time (clock ticks after boot), so a reused pid is never taken for it."""


class Entry(NamedTuple):
    """One living process in a snapshot."""

    ppid: int
    start: int


Table = Mapping[int, Entry]
"""pid -> Entry for every living (not zombie) process."""


def stat(pid: int) -> list[str] | None:
    """The fields of /proc/PID/stat after the command name (state, ppid, ...), or None once it is gone."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None


def _entry(fields: list[str] | None) -> Entry | None:
    if fields is None or fields[0] == "Z":
        return None
    return Entry(int(fields[1]), int(fields[19]))


def entry(pid: int) -> Entry | None:
    """`pid`'s parent and start time while it lives (a zombie does not), else None."""
    return _entry(stat(pid))


def parent_pid(pid: int) -> int | None:
    """The parent of a living `pid`, or None."""
    e = entry(pid)
    return None if e is None else e.ppid


def alive(pid: int) -> bool:
    """True while `pid` exists and is not a zombie."""
    return entry(pid) is not None


def snapshot() -> dict[int, Entry]:
    """Every living process now."""
    table = {}
    for name in os.listdir("/proc"):
        if name.isdigit() and (e := entry(int(name))) is not None:
            table[int(name)] = e
    return table


def children(pid: int, table: Table | None = None) -> list[int]:
    """The living processes whose parent is `pid` (in `table`, default: a new snapshot)."""
    table = snapshot() if table is None else table
    return sorted(p for p, e in table.items() if e.ppid == pid)


def descendants(root: int, table: Table | None = None) -> set[Proc]:
    """The living descendants of `root` by parent chains (in `table`, default: a new snapshot)."""
    table = snapshot() if table is None else table
    kids: dict[int, list[int]] = {}
    for pid, e in table.items():
        kids.setdefault(e.ppid, []).append(pid)
    found: set[Proc] = set()
    todo = [root]
    while todo:
        for pid in kids.get(todo.pop(), []):
            if (pid, table[pid].start) not in found:
                found.add((pid, table[pid].start))
                todo.append(pid)
    return found


def running(procs: Iterable[Proc], table: Table | None = None) -> set[Proc]:
    """Those of `procs` still alive (the same processes: same pid and start time), in `table` (default:
    each one read now)."""
    found = set()
    for pid, start in procs:
        e = entry(pid) if table is None else table.get(pid)
        if e is not None and e.start == start:
            found.add((pid, start))
    return found


def argv(pid: int) -> list[str]:
    """The command line's arguments of `pid` ([] once it is gone)."""
    try:
        raw = Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return []
    return [a.decode(errors="replace") for a in raw.split(b"\0")[:-1]] if raw else []


def cmdline(pid: int) -> str:
    """The command line of `pid`, arguments joined by spaces ('' once it is gone)."""
    return " ".join(argv(pid))


def environ(pid: int) -> dict[str, str]:
    """The environment `pid` started with ({} if gone or not readable)."""
    with contextlib.suppress(OSError):
        raw = Path(f"/proc/{pid}/environ").read_bytes()
        pairs = (item.decode(errors="replace").partition("=") for item in raw.split(b"\0") if item)
        return {k: v for k, _, v in pairs}
    return {}


def cpu_s(pid: int) -> float:
    """User plus system CPU seconds `pid` has used (OSError once it is gone)."""
    fields = stat(pid)
    if fields is None:
        raise ProcessLookupError(pid)
    return (int(fields[11]) + int(fields[12])) / TICKS


def rss_mb(pid: int) -> float:
    """Resident set size of `pid`, MB (10^6 bytes) (OSError once it is gone)."""
    return int(Path(f"/proc/{pid}/statm").read_text().split()[1]) * PAGE / 1e6
