"""`flock-mav run --gcs udp:HOST:PORT`: a station on one port watches the whole mission and is answered.

The run prints where to attach when it starts; the station's commands are answered by every vehicle
(DENIED: a run enforces SYSID_MYGCS, MAVSDK's 245, and the station here is 255).
"""

from __future__ import annotations

import time

from pymavlink import mavutil

from flock_mav.protocol.dialect import mavlink
from tests.mission_proc import RunProc, write_mission


def test_a_station_on_one_port_sees_every_vehicle_of_a_run(tmp_path):
    conn = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=255, source_component=190,
                                      dialect="ardupilotmega")
    port = conn.port.getsockname()[1]
    run = RunProc(write_mission(tmp_path, duration=4), tmp_path / "run", "--gcs", f"udp:127.0.0.1:{port}")
    try:
        line = run.wait_line(f"every vehicle streamed to udp 127.0.0.1:{port}", 60)
        assert "commands are taken only from sysid 245" in line
        assert "sysids 1-3" in run.output()
        seen: set[int] = set()
        deadline = time.monotonic() + 20
        while seen != {1, 2, 3} and time.monotonic() < deadline:
            m = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
            if m is not None and m.get_srcComponent() == 1:
                seen.add(m.get_srcSystem())
        assert seen == {1, 2, 3}, run.output()
        answers: dict[int, int] = {}
        for target in (1, 2, 3):
            conn.mav.command_long_send(target, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                                       mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
            deadline = time.monotonic() + 3
            while target not in answers and time.monotonic() < deadline:
                m = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.3)
                if m is not None and m.command == mavlink.MAV_CMD_REQUEST_MESSAGE and m.target_system == 255:
                    answers[m.get_srcSystem()] = m.result
        assert answers == {s: mavlink.MAV_RESULT_DENIED for s in (1, 2, 3)}
        assert run.wait(90) in (0, 1), run.output()
        assert "mission over" in run.output()
    finally:
        run.cleanup()
        conn.close()
    assert not run.leftovers()
