"""What a run reports about its vehicles and its simulator: landed means brought down by a landing, and a
simulator that died fails the run with its cause (real simulator, agents, MAVSDK)."""

import json
import os
import signal
import socket
import subprocess
import sys
import time

import pytest
from mission_proc import RunProc, write_mission
from pymavlink import mavutil

from flock_mav import procfs
from flock_mav.mission.run_cmd import evaluate
from flock_mav.mission.runner import RunState
from flock_mav.mission.spec import parse_mission
from flock_mav.protocol.dialect import mavutil_connection
from flock_mav.protocol.link_security import read_key

FORCE_DISARM_MAGIC = 21196
"""MAV_CMD_COMPONENT_ARM_DISARM param2 that disarms a flying vehicle (ArduPilot's)."""


def _force_disarm(port: int, sysid: int, key_file) -> str:
    """Disarm vehicle `sysid` in flight as the mission's owner: on its (signed) companion link, with the run's
    key, as another component of the vehicle's own system (a stranger is refused: tests/test_security_*);
    the autopilot's STATUSTEXT about it."""
    conn = mavutil_connection(f"udpout:127.0.0.1:{port}", source_system=sysid, source_component=192)
    conn.setup_signing(read_key(key_file), sign_outgoing=True)
    try:
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline:
            conn.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            conn.mav.command_long_send(sysid, 1, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                       0, FORCE_DISARM_MAGIC, 0, 0, 0, 0, 0)
            ack = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.5)
            if ack is not None and ack.command == mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
                assert ack.result == mavutil.mavlink.MAV_RESULT_ACCEPTED, ack
                text = conn.recv_match(type="STATUSTEXT", blocking=True, timeout=2.0)
                return "" if text is None else text.text
        raise AssertionError(f"no COMMAND_ACK to the force-disarm of sysid {sysid}")
    finally:
        conn.close()


@pytest.mark.slow
def test_a_vehicle_disarmed_in_flight_is_not_listed_as_landed(tmp_path):
    run = RunProc(write_mission(tmp_path, 6), tmp_path / "run")
    try:
        run.wait_line("handover to the agents")
        vehicles = run.ready()["vehicles"]
        key = run.out / "signing.key"
        said = [_force_disarm(vehicles[1]["companion_port"], vehicles[1]["sysid"], key)]  # falls mid-mission
        run.wait_line("mission over: landing")
        said.append(_force_disarm(vehicles[2]["companion_port"], vehicles[2]["sysid"], key))  # falls while landing
        assert all("in flight" in text for text in said), said  # both were flying when disarmed
        run.wait(120)
        summary = json.loads((run.out / "summary.json").read_text())
        assert summary["landed"] == [0], run.output()
        assert run.leftovers() == []
    finally:
        run.cleanup()


@pytest.mark.slow
def test_a_simulator_that_dies_at_start_up_fails_the_run_with_its_cause(tmp_path):
    run = RunProc(write_mission(tmp_path, 6), tmp_path / "run")
    try:
        os.kill(run.sim_pid(), signal.SIGKILL)
        code = run.wait(60)
        text = run.output()
        assert code == 1, text
        summary = json.loads((run.out / "summary.json").read_text())  # strict JSON: no NaN
        assert "nan" not in text.lower() and "the mission goes on" not in text, text
        completed = summary["criteria"]["completed"]
        assert not completed["ok"] and "simulator exited with code -9" in completed["value"], completed
        assert [c for c, v in summary["criteria"].items() if v["ok"]] == [], summary["criteria"]
        assert [(e["process"], e["returncode"], e["mission_t_s"]) for e in summary["process_exits"]] == [
            ("sim", -signal.SIGKILL, None)]
        assert run.leftovers() == []
    finally:
        run.cleanup()


def test_no_criterion_holds_for_a_mission_that_never_flew(tmp_path):
    m = parse_mission({"name": "m", "duration_s": 5, "vehicles": {"count": 2, "layout": "line", "spacing_m": 5,
                                                                   "altitude_m": 5},
                       "algorithm": {"name": "move-right"}, "schedule": {"kind": "free", "rate_hz": 2},
                       "criteria": {"no_collisions": True}}, str(tmp_path / "m.toml"))
    state = RunState(tmp_path, error="the simulator exited with code 2: bad world")
    checks = evaluate(m, state, None)
    assert set(checks) >= {"completed", "agents_ran", "no_collisions"}
    assert {name: c["ok"] for name, c in checks.items() if c["ok"]} == {}
    assert checks["agents_ran"]["value"] == "nothing flew"


# A stand-in `sim_vehicle` that gets as far as the real one with `--speedup 1e-300` did: it writes its ready
# file (a control port nobody listens on), then dies with its own words and exit code.
DYING_SIM = """
import json, os, sys, time
ready = sys.argv[sys.argv.index("--ready-file") + 1]
with open(ready + ".part", "w") as f:
    json.dump({"pid": os.getpid(), "control_port": int(os.environ["STAND_IN_PORT"]), "vehicles": []}, f)
os.replace(ready + ".part", ready)
time.sleep(0.2)
print("sim-vehicle: OverflowError: timestamp out of range (test stand-in)", file=sys.stderr, flush=True)
sys.exit(3)
"""


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_a_simulator_that_dies_around_the_connect_fails_the_run_with_its_own_cause(tmp_path):
    shadow = tmp_path / "shadow" / "sim_vehicle"
    shadow.mkdir(parents=True)
    (shadow / "__init__.py").write_text("")
    (shadow / "__main__.py").write_text(DYING_SIM)
    env = {**os.environ, "STAND_IN_PORT": str(_closed_port()),
           "PYTHONPATH": os.pathsep.join([str(shadow.parent), *filter(None, [os.environ.get("PYTHONPATH")])])}
    out = tmp_path / "run"
    p = subprocess.Popen([sys.executable, "-m", "flock_mav", "run", str(write_mission(tmp_path)), "--out", str(out)],
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env, cwd=tmp_path)
    try:
        text, _ = p.communicate(timeout=60)
    finally:
        left = procfs.children(p.pid)
        p.kill()
        p.wait()
    assert p.returncode == 1, text
    summary = json.loads((out / "summary.json").read_text())
    completed = summary["criteria"]["completed"]["value"]
    assert completed.startswith("the simulator exited with code 3") and "(test stand-in)" in completed, completed
    assert "Connect call failed" not in completed
    assert [(e["process"], e["returncode"], e["mission_t_s"]) for e in summary["process_exits"]] == [
        ("sim", 3, None)]
    assert left == []
