"""The watch over a sweep's private Ray instance: `python -m flock_mav.sweep.ray_reaper TEMP_DIR`.

Ray starts the instance's processes itself (GCS, raylet, agents, workers), so they cannot be put on the
sweep's lifeline, and Ray leaves some of them running for about a minute after its driver is killed.
This process is on the sweep's lifeline, which names the sweep's pid. While the sweep lives (is still
this process's parent) it notes, every `SNAPSHOT_S`, the sweep's descendants (by parent, with their
start times, so a reused pid is never taken for one); a sweep that died before the first look leaves
nothing noted, never init's children taken for its own. When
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

from flock_mav import procfs
from flock_mav.lifeline import watch_parent
from flock_mav.procfs import Proc
from flock_mav.signals import StopSignals

MARK_ENV = "FLOCK_MAV_RAY_INSTANCE"
TERM_GRACE_S = 3.0
SNAPSHOT_S = 1.0
END = b"end\n"
"""Written on the watch's stdin by a sweep that ends normally, before it closes the lifeline."""


def note(noted: set[Proc], table: procfs.Table, sweep: int, parent_now: int, own: int) -> set[Proc]:
    """The noted processes still running, and, only while the sweep is still our parent (checked after
    `table` was read, so the table's children of `sweep` are the sweep's own), its descendants in `table`.
    A dead sweep's pid may be 1 or a subreaper's by now, and its children theirs: nothing is added then."""
    still = procfs.running(noted, table)
    if parent_now != sweep or sweep <= 1:
        return still
    return still | {p for p in procfs.descendants(sweep, table) if p[0] != own}


def targets(noted: set[Proc], marked: set[Proc], ended_normally: bool, own: int, sweep: int) -> set[Proc]:
    """What to stop when the sweep has ended: the instance's marked processes, and unless the sweep said
    it ends normally the descendants noted while it lived; never this process or the sweep."""
    chosen = marked if ended_normally else noted | marked
    return {p for p in chosen if p[0] not in (own, sweep) and p[0] > 1}


def marked(mark: str, table: procfs.Table | None = None) -> set[Proc]:
    """The living processes whose environment holds MARK_ENV=mark."""
    table = procfs.snapshot() if table is None else table
    return {(pid, e.start) for pid, e in table.items() if procfs.environ(pid).get(MARK_ENV) == mark}


def reap(procs: set[Proc], temp_dir: str) -> None:
    """Stop `procs` (SIGTERM, SIGKILL after TERM_GRACE_S) and remove temp_dir."""
    for sig, wait_s in ((signal.SIGTERM, TERM_GRACE_S), (signal.SIGKILL, 0.0)):
        for pid, _ in procfs.running(procs):
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.kill(pid, sig)
        deadline = time.monotonic() + wait_s
        while time.monotonic() < deadline and procfs.running(procs):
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
    sweep = watch_parent()  # the pid the sweep had when it started us, not whoever is our parent now
    if sweep is None or sweep <= 1:
        return 2
    own = os.getpid()
    noted: set[Proc] = set()
    while stop.received is None:
        table = procfs.snapshot()
        noted = note(noted, table, sweep, os.getppid(), own)
        select.select([stop], [], [], SNAPSHOT_S)
    reap(targets(noted, marked(temp_dir), _read_ready() == END, own, sweep), temp_dir)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
