"""`--version` on both commands, and `flock-mav --help` that speaks to users (instant: no subcommand imported)."""

from __future__ import annotations

import subprocess
import sys

from flock_mav import __version__
from flock_mav.metrics.link_health import shared_counter_gaps


def _run(*argv: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", *argv], capture_output=True, text=True, timeout=60, check=False)


def test_versions():
    assert _run("flock_mav", "--version").stdout.strip() == f"flock-mav {__version__}"
    assert _run("sim_vehicle", "--version").stdout.strip() == f"sim-vehicle (flock-mav) {__version__}"


def test_help_speaks_to_users():
    p = _run("flock_mav", "--help")
    assert p.returncode == 0
    assert "drone swarms" in p.stdout and "--gcs udp:127.0.0.1:14550" in p.stdout and "dialect --install" in p.stdout
    assert "wires subcommands" not in p.stdout  # the module's docstring for developers, shown before


def test_shared_counter_gaps_tell_a_senders_frames_on_other_links_from_loss():
    """One counter across two links (MAVSDK): 0, 2, 4 on one link and 1, 3, 5 on the other; one frame lost."""
    a = ([0.0, 0.2, 0.4], [0, 2, 4])
    b = ([0.1, 0.3, 0.6], [1, 3, 6])  # 5 was lost
    assert shared_counter_gaps([a, b]) == [2, 2]  # link a: 2 gaps that are b's frames; link b: 3 gaps, 1 lost
    separate = ([0.0, 0.2, 0.4], [0, 1, 2]), ([0.1, 0.3, 0.5], [200, 201, 202])  # one counter per link
    assert shared_counter_gaps(list(separate)) is None
    assert shared_counter_gaps([a]) is None
