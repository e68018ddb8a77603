"""Child processes of a mission (the simulator, one agent per vehicle): start, watch, stop them all.

Every child gets its own process group, so stopping it also stops anything it started; `stop_all`
sends SIGTERM (and SIGCONT, so a stopped child acts on it), waits, then SIGKILLs what is left, so a run
never leaves a process behind, however hung a child is. Every child is on the supervisor's lifeline too
(`flock_mav.lifeline`): should this process die without stopping them (SIGKILL, a crash), they stop
themselves within seconds. A child that dies on its own is reported once (time, exit code), and the
mission goes on.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

from flock_mav.lifeline import Lifeline


@dataclass
class Child:
    """One started process, its log file and, once it has ended, how."""

    name: str
    popen: subprocess.Popen[bytes]
    log_path: Path
    started_s: float
    ended_s: float | None = None
    returncode: int | None = None
    expected_stop: bool = False
    _log: IO[bytes] | None = field(default=None, repr=False)

    @property
    def alive(self) -> bool:
        return self.returncode is None and self.popen.poll() is None


class Supervisor:
    """Owns the mission's children; `poll` reports unexpected exits, `stop_all` ends everything (and
    closes the lifeline). As a context manager, leaving the block stops all."""

    def __init__(self, clock: object = time.monotonic) -> None:
        self.children: list[Child] = []
        self._clock = clock
        self._lifeline: Lifeline | None = Lifeline()

    def __enter__(self) -> Supervisor:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.stop_all()

    def start(self, name: str, argv: list[str], log_path: Path, env: dict[str, str] | None = None) -> Child:
        """Start `argv` with stdout and stderr appended to `log_path`."""
        lifeline = self._lifeline
        if lifeline is None:
            raise RuntimeError("Supervisor.start after stop_all: its lifeline is closed")
        log = open(log_path, "ab")  # noqa: SIM115  (closed when the child is reaped)
        try:
            popen = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                     start_new_session=True, pass_fds=lifeline.pass_fds,
                                     env=lifeline.env({**os.environ, **(env or {})}))
        except BaseException:
            log.close()
            raise
        child = Child(name, popen, log_path, self._clock(), _log=log)  # type: ignore[operator]
        self.children.append(child)
        return child

    def poll(self) -> list[Child]:
        """Children that ended since the last poll without being asked to."""
        ended = []
        for c in self.children:
            if c.returncode is None and c.popen.poll() is not None:
                c.returncode = c.popen.returncode
                c.ended_s = self._clock()  # type: ignore[operator]
                self._close(c)
                if not c.expected_stop:
                    ended.append(c)
        return ended

    def stop(self, child: Child, timeout_s: float = 5.0) -> int | None:
        """SIGTERM the child's process group, then SIGKILL after `timeout_s`; returns its exit code."""
        child.expected_stop = True
        if child.popen.poll() is None:
            _terminate_group(child.popen)
            try:
                child.popen.wait(timeout_s)
            except subprocess.TimeoutExpired:
                _signal_group(child.popen, signal.SIGKILL)
                child.popen.wait(5.0)
        else:
            _signal_group(child.popen, signal.SIGKILL)  # stragglers of a group whose leader ended
        if child.returncode is None:
            child.returncode = child.popen.returncode
            child.ended_s = self._clock()  # type: ignore[operator]
        self._close(child)
        return child.returncode

    def kill(self, child: Child) -> None:
        """SIGKILL the child as a fault would, without marking the exit as expected."""
        _signal_group(child.popen, signal.SIGKILL)

    def terminate_all(self) -> None:
        """SIGTERM every child (agents first: they were started last) without waiting."""
        for c in reversed(self.children):
            c.expected_stop = True
            if c.popen.poll() is None:
                _terminate_group(c.popen)

    def stop_all(self, timeout_s: float = 5.0) -> None:
        """Stop every child: SIGTERM to all, `timeout_s` for them to end, then SIGKILL to what is left;
        then close the lifeline (no child can be started after this)."""
        try:
            self.terminate_all()
            deadline = time.monotonic() + timeout_s
            for c in reversed(self.children):
                with contextlib.suppress(subprocess.TimeoutExpired):
                    c.popen.wait(max(0.0, deadline - time.monotonic()))
            for c in reversed(self.children):  # what is left after the grace period, all at once
                if c.popen.poll() is None:
                    _signal_group(c.popen, signal.SIGKILL)
            for c in reversed(self.children):
                c.popen.wait(5.0)
                if c.returncode is None:
                    c.returncode = c.popen.returncode
                    c.ended_s = self._clock()  # type: ignore[operator]
                self._close(c)
        finally:
            if self._lifeline is not None:  # once: a second os.close could hit a reused descriptor
                self._lifeline.close()
                self._lifeline = None

    @staticmethod
    def _close(c: Child) -> None:
        if c._log is not None:
            c._log.close()
            c._log = None


def _signal_group(popen: subprocess.Popen[bytes], sig: int) -> None:
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(popen.pid, sig)


def _terminate_group(popen: subprocess.Popen[bytes]) -> None:
    """SIGTERM the group, then SIGCONT: a stopped (SIGSTOP, SIGTSTP) process would hold SIGTERM pending."""
    _signal_group(popen, signal.SIGTERM)
    _signal_group(popen, signal.SIGCONT)
