"""A stop signal ends the agent at once with a last status record, whichever signal it is."""

import json
import signal
import subprocess
import sys
import time

import pytest


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT, signal.SIGHUP], ids=lambda s: s.name)
def test_a_stop_signal_ends_the_agent_with_its_last_record(tmp_path, signum):
    log = tmp_path / "agent.jsonl"
    agent = subprocess.Popen([sys.executable, "-m", "flock_mav.agent", "--connect", "udpout:127.0.0.1:9",
                              "--algorithm", "move-right", "--altitude", "10", "--log", str(log)],
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 30
        while not (log.exists() and log.read_text()):
            assert agent.poll() is None and time.monotonic() < deadline, agent.stderr.read().decode()
            time.sleep(0.05)
        t0 = time.monotonic()
        agent.send_signal(signum)
        assert agent.wait(10) == 0
        took = time.monotonic() - t0
    finally:
        if agent.poll() is None:
            agent.kill()
            agent.wait()
    last = json.loads(log.read_text().splitlines()[-1])
    assert last["event"] == "stop" and last["reason"] == signum.name
    assert took < 5.0, f"the agent took {took:.2f} s to stop"  # generous: a loaded machine; measured 0.1 s
