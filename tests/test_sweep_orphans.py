"""No process outlives a sweep: kill -9 of `flock-mav sweep` ends its workers and, for a SITL sweep, the
mission runner, simulator and agents each worker started (all on lifelines); SIGTERM stops them all too,
with the interrupted exit."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from flock_mav import procfs

ROOT = Path(__file__).resolve().parent.parent
GONE_WITHIN_S = 15.0


def _descendants(root: int) -> dict[tuple[int, int], str]:
    """Every living descendant of `root`: (pid, start time) -> command line."""
    return {proc: procfs.cmdline(proc[0]) for proc in procfs.descendants(root)}


def _alive(key: tuple[int, int]) -> bool:
    return bool(procfs.running([key]))  # the same process, not a reused pid


def _wait_for(procs_ok, proc: subprocess.Popen, timeout_s: float) -> dict[tuple[int, int], str]:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        assert proc.poll() is None, f"the sweep ended early with {proc.returncode}"
        tree = _descendants(proc.pid)
        if procs_ok(tree.values()):
            return tree
        time.sleep(0.1)
    pytest.fail(f"the sweep's processes did not come up: {_descendants(proc.pid)}")


def _gone_within(tree: dict[tuple[int, int], str], timeout_s: float) -> tuple[float, list[str]]:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s and any(_alive(k) for k in tree):
        time.sleep(0.1)
    left = [f"{k[0]} {cmd}" for k, cmd in tree.items() if _alive(k)]
    for k in tree:  # never leave anything behind, whatever the test found
        if _alive(k):
            os.kill(k[0], signal.SIGKILL)
    return time.monotonic() - t0, left


def _sweep(args: list[str]) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "flock_mav", "sweep", *args], cwd=ROOT, stdin=subprocess.DEVNULL,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def _mission_sweep(out: Path) -> subprocess.Popen:
    return _sweep([str(ROOT / "sweeps/free-running-k.toml"), "--out", str(out), "--seeds", "1", "--workers", "1",
                   "--set", "schedule.rate_spread=[0.0]", "--set", "schedule.k=[2]", "--set", "duration_s=120"])


def _flying(cmds) -> bool:
    cmds = list(cmds)
    return any("sim_vehicle" in c for c in cmds) and sum("flock_mav.agent" in c for c in cmds) == 6


def test_kill_9_of_a_sitl_sweep_leaves_no_worker_runner_simulator_or_agent(tmp_path):
    proc = _mission_sweep(tmp_path / "k9")
    try:
        tree = _wait_for(_flying, proc, 120)
        assert len(tree) >= 9  # worker, runner, simulator, 6 agents
        proc.kill()
        proc.wait(10)
        took, left = _gone_within(tree, GONE_WITHIN_S)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)
        proc.stderr.close()
    assert left == [], left
    print(f"kill -9 of a SITL sweep: its {len(tree)} processes gone {took:.1f} s later")


def test_sigterm_of_a_sitl_sweep_stops_the_mission_it_flies(tmp_path):
    proc = _mission_sweep(tmp_path / "term")
    try:
        tree = _wait_for(_flying, proc, 120)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=90)
        took, left = _gone_within(tree, GONE_WITHIN_S)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)
    assert proc.returncode == 130, err
    assert b"interrupted" in err
    assert left == [], left
    assert not list((tmp_path / "term").glob("results.csv")) or b"0 finished runs" in err


def test_kill_9_of_an_engine_sweep_leaves_no_worker(tmp_path):
    proc = _sweep([str(ROOT / "sweeps/ft-k-n.toml"), "--out", str(tmp_path / "e"), "--workers", "2", "--seeds", "4",
                   "--set", "k=[2]", "--set", "n=[6]", "--set", "crashes=[0]", "--set", "activations=200000"])
    try:
        tree = _wait_for(lambda cmds: len(list(cmds)) >= 2, proc, 60)
        proc.kill()
        proc.wait(10)
        took, left = _gone_within(tree, GONE_WITHIN_S)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)
        proc.stderr.close()
    assert left == [], left
