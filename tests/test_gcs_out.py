"""One ground-station port for the whole swarm: `sim-vehicle --out udp:HOST:PORT` (sim_vehicle/gcs_out.py).

A pymavlink station and MAVProxy, each listening on one port, see every vehicle's system id and get
an answer from each vehicle they command; the routing by target_system is unit-tested on real frames.
"""

from __future__ import annotations

import socket
import subprocess
import sys
import time

import pytest
from mavproxy_driver import MAVPROXY, needs_mavproxy, say, stop, wait_text
from pymavlink import mavutil

from flock_mav.protocol import ports, routing
from flock_mav.protocol.dialect import mavlink
from sim_vehicle.gcs_out import parse_out, route
from sim_vehicle.testing import SimProcess

N = 3


def _frame(msg: mavlink.MAVLink_message, sysid: int = 255) -> bytes:
    return bytes(msg.pack(mavlink.MAVLink(None, sysid, 190)))


def test_route_by_target_system():
    arm2 = _frame(mavlink.MAVLink_command_long_message(2, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
    beat = _frame(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
    params_all = _frame(mavlink.MAVLink_param_request_list_message(0, 0))
    stranger = _frame(mavlink.MAVLink_command_long_message(9, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
    assert [routing.target_system(f) for f in (arm2, beat, params_all, stranger)] == [2, 0, 0, 9]
    by_sysid = {1: [0], 2: [1], 3: [2]}

    def vehicles_of(s: int) -> list[int]:
        return [0, 1, 2] if s == 0 else by_sysid.get(s, [])

    assert route(arm2 + beat + stranger, vehicles_of) == {1: arm2 + beat, 0: beat, 2: beat}
    assert route(params_all, vehicles_of) == {0: params_all, 1: params_all, 2: params_all}


def test_route_reads_a_target_trimmed_away_as_broadcast():
    """MAVLink 2 trims trailing zero bytes: PARAM_REQUEST_LIST(0, 0) is sent with a 1-byte payload."""
    f = _frame(mavlink.MAVLink_param_request_list_message(0, 0))
    assert f[1] == 1 and routing.target_system(f) == 0


def test_parse_out():
    assert parse_out("udp:127.0.0.1:14550") == ("127.0.0.1", 14550)
    assert parse_out("localhost:14550") == ("localhost", 14550)
    for bad in ("tcp:127.0.0.1:5760", "udp:127.0.0.1", "127.0.0.1:0", "14550"):
        with pytest.raises(ValueError):
            parse_out(bad)


def test_no_vehicle_serves_the_ground_station_port():
    assert ports.DEFAULT_BASE_PORT == 5760  # ArduPilot SITL's first instance
    every = [p(ports.DEFAULT_BASE_PORT, i) for i in range(254)
             for p in (ports.ground_port, ports.companion_port, ports.swarm_port)]
    assert ports.GCS_PORT not in every and ports.GCS_PORT + 1 not in every


def _listener() -> tuple[mavutil.mavudp, int]:
    conn = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=255, source_component=190,
                                      dialect="ardupilotmega")
    return conn, conn.port.getsockname()[1]


def test_one_port_sees_every_vehicle_and_commands_each(tmp_path):
    """Before --out streamed the fleet to one address, a station on one port saw only system 1."""
    conn, port = _listener()
    try:
        with SimProcess(["--count", str(N), "--speedup", "5", "--out", f"udp:127.0.0.1:{port}"], tmp_path) as sim:
            assert sim.info["outs"][0]["port"] == port
            seen: set[int] = set()
            deadline = time.monotonic() + 10
            while seen != {1, 2, 3} and time.monotonic() < deadline:
                m = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
                if m is not None and m.get_srcComponent() == 1:
                    seen.add(m.get_srcSystem())
            assert seen == {1, 2, 3}
            answered: dict[int, set[int]] = {}
            for target in (1, 2, 3):  # REQUEST_MESSAGE AUTOPILOT_VERSION, to one vehicle at a time
                conn.mav.command_long_send(target, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                                           mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
                deadline = time.monotonic() + 3
                while time.monotonic() < deadline:
                    m = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.3)
                    if m is not None and m.command == mavlink.MAV_CMD_REQUEST_MESSAGE:
                        answered.setdefault(target, set()).add(m.get_srcSystem())
                        assert m.result == mavlink.MAV_RESULT_ACCEPTED
                        break
            assert answered == {1: {1}, 2: {2}, 3: {3}}  # each vehicle answered only its own command
            conn.mav.command_long_send(2, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, 1, 4, 0, 0, 0, 0, 0)  # GUIDED
            deadline = time.monotonic() + 3
            while sim.control("status")["vehicles"][1]["mode"] != "GUIDED" and time.monotonic() < deadline:
                time.sleep(0.05)
            modes = [v["mode"] for v in sim.control("status")["vehicles"]]
            assert modes[1] == "GUIDED" and modes[0] != "GUIDED" and modes[2] != "GUIDED", modes
    finally:
        conn.close()


def test_a_stranger_cannot_use_the_out(tmp_path):
    """The out is pinned to its station's address: a command from another socket to the out's port is dropped."""
    conn, port = _listener()
    stranger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        with SimProcess(["--count", "1", "--speedup", "5", "--out", f"udp:127.0.0.1:{port}"], tmp_path) as sim:
            out_port = sim.info["outs"][0]["local_port"]
            assert conn.recv_match(type="HEARTBEAT", blocking=True, timeout=5) is not None  # learns the out's address
            guided = _frame(mavlink.MAVLink_command_long_message(1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, 1, 4,
                                                                 0, 0, 0, 0, 0))
            stranger.sendto(guided, ("127.0.0.1", out_port))
            time.sleep(0.5)
            status = sim.control("status")
            assert status["vehicles"][0]["mode"] == "STABILIZE"  # dropped
            assert status["outs"][0]["strangers"] == 1 and status["outs"][0]["sent"] > 0
            conn.write(guided)  # the same frame from the station's address
            deadline = time.monotonic() + 3
            while sim.control("status")["vehicles"][0]["mode"] != "GUIDED" and time.monotonic() < deadline:
                time.sleep(0.05)
            assert sim.control("status")["vehicles"][0]["mode"] == "GUIDED"
    finally:
        stranger.close()
        conn.close()


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@needs_mavproxy
def test_mavproxy_on_one_port_sees_and_commands_the_swarm(tmp_path):
    port = _free_udp_port()
    out = tmp_path / "mavproxy.out"
    with SimProcess(["--count", str(N), "--speedup", "5", "--out", f"udp:127.0.0.1:{port}"], tmp_path / "sim") as sim:
        p = subprocess.Popen(
            [sys.executable, str(MAVPROXY), "--master", f"udpin:127.0.0.1:{port}", "--nowait",
             "--source-system", "255", "--state-basedir", str(tmp_path), "--default-modules", "mode,cmdlong"],
            stdin=subprocess.PIPE, stdout=out.open("w"), stderr=subprocess.STDOUT, text=True, cwd=tmp_path,
            env={"HOME": str(tmp_path), "PATH": "/usr/bin:/bin", "MAVLINK20": "1", "PYTHONUNBUFFERED": "1"})
        try:

            for s in (1, 2, 3):
                assert wait_text(out, f"Detected vehicle {s}:1", 20), out.read_text()
            for s in (1, 2, 3):  # MAVProxy's `vehicle N` picks the system its commands go to
                say(p, out, f"vehicle {s}", f"Set vehicle {s}")
                say(p, out, "mode guided", "DO_SET_MODE: ACCEPTED")
                deadline = time.monotonic() + 5
                while sim.control("status")["vehicles"][s - 1]["mode"] != "GUIDED" and time.monotonic() < deadline:
                    time.sleep(0.05)
                modes = [v["mode"] for v in sim.control("status")["vehicles"]]
                assert modes == ["GUIDED"] * s + ["STABILIZE"] * (N - s), (modes, out.read_text())
            assert out.read_text().count("DO_SET_MODE: ACCEPTED") >= N
        finally:
            stop(p)
