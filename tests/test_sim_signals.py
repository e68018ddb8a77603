"""A stop signal ends the simulator at once and cleanly, in whatever wait its loop is."""

from __future__ import annotations

import signal
import time

import pytest

from sim_vehicle.testing import SimProcess

SLOW_SPEEDUP = "0.001"
"""One 20 ms frame per 20 s of wall time: the loop waits about 20 s in one select."""
STOP_BOUND_S = 5.0
"""Generous against the 2 s the issue allows a whole run to stop in; measured about 0.05 s."""


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT, signal.SIGHUP], ids=lambda s: s.name)
def test_a_stop_signal_ends_a_waiting_simulator_at_once_with_its_summary(signum):
    with SimProcess(["--count", "1", "--speedup", SLOW_SPEEDUP]) as sim:
        time.sleep(0.5)  # into its first long wait
        t0 = time.monotonic()
        sim.proc.send_signal(signum)  # type: ignore[union-attr]
        sim.proc.wait(30)  # type: ignore[union-attr]
        took = time.monotonic() - t0
        assert sim.proc.returncode == 0, sim.stderr()  # type: ignore[union-attr]
        assert "sim-vehicle: stopped at t=" in sim.stdout()
        assert took < STOP_BOUND_S, f"stopping took {took:.1f} s"


@pytest.mark.parametrize("speedup", ["1e-300", "5e-324"])
def test_an_absurdly_slow_clock_still_serves_and_stops(speedup):
    """Its next frame is further away than the platform can wait: the loop waits in bounded steps."""
    with SimProcess(["--count", "1", "--speedup", speedup]) as sim:
        time.sleep(1.5)
        assert sim.alive(), sim.stderr()
        assert sim.control("status")["t_s"] < 0.1
        assert sim.stop() == 0, sim.stderr()


def test_a_simulator_started_under_nohup_goes_on_after_sighup(tmp_path):
    """A hang-up ignored when the simulator started (nohup) stays ignored, as in the runner and the sweep."""
    import subprocess
    import sys

    ready = tmp_path / "ready.json"
    sim = subprocess.Popen([sys.executable, "-m", "sim_vehicle", "--count", "1", "--base-port", "0",
                            "--ready-file", str(ready)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                           preexec_fn=lambda: signal.signal(signal.SIGHUP, signal.SIG_IGN))  # noqa: PLW1509
    try:
        deadline = time.monotonic() + 20
        while not ready.exists():
            assert sim.poll() is None and time.monotonic() < deadline
            time.sleep(0.05)
        sim.send_signal(signal.SIGHUP)
        time.sleep(1.0)
        assert sim.poll() is None, "a hang-up ignored at start stopped the simulator"
        sim.send_signal(signal.SIGTERM)
        assert sim.wait(10) == 0
    finally:
        if sim.poll() is None:
            sim.kill()
            sim.wait()
