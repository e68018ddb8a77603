"""The watch over a sweep's private Ray instance: `python -m flock_mav.sweep.ray_reaper TEMP_DIR`.

Ray starts the instance's processes itself (GCS, raylet, agents, workers), so they cannot be put on the
sweep's lifeline, and Ray leaves some of them running for about a minute after its driver is killed.
This process is on the sweep's lifeline. While the sweep lives it notes, every `SNAPSHOT_S`, the
sweep's descendants (by parent, with their start times, so a reused pid is never taken for one). When
the sweep ends it stops every process whose environment carries `MARK_ENV` (the instance's processes
inherit it), and unless the sweep said it ends normally (`END` on stdin) also the noted descendants
still running (Ray's
renaming of some processes can overwrite the mark), SIGTERM then SIGKILL after `TERM_GRACE_S`; then it
removes the instance's temp folder.
"""

from __future__ import annotations

import contextlib
import os
import select
import shutil
import signal
import sys
import time
from pathlib import Path

from flock_mav.lifeline import watch_parent
from flock_mav.sweep.signals import StopSignals

MARK_ENV = "FLOCK_MAV_RAY_INSTANCE"
TERM_GRACE_S = 3.0
SNAPSHOT_S = 1.0
END = b"end\n"
"""Written on the watch's stdin by a sweep that ends normally, before it closes the lifeline."""

Proc = tuple[int, str]
"""A process: pid and start time (clock ticks after boot)."""


def _stat(pid: int) -> list[str] | None:
    """/proc/PID/stat after the command name (state, ppid, ...), or None."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()
    except OSError:
        return None


def _living() -> dict[int, list[str]]:
    procs = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit() and (st := _stat(int(entry))) is not None and st[0] != "Z":
            procs[int(entry)] = st
    return procs


def descendants(root: int) -> set[Proc]:
    """The living descendants of `root`, by parent chains."""
    children: dict[int, list[int]] = {}
    procs = _living()
    for pid, st in procs.items():
        children.setdefault(int(st[1]), []).append(pid)
    found: set[Proc] = set()
    todo = [root]
    while todo:
        for pid in children.get(todo.pop(), []):
            found.add((pid, procs[pid][19]))
            todo.append(pid)
    return found


def marked(mark: str) -> set[Proc]:
    """The living processes whose environment holds MARK_ENV=mark."""
    needle = f"\0{MARK_ENV}={mark}\0".encode()
    found = set()
    for pid, st in _living().items():
        with contextlib.suppress(OSError):
            if needle in b"\0" + Path(f"/proc/{pid}/environ").read_bytes():
                found.add((pid, st[19]))
    return found


def _alive(procs: set[Proc]) -> set[Proc]:
    living = _living()
    return {(pid, start) for pid, start in procs if pid in living and living[pid][19] == start}


def reap(procs: set[Proc], temp_dir: str) -> None:
    """Stop `procs` (SIGTERM, SIGKILL after TERM_GRACE_S) and remove temp_dir."""
    for sig, wait_s in ((signal.SIGTERM, TERM_GRACE_S), (signal.SIGKILL, 0.0)):
        for pid, _ in _alive(procs):
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.kill(pid, sig)
        deadline = time.monotonic() + wait_s
        while time.monotonic() < deadline and _alive(procs):
            time.sleep(0.1)
    shutil.rmtree(temp_dir, ignore_errors=True)


def _read_ready() -> bytes:
    """What the sweep wrote on our stdin before closing the lifeline (END on a normal end), without waiting."""
    os.set_blocking(0, False)
    try:
        return os.read(0, len(END))
    except OSError:
        return b""


def main(argv: list[str]) -> int:
    """Note the sweep's descendants until the sweep ends (the lifeline's SIGTERM), then reap them."""
    (temp_dir,) = argv
    stop = StopSignals()  # only records: whichever thread the signal lands on, the loop below acts
    stop.install()
    sweep = os.getppid()
    if not watch_parent():
        return 2
    noted: set[Proc] = set()
    while stop.received is None:
        noted = _alive(noted) | descendants(sweep)
        select.select([stop], [], [], SNAPSHOT_S)
    if _read_ready() == END:  # a normal end: the sweep's other children are its own business
        noted = set()
    reap({(pid, start) for pid, start in noted | marked(temp_dir) if pid not in (os.getpid(), sweep)}, temp_dir)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
