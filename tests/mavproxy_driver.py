"""Driving MAVProxy from a test: its console through stdin, its output read back from a file."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest

MAVPROXY = Path(sys.executable).parent / "mavproxy.py"
"""MAVProxy's script in this venv (the dev extra installs it)."""
needs_mavproxy = pytest.mark.skipif(not MAVPROXY.exists(), reason="MAVProxy is not installed in this venv (pip "
                                    "install MAVProxy; it is in the dev extra)")


def wait_text(path: Path, text: str, timeout_s: float) -> bool:
    """Whether `text` shows up in the output file within timeout_s."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if text in path.read_text(errors="replace"):
            return True
        time.sleep(0.1)
    return False


def say(p: subprocess.Popen[str], out: Path, cmd: str, reply: str, timeout_s: float = 10) -> None:
    """Type a console command and wait for its reply."""
    p.stdin.write(cmd + "\n")  # type: ignore[union-attr]
    p.stdin.flush()  # type: ignore[union-attr]
    assert wait_text(out, reply, timeout_s), out.read_text()


def stop(p: subprocess.Popen[str]) -> None:
    """SIGTERM, then SIGKILL after 5 s."""
    p.terminate()
    try:
        p.wait(5)
    except subprocess.TimeoutExpired:
        p.kill()
        p.wait()
