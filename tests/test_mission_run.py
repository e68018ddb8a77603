"""`flock-mav run`, end to end with real processes: simulator, one agent per vehicle, MAVSDK."""

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mission_proc import write_mission
from pymavlink import mavutil


def _leftovers(marker: str) -> list[str]:
    out = subprocess.run(["ps", "-eo", "pid,args"], capture_output=True, text=True, check=True).stdout
    return [line for line in out.splitlines() if marker in line and "ps -eo" not in line]


def _truth_positions(tlog: Path) -> dict[int, list[tuple[float, int, int]]]:
    conn = mavutil.mavlink_connection(str(tlog), dialect="ardupilotmega")
    out: dict[int, list[tuple[float, int, int]]] = {}
    while (m := conn.recv_match(type="GLOBAL_POSITION_INT")) is not None:
        out.setdefault(m.get_srcSystem(), []).append((m._timestamp, m.lat, m.lon))
    return out


@pytest.mark.slow
def test_mission_flies_end_to_end_and_leaves_a_complete_run_folder(tmp_path):
    faults = '[[faults]]\nkind = "crash"\nvehicle = 1\nat_s = 2\n'
    out = tmp_path / "run"
    p = subprocess.run([sys.executable, "-m", "flock_mav", "run", str(write_mission(tmp_path, 6, faults)), "--out",
                        str(out)], capture_output=True, text=True, timeout=240, check=False)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "handover to the agents" in p.stdout and "mission slice: OK" in p.stdout
    summary = json.loads((out / "summary.json").read_text())
    assert summary["ok"] and summary["landed"] == [0, 2]
    for name in ("mission.toml", "world.toml", "world.tlog", "sim.log", "gcs.log"):
        assert (out / name).exists(), name
    assert len(list((out / "links").glob("*.tlog"))) == 6
    for i in range(3):
        records = [json.loads(x) for x in (out / "agents" / f"agent{i:03d}.jsonl").read_text().splitlines()]
        assert records[-1]["event"] == "stop" and records[-1]["reason"] == "SIGTERM"
        assert records[-1]["setpoints"] == records[-1]["activations"]
        if i != 1:  # vehicle 1 crashes 2 s after the handover, maybe before its first activation
            assert records[-1]["activations"] > 0
    truth = _truth_positions(out / "world.tlog")
    assert set(truth) == {1, 2, 3}
    crash_t = summary["handover_t_s"] + 2.0
    frozen = {(lat, lon) for t, lat, lon in truth[2] if t - truth[2][0][0] > crash_t + 0.5}
    assert len(frozen) == 1  # the crashed vehicle never moved again
    assert _leftovers(str(out)) == []


@pytest.mark.slow
def test_sigterm_stops_every_process_and_keeps_logs_readable(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "flock_mav", "run", str(write_mission(tmp_path, 120)), "--out",
                             str(out)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    deadline = time.monotonic() + 120
    for line in proc.stdout:  # type: ignore[union-attr]
        if "handover to the agents" in line or time.monotonic() > deadline:
            break
    time.sleep(2.0)
    proc.send_signal(signal.SIGTERM)
    rest = proc.communicate(timeout=60)[0]
    assert proc.returncode == 1, rest
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] == "SIGTERM" and not summary["ok"]
    assert _leftovers(str(out)) == []
    assert set(_truth_positions(out / "world.tlog")) == {1, 2, 3}


@pytest.mark.slow
def test_an_agent_that_dies_is_reported_and_the_mission_goes_on(tmp_path):
    faults = '[[faults]]\nkind = "agent_kill"\nvehicle = 2\nat_s = 1\n'
    out = tmp_path / "run"
    p = subprocess.run([sys.executable, "-m", "flock_mav", "run", str(write_mission(tmp_path, 5, faults)), "--out",
                        str(out)], capture_output=True, text=True, timeout=240, check=False)
    summary = json.loads((out / "summary.json").read_text())
    exits = summary["process_exits"]
    assert [e["process"] for e in exits] == ["agent2"] and exits[0]["returncode"] == -signal.SIGKILL
    assert 1.0 <= exits[0]["mission_t_s"] <= 4.0
    assert p.returncode == 0, p.stdout + p.stderr
    assert "agent2 exited with code -9" in p.stdout
    assert _leftovers(str(out)) == []
