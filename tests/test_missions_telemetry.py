"""Telemetry perception in whole missions (real processes, real UDP, MAVSDK): an agent flies beside a
"stock autopilot", a simulator that sends no message of our dialect on the companion link."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from flock_mav.protocol.dialect import parser
from flock_mav.protocol.identity import AUTOPILOT_COMPID
from flock_mav.protocol.tlog import read_records
from sim_vehicle.faults import DIALECT_IDS, frame_msg_id

STOCK = """
name = "stock-autopilot"
description = "F_T agents over telemetry beside vehicles that send no FLOCK_* message"
duration_s = 40

[origin]
lat_deg = -35.363261
lon_deg = 149.165230
alt_m = 584.0

[vehicles]
count = 4
start = [[0.0, 4.0], [4.0, 0.0], [-4.0, 0.0], [0.0, -4.0]]
altitude_m = 10.0

[algorithm]
name = "ft"
[algorithm.params]
d_m = 6.0
eps_r_m = 2.5
model = "async"
leader_step_m = 0.1

[schedule]
kind = "free"
k = 2
rate_hz = 2.0
jitter = 0.1
speedup = 8.0
seed = 3

[perception]
source = "telemetry"
look = "own-clock"
rate_hz = 10.0
latency_ms = 50.0
loss = 0.05
look_wait_s = 0.45
dialect = false

[[faults]]
kind = "crash"
vehicle = 2
at_s = 20

[criteria]
no_collisions = true
"""
MISSIONS = Path(__file__).resolve().parent.parent / "missions"
ALLOWED = {"HEARTBEAT", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED", "HOME_POSITION", "COMMAND_ACK"}
"""What the agent's telemetry perception needs from its vehicle (it ignores the rest of the stream)."""


@pytest.mark.slow
def test_an_agent_with_telemetry_perception_flies_beside_a_stock_autopilot(tmp_path):
    mission = tmp_path / "stock.toml"
    mission.write_text(STOCK)
    out = tmp_path / "run"
    p = subprocess.run([sys.executable, "-m", "flock_mav", "run", str(mission), "--out", str(out)],
                       capture_output=True, text=True, timeout=300, check=False)
    why = f"{p.stdout[-3000:]}\n{p.stderr[-2000:]}"
    summary = json.loads((out / "summary.json").read_text())
    assert p.returncode == 0 and summary["ok"], why
    dec = parser()
    for i in range(4):
        to_agent = from_agent = flock_from_agent = 0
        for _, frame in read_records(out / "links" / f"vehicle{i:03d}-companion.tlog"):
            compid = frame[6]
            if compid == AUTOPILOT_COMPID:
                to_agent += 1
                assert frame_msg_id(frame) not in DIALECT_IDS, dec.decode(bytearray(frame)).get_type()
            else:
                from_agent += 1
                flock_from_agent += frame_msg_id(frame) in DIALECT_IDS
        assert to_agent > 300 and from_agent > 0 and flock_from_agent > 0  # the agent still reports its beliefs
        records = [json.loads(line) for line in (out / "agents" / f"agent{i:03d}.jsonl").read_text().splitlines()]
        last = records[-1]
        assert not [k for k in last["received"] if k.startswith("FLOCK_")]
        assert set(last["received"]) >= ALLOWED
        assert last["activations"] > (20 if i == 2 else 50) and last["snapshots_completed"] == 0, last
        assert last["telemetry"]["looks"] == last["activations"] + last["step_errors"]
    # the crash at 20 s was seen: the others' neighbour tables hold vehicle 3 (sysid) silent at the end
    looks = [json.loads(line) for line in (out / "agents" / "agent000.jsonl").read_text().splitlines()
             if '"look"' in line]
    assert looks[-1]["silent"] == 1 and looks[0]["silent"] == 0


def test_no_frame_of_our_dialect_is_an_allowed_stock_message():
    from flock_mav.protocol import codec

    assert not {codec.spec(n).msg_id for n in ALLOWED} & DIALECT_IDS
    assert codec.spec("FLOCK_LOOK").msg_id in DIALECT_IDS


@pytest.mark.slow
def test_ft_telemetry_with_the_schedulers_look_keeps_the_k_bound_and_detects_within_it(tmp_path):
    """missions/ft-telemetry.toml flies free-running agents; the same mission with the simulator's
    k-bounded async schedule sending FLOCK_LOOK (100 s, the follower's crash only)."""
    text = (MISSIONS / "ft-telemetry.toml").read_text()
    leader_crash = '[[faults]]\nkind = "crash"\nvehicle = "leader"\nat_s = 90\n'
    changes = {'kind = "free"\n': 'kind = "async"\nk = 2\n', 'look = "own-clock"\n': 'look = "scheduler"\n',
               "look_wait_s = 0.55\n": "", "rate_hz = 2.0\n": "rate_hz = 5.0\n",
               "jitter = 0.1\n": "", "duration_s = 210\n": "duration_s = 100\n", leader_crash: ""}
    for old, new in changes.items():
        assert old in text
        text = text.replace(old, new)
    text = text[: text.index("[criteria]")] + "[criteria]\nno_collisions = true\ndetection_within_bound = true\n" \
        "no_false_suspicions = true\n"
    mission = tmp_path / "ft-telemetry-scheduler.toml"
    mission.write_text(text)
    out = tmp_path / "run"
    p = subprocess.run([sys.executable, "-m", "flock_mav", "run", str(mission), "--out", str(out)],
                       capture_output=True, text=True, timeout=300, check=False)
    summary = json.loads((out / "summary.json").read_text())
    why = f"{p.stdout[-3000:]}\n{p.stderr[-2000:]}"
    assert p.returncode == 0 and summary["ok"], why
    fig = summary["figures"]
    assert fig["activations"] > 500 and fig["realized_k_simulator"] == 2 and fig["stragglers"] == 0, why
    assert fig["false_suspicions"] == 0, why
