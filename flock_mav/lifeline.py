"""A child process's tie to its parent's life: it ends within seconds of its parent's death, however
the parent died (SIGKILL, a closed terminal, a crash).

Two mechanisms, because each alone can miss one case:
- a pipe whose write end only the parent holds: a watchdog thread in the child blocks on the read end
  and sees end-of-file the moment the parent is gone (any POSIX system; the kernel closes the write end
  of a dead process, however it died);
- on Linux, the parent-death signal (prctl PR_SET_PDEATHSIG), which reaches the child even while its
  threads are stuck; the kernel sends it when the *thread* that started the child ends, so children
  must be started from a thread that lives as long as the parent (here, always the main thread).

The child is told through one environment variable, `FLOCK_MAV_LIFELINE=FD:PARENT_PID`. On the parent's
death it sends itself SIGTERM, so its own clean shutdown runs (logs closed, its own children stopped,
a summary written), and ends itself after a grace period if that shutdown hangs.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import sys
import threading
import time
from collections.abc import Mapping

ENV_VAR = "FLOCK_MAV_LIFELINE"
GRACE_S = 10.0
"""How long a child whose parent died gets for its own shutdown after SIGTERM before it ends itself."""
ORPHAN_EXIT_CODE = 128 + signal.SIGTERM
_PR_SET_PDEATHSIG = 1


class Lifeline:
    """The parent's side: one pipe shared by all its children (nobody writes; only the closing counts)."""

    def __init__(self) -> None:
        self.read_fd, self._write_fd = os.pipe()  # not inherited across exec (PEP 446)
        self.parent_pid = os.getpid()

    @property
    def pass_fds(self) -> tuple[int, ...]:
        """`subprocess.Popen(pass_fds=...)` for a child on this lifeline."""
        return (self.read_fd,)

    def env(self, base: Mapping[str, str] | None = None) -> dict[str, str]:
        """`subprocess.Popen(env=...)` for a child on this lifeline: `base` (default: ours) and the tie."""
        return {**(os.environ if base is None else base), ENV_VAR: f"{self.read_fd}:{self.parent_pid}"}

    def adopt_in_fork(self, grace_s: float = GRACE_S) -> None:
        """Called first thing in a child made by `os.fork` (multiprocessing's fork context): the fork
        copied the write end, which would keep the pipe open for as long as the child lives."""
        with contextlib.suppress(OSError):
            os.close(self._write_fd)
        _watch(self.read_fd, self.parent_pid, grace_s)

    def close(self) -> None:
        """Close both ends (children still alive then see their parent as gone); idempotent, so a
        second close never closes a descriptor number that was meanwhile reused."""
        for fd in (self.read_fd, self._write_fd):
            if fd >= 0:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self.read_fd = self._write_fd = -1


def watch_parent(grace_s: float = GRACE_S) -> int | None:
    """In a child started on a `Lifeline`: end this process when the parent dies.

    Returns the pid of the parent the child was started by (which may be dead already: compare it with
    `os.getppid()`), or None (and does nothing) when this process was not started on a lifeline."""
    value = os.environ.pop(ENV_VAR, "")
    fd_text, _, pid_text = value.partition(":")
    if not (fd_text.isdigit() and pid_text.isdigit()):
        return None
    _watch(int(fd_text), int(pid_text), grace_s)
    return int(pid_text)


def _watch(fd: int, parent_pid: int, grace_s: float) -> None:
    _set_parent_death_signal(signal.SIGTERM)
    threading.Thread(target=_wait_for_eof, args=(fd, parent_pid, grace_s), name="lifeline", daemon=True).start()


def _wait_for_eof(fd: int, parent_pid: int, grace_s: float) -> None:
    while os.getppid() == parent_pid:  # else the parent died before the signal was armed
        try:
            if not os.read(fd, 1):
                break
        except InterruptedError:
            continue
        except OSError:
            break
    _on_parent_death(grace_s)


def _on_parent_death(grace_s: float) -> None:
    with contextlib.suppress(OSError, ValueError):
        sys.stderr.write(f"parent process gone: stopping (pid {os.getpid()})\n")
        sys.stderr.flush()
    os.kill(os.getpid(), signal.SIGTERM)
    time.sleep(grace_s)
    os._exit(ORPHAN_EXIT_CODE)


def _set_parent_death_signal(sig: int) -> None:
    if not sys.platform.startswith("linux"):
        return
    with contextlib.suppress(OSError, AttributeError):
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, int(sig), 0, 0, 0)
