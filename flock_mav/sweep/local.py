"""The local backend: a pool of worker processes on this machine, one forked process per run.

A process per run means a run that crashes the interpreter (or leaks memory, or hangs) takes only its
own row with it: its death or its timeout becomes a failed row and the pool goes on. Each worker is in
its own process group, so Ctrl-C reaches the sweep alone and the sweep stops the workers itself. Each
worker is on the pool's lifeline (`flock_mav.lifeline`): if the sweep dies without stopping them (kill
-9), they stop within seconds, and so do the mission processes they started.

No signal handler here raises: the sweep's handler records the signal (`StopSignals`) and the pool's
wait loop, woken by it, stops the workers. A worker running an engine run takes a stop signal's default
action (it has nothing to clean up); one flying a mission records it, and its wait for `flock-mav run`
stops the mission's processes (mission_run.py).
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import signal
import time
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from pathlib import Path
from typing import Any

from flock_mav.lifeline import Lifeline
from flock_mav.signals import StopSignals
from flock_mav.sweep.execute import MISSION_TIMEOUT_MARGIN_S, execute_run, failed_row, preload
from flock_mav.sweep.expand import RunSpec

POLL_S = 0.5
STOP_GRACE_S = 10.0
"""How long stopped workers get between SIGTERM and SIGKILL (one grace for all of them)."""
KILL_WAIT_S = 5.0
"""How long a SIGKILLed worker gets to be reaped."""

Row = dict[str, Any]


@dataclass
class _Active:
    process: Any
    conn: Connection
    spec: RunSpec
    started: float


def _child(spec: RunSpec, out: str, conn: Connection, stop: StopSignals, lifeline: Lifeline) -> None:
    os.setpgid(0, 0)
    stop.after_fork()
    if spec.kind == "engine":
        stop.default_action()
    lifeline.adopt_in_fork()  # the sweep's death is a SIGTERM, acted on like the sweep's own stop
    devnull = os.open(os.devnull, os.O_RDWR)
    os.dup2(devnull, 0)
    os.dup2(devnull, 1)
    os.dup2(devnull, 2)
    try:
        stop.check()  # a signal between the fork and here
        row = execute_run(spec, out)
        stop.check()
    except KeyboardInterrupt:
        raise SystemExit(128 + (stop.received or signal.SIGINT)) from None
    conn.send(row)
    conn.close()


class LocalPool:
    """Up to `workers` runs at a time on this machine."""

    name = "process pool"

    def __init__(self, workers: int) -> None:
        if workers < 1:
            raise ValueError("workers must be >= 1")
        self.workers = workers
        self._ctx = mp.get_context("fork")

    def __enter__(self) -> LocalPool:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def describe(self) -> str:
        return f"process pool, {self.workers} worker{'s' if self.workers != 1 else ''}"

    def run(self, specs: Iterable[RunSpec], out: Path, emit: Callable[[Row], None],
            on_start: Callable[[RunSpec], None] | None = None, stop: StopSignals | None = None) -> None:
        """Run every spec; `emit` gets each row as its run ends. A stop signal recorded by `stop` (or
        Ctrl-C) stops the workers and raises `Interrupted` (KeyboardInterrupt)."""
        pending = deque(specs)
        preload(list(pending))
        active: list[_Active] = []
        stop = stop or StopSignals(())  # records nothing: the caller's own handlers apply
        lifeline = Lifeline()
        try:
            while pending or active:
                stop.check()  # after the rows of the runs that ended are emitted
                while pending and len(active) < self.workers:
                    stop.check()
                    spec = pending.popleft()
                    active.append(self._start(spec, out, stop, lifeline))
                    if on_start:
                        on_start(spec)
                waited = [a.conn for a in active] + [a.process.sentinel for a in active]
                if stop.fileno() >= 0:
                    waited.append(stop)
                if stop in wait(waited, timeout=POLL_S):
                    stop.drain()
                for a in list(active):
                    ended = self._check(a)
                    if ended is not None:
                        active.remove(a)
                        row, reported = ended
                        if reported or stop.received is None:  # a worker's death may be the stop's doing
                            emit(row)
        except BaseException:
            _stop(a.process for a in active)
            raise
        finally:
            lifeline.close()

    def _start(self, spec: RunSpec, out: Path, stop: StopSignals, lifeline: Lifeline) -> _Active:
        parent, child = self._ctx.Pipe(duplex=False)
        p = self._ctx.Process(target=_child, args=(spec, str(out), child, stop, lifeline),
                              name=f"sweep-run-{spec.run_id}")
        p.start()
        with contextlib.suppress(OSError):
            os.setpgid(p.pid, p.pid)  # both sides set it, so the group exists before either goes on
        child.close()
        return _Active(p, parent, spec, time.monotonic())

    def _check(self, a: _Active) -> tuple[Row, bool] | None:
        """The run's row if it ended (finished, died or timed out), and whether the worker reported it;
        else None."""
        elapsed = time.monotonic() - a.started
        if a.conn.poll():
            try:
                row = a.conn.recv()
            except (EOFError, OSError):
                row = None
            a.process.join(STOP_GRACE_S)
            _stop([a.process])
            a.conn.close()
            if row is not None:
                return row, True
            return failed_row(a.spec, "failed", _death(a.process), elapsed, "local"), False
        if not a.process.is_alive():
            a.process.join()
            a.conn.close()
            return failed_row(a.spec, "failed", _death(a.process), elapsed, "local"), False
        limit = a.spec.options.timeout_s
        if limit is not None:
            if a.spec.kind == "mission":
                limit += MISSION_TIMEOUT_MARGIN_S
            if elapsed > limit:
                _stop([a.process])
                a.conn.close()
                return failed_row(a.spec, "timeout", f"the run ran longer than timeout_s = {limit:g} s and was "
                                  "stopped", elapsed, "local"), False
        return None


def _death(process: Any) -> str:
    code = process.exitcode
    if code is not None and code < 0:
        with contextlib.suppress(ValueError):
            return f"the worker process died of signal {signal.Signals(-code).name} before reporting"
    return f"the worker process exited with code {code} before reporting"


def _stop(processes: Iterable[Any]) -> None:
    """SIGTERM every worker's process group at once, SIGKILL those left after one shared STOP_GRACE_S
    (only while a worker is not yet reaped, so its pid, which is the group's id, cannot belong to anyone
    else)."""
    workers = list(processes)
    for sig, grace in ((signal.SIGTERM, STOP_GRACE_S), (signal.SIGKILL, KILL_WAIT_S)):
        left = [p for p in workers if p.pid is not None and p.is_alive()]
        for p in left:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(p.pid, sig)
        deadline = time.monotonic() + grace
        for p in left:
            p.join(max(0.0, deadline - time.monotonic()))
