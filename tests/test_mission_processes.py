"""The mission's Supervisor stops every child it started, a stopped (SIGSTOP) or stubborn one too,
within its grace period."""

import contextlib
import os
import signal
import sys
import time

from flock_mav.mission.processes import Supervisor

# A child with its own SIGTERM handler (as the simulator and the agents have), or one that ignores SIGTERM.
SLEEPER = """
import signal, sys, time
signal.signal(signal.SIGTERM, signal.SIG_IGN if sys.argv[1] == "ignore" else lambda *a: sys.exit(7))
print("up", flush=True)
time.sleep(60)
"""
CLEAN_EXIT = 7


def _start(sup: Supervisor, tmp_path, name: str, mode: str):
    log = tmp_path / f"{name}.log"
    child = sup.start(name, [sys.executable, "-c", SLEEPER, mode], log)
    deadline = time.monotonic() + 20
    while "up" not in log.read_text():
        assert time.monotonic() < deadline, "the child never started"
        time.sleep(0.02)
    return child


def test_a_stopped_child_ends_on_sigterm_at_once_not_after_the_grace_period(tmp_path):
    sup = Supervisor()
    child = _start(sup, tmp_path, "hung", "handle")
    os.kill(child.popen.pid, signal.SIGSTOP)
    t0 = time.monotonic()
    sup.stop_all(timeout_s=5.0)
    took = time.monotonic() - t0
    assert child.returncode == CLEAN_EXIT  # its handler ran: it got SIGTERM and could act on it
    assert took < 5.0


def test_a_child_that_ignores_sigterm_is_killed_after_the_grace_period(tmp_path):
    sup = Supervisor()
    stubborn = [_start(sup, tmp_path, f"stubborn{i}", "ignore") for i in range(3)]
    t0 = time.monotonic()
    sup.stop_all(timeout_s=0.5)
    took = time.monotonic() - t0
    assert [c.returncode for c in stubborn] == [-signal.SIGKILL] * 3
    assert took < 3.0, took  # one grace period for all, not one each


def _open_fds() -> set[int]:
    return {int(fd) for fd in os.listdir("/proc/self/fd")} if os.path.isdir("/proc/self/fd") else set()


def test_a_supervisor_leaves_no_file_descriptor_open_once_it_has_stopped_all(tmp_path):
    before = _open_fds()
    sup = Supervisor()
    _start(sup, tmp_path, "a", "handle")
    assert len(_open_fds()) > len(before)  # the lifeline and the log while the child runs
    sup.stop_all(timeout_s=2.0)
    sup.stop_all(timeout_s=2.0)  # a second stop closes nothing twice
    assert _open_fds() == before
    with Supervisor() as sup2:
        child = _start(sup2, tmp_path, "b", "handle")
    assert child.returncode == CLEAN_EXIT  # leaving the block stopped it
    assert _open_fds() == before


def test_a_child_that_cannot_start_leaks_no_log_descriptor(tmp_path):
    before = _open_fds()
    with Supervisor() as sup, contextlib.suppress(FileNotFoundError):
        sup.start("missing", [str(tmp_path / "no-such-program")], tmp_path / "missing.log")
    assert _open_fds() == before
