"""Children on a lifeline end within seconds of their parent's death, however the parent died."""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from flock_mav import procfs

# A child that stops cleanly on SIGTERM (writes a file), or ignores it to test the grace period.
CHILD = textwrap.dedent("""
    import signal, sys, time
    from flock_mav.lifeline import watch_parent
    stop = []
    if sys.argv[2] == "ignore":
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
    else:
        signal.signal(signal.SIGTERM, lambda *a: stop.append(1))
    import os
    assert watch_parent(grace_s=1.0) == os.getppid()  # the parent it names
    while not stop:
        time.sleep(0.05)
    open(sys.argv[1], "w").write("clean stop")
""")

# A parent that starts two children on its lifeline (one by exec, one by fork) and then just waits.
PARENT = textwrap.dedent("""
    import json, multiprocessing as mp, subprocess, sys, time
    from flock_mav.lifeline import Lifeline
    line = Lifeline()
    out, mode = sys.argv[1], sys.argv[2]
    exec_child = subprocess.Popen([sys.executable, "-c", sys.argv[3], out + "/exec", mode],
                                  pass_fds=line.pass_fds, env=line.env(), start_new_session=True)

    def forked():
        line.adopt_in_fork(grace_s=1.0)
        while True:
            time.sleep(0.05)

    fork_child = mp.get_context("fork").Process(target=forked)
    fork_child.start()
    print(json.dumps([exec_child.pid, fork_child.pid]), flush=True)
    time.sleep(600)
""")


def _wait_gone(pids: list[int], timeout_s: float) -> float:
    t0 = time.monotonic()
    while any(procfs.alive(p) for p in pids):
        if time.monotonic() - t0 > timeout_s:
            for p in pids:
                if procfs.alive(p):
                    os.kill(p, signal.SIGKILL)
            pytest.fail(f"children {[p for p in pids if procfs.alive(p)]} outlived their parent by {timeout_s} s")
        time.sleep(0.05)
    return time.monotonic() - t0


@pytest.mark.parametrize("mode", ["clean", "ignore"])
def test_children_end_when_their_parent_is_killed(tmp_path, mode):
    parent = subprocess.Popen([sys.executable, "-c", PARENT, str(tmp_path), mode, CHILD], stdout=subprocess.PIPE,
                              text=True)
    try:
        pids = json.loads(parent.stdout.readline())
        time.sleep(0.5)
        assert all(procfs.alive(p) for p in pids)
    finally:
        parent.kill()
        parent.wait()
    took = _wait_gone(pids, 8.0)
    if mode == "clean":  # SIGTERM first, so the child's own clean shutdown runs
        assert (tmp_path / "exec").read_text() == "clean stop"
        assert took < 5.0
    else:  # SIGTERM ignored: the grace period (1 s here) ends it anyway
        assert not (tmp_path / "exec").exists()


def test_a_process_not_started_on_a_lifeline_does_nothing(monkeypatch):
    from flock_mav.lifeline import ENV_VAR, watch_parent

    monkeypatch.delenv(ENV_VAR, raising=False)
    assert watch_parent() is None
    monkeypatch.setenv(ENV_VAR, "garbage")
    assert watch_parent() is None


MISSION = """
name = "orphan"
duration_s = 600
[vehicles]
count = 2
layout = "line"
spacing_m = 5
altitude_m = 5
[algorithm]
name = "move-right"
[schedule]
kind = "free"
rate_hz = 2
speedup = 1
"""


@pytest.mark.parametrize("how", [signal.SIGKILL, signal.SIGHUP])
def test_a_killed_or_hung_up_runner_leaves_no_simulator_or_agent(tmp_path, how):
    mission = tmp_path / "m.toml"
    mission.write_text(MISSION)
    out = tmp_path / "run"
    runner = subprocess.Popen([sys.executable, "-m", "flock_mav", "run", str(mission), "--out", str(out)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        while len(kids := procfs.children(runner.pid)) < 3:  # simulator + 2 agents
            assert time.monotonic() < deadline, "the runner never started its simulator and agents"
            assert runner.poll() is None, "the runner ended early"
            time.sleep(0.1)
        time.sleep(1.0)
        os.kill(runner.pid, how)
        runner.wait(30)
    finally:
        if runner.poll() is None:
            runner.kill()
            runner.wait()
    _wait_gone(kids, 15.0)
    if how == signal.SIGHUP:  # ended like SIGTERM: the summary is written
        summary = json.loads((out / "summary.json").read_text())
        assert summary["interrupted"] == "SIGHUP"


def test_a_killed_test_process_leaves_no_simulator_of_sim_process():
    """`sim_vehicle.testing.SimProcess` (the tests' and benchmarks' simulator) is on its starter's lifeline."""
    starter = subprocess.Popen([sys.executable, "-c", textwrap.dedent("""
        import time
        from sim_vehicle.testing import SimProcess
        sim = SimProcess(["--count", "1"])
        sim.start()
        print(sim.proc.pid, flush=True)
        time.sleep(600)
    """)], stdout=subprocess.PIPE, text=True)
    try:
        pid = int(starter.stdout.readline())
        assert procfs.alive(pid)
    finally:
        starter.kill()
        starter.wait()
    _wait_gone([pid], 15.0)


def test_closing_a_lifeline_twice_leaves_a_reused_descriptor_alone():
    from flock_mav.lifeline import Lifeline

    line = Lifeline()
    line.close()
    r, w = os.pipe()  # likely the very numbers just freed
    try:
        line.close()
        os.write(w, b"x")
        assert os.read(r, 1) == b"x"
    finally:
        os.close(r)
        os.close(w)


def test_a_run_whose_parent_dies_stops_its_processes_and_still_writes_its_summary(tmp_path):
    mission = tmp_path / "m.toml"
    mission.write_text(MISSION)
    out = tmp_path / "run"
    parent = subprocess.Popen([sys.executable, "-c", textwrap.dedent(f"""
        import subprocess, sys, time
        from flock_mav.lifeline import Lifeline
        line = Lifeline()
        run = subprocess.Popen([sys.executable, "-m", "flock_mav", "run", {str(mission)!r}, "--out", {str(out)!r}],
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, pass_fds=line.pass_fds,
                               env=line.env())
        print(run.pid, flush=True)
        time.sleep(600)
    """)], stdout=subprocess.PIPE, text=True)
    try:
        runner = int(parent.stdout.readline())
        deadline = time.monotonic() + 60
        while len(kids := procfs.children(runner)) < 3:
            assert time.monotonic() < deadline, "the runner never started its simulator and agents"
            time.sleep(0.1)
        time.sleep(1.0)
    finally:
        parent.kill()
        parent.wait()
    _wait_gone(kids, 15.0)
    _wait_gone([runner], 60.0)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] == "SIGTERM"
