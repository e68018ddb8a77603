"""`flock-mav agent --profile FILE`: cProfile statistics of the agent's run, written when it stops."""

from __future__ import annotations

import pstats
import subprocess
import sys


def test_the_agent_writes_its_profile_when_it_stops(tmp_path):
    out = tmp_path / "agent.prof"
    p = subprocess.run([sys.executable, "-m", "flock_mav.agent", "--connect", "udpout:127.0.0.1:9", "--algorithm",
                        "move-right", "--altitude", "10", "--duration", "0.3", "--profile", str(out)],
                       capture_output=True, text=True, timeout=60, check=False)
    assert p.returncode == 0, p.stderr
    assert "stopped (duration)" in p.stdout
    stats = pstats.Stats(str(out))
    assert any(name == "run" and path.endswith("shell.py") for path, _, name in stats.stats)  # type: ignore[attr-defined]
