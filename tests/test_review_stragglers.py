"""Review counts a straggler (an activation not answered in time) only while its vehicle flew in GUIDED.

Snapshots the simulator sends a vehicle that has left GUIDED (landing, its agent stopped) are no
straggler of the algorithm: a run's summary never counted them, review did (issue 15).
"""

from __future__ import annotations

import re
import threading
import time

from flock_mav.protocol.dialect import mavlink, mavutil_connection
from flock_mav.protocol.modes import CopterMode
from flock_mav.review.load import load_runs
from sim_vehicle.testing import SimProcess

WORLD = """
[vehicles]
count = 2
start = "hover"
[schedule]
model = "ssync"
k = 1
rate_hz = 5
answer_timeout_s = 0.2
"""


def _mute_agents(ports: list[int], stop: threading.Event) -> None:
    """ACTIVE agents that never answer a snapshot: every activation becomes a straggler."""
    conns = [mavutil_connection(f"udpout:127.0.0.1:{p}", source_system=i + 1, source_component=191)
             for i, p in enumerate(ports)]
    while not stop.is_set():
        for c in conns:
            c.mav.heartbeat_send(mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                                 mavlink.MAV_STATE_ACTIVE)
        stop.wait(0.2)
    for c in conns:
        c.close()


def test_stragglers_after_a_vehicle_left_guided_are_not_counted(tmp_path):
    (tmp_path / "world.toml").write_text(WORLD)
    args = ["--world", str(tmp_path / "world.toml"), "--speedup", "5", "--tlog", str(tmp_path / "world.tlog")]
    stop = threading.Event()
    with SimProcess(args, tmp_path / "sim") as sim:
        agents = threading.Thread(target=_mute_agents, args=([sim.companion_port(i) for i in range(2)], stop))
        agents.start()
        c = mavutil_connection(f"udpout:127.0.0.1:{sim.ground_port(0)}", source_system=255)
        try:
            c.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            assert c.recv_match(type="HEARTBEAT", blocking=True, timeout=5) is not None
            deadline = time.monotonic() + 10
            while sim.control("status")["stragglers"] < 4 and time.monotonic() < deadline:
                time.sleep(0.05)
            c.mav.command_long_send(1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, 1, CopterMode.LAND, 0, 0, 0, 0, 0)
            deadline = time.monotonic() + 5
            while sim.control("status")["vehicles"][0]["mode"] != "LAND" and time.monotonic() < deadline:
                time.sleep(0.05)
            landing_at = sim.control("status")["stragglers"]
            deadline = time.monotonic() + 10
            while sim.control("status")["stragglers"] < landing_at + 6 and time.monotonic() < deadline:
                time.sleep(0.05)
            total = sim.control("status")["stragglers"]
        finally:
            c.close()
            stop.set()
            agents.join(5)
    record = load_runs([tmp_path / "world.tlog"])[0]
    remark = next(r for r in record.remarks if "stragglers" in r)
    found = re.match(r"(\d+) activations were not answered in time \(stragglers\); (\d+) more after their vehicle "
                     r"left GUIDED", remark)
    assert found, remark
    counted, stopped = int(found.group(1)), int(found.group(2))
    assert stopped >= 2 and counted >= 4, remark  # vehicle 0 landed; vehicle 1 hovered on
    assert abs((counted + stopped) - total) <= 2, (remark, total)  # the tlog ends a frame or two after the count
