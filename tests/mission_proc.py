"""A `flock-mav run` process for tests: its output line by line (never blocking the test), the processes
it started, and a cleanup that leaves nothing behind (a stopped simulator is continued and killed)."""

from __future__ import annotations

import contextlib
import json
import os
import queue
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from flock_mav import procfs

MISSION = """
name = "slice"
duration_s = {duration}
[vehicles]
count = 3
layout = "line"
spacing_m = 5
altitude_m = 5
[algorithm]
name = "move-right"
[algorithm.params]
step_m = 0.5
[schedule]
kind = "free"
rate_hz = 2
speedup = 5
{faults}
"""


def write_mission(folder: Path, duration: float = 6, faults: str = "") -> Path:
    """A small three-vehicle mission file in `folder`."""
    p = folder / "m.toml"
    p.write_text(MISSION.format(duration=duration, faults=faults))
    return p


alive = procfs.alive
cmdline = procfs.cmdline


class RunProc:
    """`flock-mav run MISSION --out OUT [extra]` in the background."""

    def __init__(self, mission: Path, out: Path, *extra: str, nohup: bool = False) -> None:
        """`nohup`: started as `nohup flock-mav run ...` (SIGHUP ignored from the start; same pid)."""
        self.out = out
        self.proc = subprocess.Popen([*(["nohup"] if nohup else []), sys.executable, "-m", "flock_mav", "run",
                                      str(mission), "--out", str(out), *extra], stdin=subprocess.DEVNULL,
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        self.lines: list[str] = []
        self._q: queue.Queue[str | None] = queue.Queue()
        self._seen: set[int] = set()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.proc.stdout:  # type: ignore[union-attr]
            self._q.put(line)
        self._q.put(None)

    def wait_line(self, text: str, timeout_s: float = 90.0) -> str:
        """The first output line containing `text` (AssertionError with the output so far if none)."""
        deadline = time.monotonic() + timeout_s
        while True:
            self.children()
            try:
                line = self._q.get(timeout=max(0.0, min(0.2, deadline - time.monotonic())))
            except queue.Empty:
                assert time.monotonic() < deadline, f"no line with {text!r} within {timeout_s} s:\n{self.output()}"
                continue
            assert line is not None, f"the runner ended before a line with {text!r}:\n{self.output()}"
            self.lines.append(line)
            if text in line:
                return line

    def output(self) -> str:
        """Everything printed so far (drains what the reader has)."""
        while True:
            try:
                line = self._q.get_nowait()
            except queue.Empty:
                break
            if line is not None:
                self.lines.append(line)
        return "".join(self.lines)

    def children(self) -> list[int]:
        """The runner's live children now (every one seen is remembered for cleanup)."""
        kids = procfs.children(self.proc.pid)
        self._seen.update(kids)
        return kids

    def sim_pid(self, timeout_s: float = 60.0) -> int:
        """The simulator's pid, as soon as it has been started."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for pid in self.children():
                if "sim_vehicle" in cmdline(pid):
                    return pid
            time.sleep(0.01)
        raise AssertionError(f"no simulator started within {timeout_s} s:\n{self.output()}")

    def ready(self) -> dict:
        """The run's ready.json (ports and the simulator's pid)."""
        return json.loads((self.out / "ready.json").read_text())

    def signal(self, sig: int) -> bool:
        """Send `sig` to the runner; False if it has already ended."""
        if self.proc.poll() is not None:
            return False
        os.kill(self.proc.pid, sig)
        return True

    def wait(self, timeout_s: float = 60.0) -> int:
        """Wait for the runner's exit code."""
        return self.proc.wait(timeout_s)

    def leftovers(self) -> list[int]:
        """Processes this run started that are still alive."""
        return [p for p in self._seen if alive(p)]

    def cleanup(self) -> None:
        """Kill whatever is left (the runner, a stopped simulator, agents)."""
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(10)
        for pid in self.leftovers():
            for sig in (signal.SIGCONT, signal.SIGKILL):
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, sig)
        if self.proc.stdout is not None:
            self.proc.stdout.close()
