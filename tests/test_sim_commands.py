"""Every COMMAND_LONG and COMMAND_INT gets exactly one COMMAND_ACK, whatever its parameters (pymavlink, real UDP)."""

from __future__ import annotations

import math
import time

import pytest
from pymavlink import mavutil

from flock_mav.protocol.dialect import mavlink as M
from sim_vehicle.autopilot import _COMMANDS
from sim_vehicle.testing import SimProcess

INF, NAN = math.inf, math.nan
HOSTILE_PARAMS = {
    "nan": (NAN,) * 7,
    "inf": (INF,) * 7,
    "-inf": (-INF,) * 7,
    "huge": (1e30,) * 7,
    "-huge": (-1e30,) * 7,
    "float32-max": (3.4e38,) * 7,
    "negative": (-5.0,) * 7,
    "mixed": (1.0, INF, NAN, -1e30, 1e30, -INF, NAN),
    "interval-huge": (float(M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT), 1e30, 0, 0, 0, 0, 0),
    "interval-inf": (float(M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT), INF, 0, 0, 0, 0, 0),
    "interval-nan": (float(M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT), NAN, 0, 0, 0, 0, 0),
    "interval-negative": (float(M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT), -7.0, 0, 0, 0, 0, 0),
    "huge-message-id": (1e30, 1e6, 0, 0, 0, 0, 0),
}
INT_XY = [(0, 0), (2**31 - 1, 2**31 - 1), (-(2**31), -(2**31))]
UNKNOWN_COMMAND = 31999
COMMANDS = sorted(_COMMANDS) + [UNKNOWN_COMMAND]
PROBE = M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES
OTHER_PROBE = M.MAV_CMD_GET_HOME_POSITION


@pytest.fixture(scope="module")
def gcs():
    with SimProcess(["--count", "1", "--speedup", "4"]) as sim:
        c = mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{sim.ground_port(0)}", source_system=255, source_component=190
        )
        c.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        assert c.wait_heartbeat(timeout=5) is not None
        yield sim, c
        c.close()
        assert sim.alive(), sim.stderr()
        assert "not handled" not in sim.stderr(), sim.stderr()
    assert sim.returncode == 0


def _acks_until_probe(c, command: int, timeout_s: float = 10.0) -> list:
    """COMMAND_ACKs of `command` that arrive before the probe command's ACK (sent after it)."""
    probe = OTHER_PROBE if command == PROBE else PROBE
    c.mav.command_long_send(1, 1, probe, 0, 0, 0, 0, 0, 0, 0, 0)
    acks = []
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        m = c.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.2)
        if m is None:
            continue
        if m.command == probe:
            return acks
        if m.command == command:
            acks.append(m)
    raise AssertionError(f"no COMMAND_ACK of the probe within {timeout_s} s: the vehicle stopped answering")


@pytest.mark.parametrize("params", HOSTILE_PARAMS.values(), ids=HOSTILE_PARAMS.keys())
@pytest.mark.parametrize("command", COMMANDS)
def test_command_long_with_hostile_params_gets_one_ack(gcs, command, params):
    sim, c = gcs
    c.mav.command_long_send(1, 1, command, 0, *params)
    acks = _acks_until_probe(c, command)
    assert len(acks) == 1, f"{len(acks)} COMMAND_ACKs for command {command} with {params}"
    assert sim.alive()


@pytest.mark.parametrize("params", HOSTILE_PARAMS.values(), ids=HOSTILE_PARAMS.keys())
@pytest.mark.parametrize("command", COMMANDS)
def test_command_int_with_hostile_params_gets_one_ack(gcs, command, params):
    sim, c = gcs
    p1, p2, p3, p4, _, _, z = params
    for xy in INT_XY:
        for frame in (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 255):
            c.mav.command_int_send(1, 1, frame, command, 0, 0, p1, p2, p3, p4, *xy, z)
            acks = _acks_until_probe(c, command)
            assert len(acks) == 1, f"{len(acks)} COMMAND_ACKs for {command} (frame {frame}) with {params}, {xy}"
    assert sim.alive()


def test_a_huge_message_interval_is_clamped_not_refused(gcs):
    sim, c = gcs
    gpi = M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
    c.mav.command_long_send(1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, gpi, 1e30, 0, 0, 0, 0, 0)
    (ack,) = _acks_until_probe(c, M.MAV_CMD_SET_MESSAGE_INTERVAL)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    c.mav.command_long_send(1, 1, M.MAV_CMD_GET_MESSAGE_INTERVAL, 0, gpi, 0, 0, 0, 0, 0, 0)
    m = c.recv_match(type="MESSAGE_INTERVAL", blocking=True, timeout=5)
    assert m is not None and m.message_id == gpi and m.interval_us == 60_000_000
    c.mav.command_long_send(1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, gpi, -7, 0, 0, 0, 0, 0)
    (ack,) = _acks_until_probe(c, M.MAV_CMD_SET_MESSAGE_INTERVAL)
    assert ack.result == M.MAV_RESULT_DENIED
    c.mav.command_long_send(1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, gpi, 0, 0, 0, 0, 0, 0)  # back to default
    (ack,) = _acks_until_probe(c, M.MAV_CMD_SET_MESSAGE_INTERVAL)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    assert sim.control("status")["ok"]


def test_a_command_handler_that_raises_still_answers_once(monkeypatch):
    from sim_vehicle import autopilot
    from sim_vehicle.config import SimConfig
    from sim_vehicle.testing import CoreHarness

    def broken(self, i, c, link, out):
        raise ZeroDivisionError("a bug")

    monkeypatch.setitem(autopilot._COMMANDS, M.MAV_CMD_DO_CHANGE_SPEED, broken)
    h = CoreHarness(SimConfig(count=1))
    msg = h.gcs.command_long_encode(1, 1, M.MAV_CMD_DO_CHANGE_SPEED, 0, 0, 5, 0, 0, 0, 0, 0)
    with pytest.raises(ZeroDivisionError):  # for the shell to log
        h.send(0, msg)
    acks = h.ports[0][0].of_type("COMMAND_ACK")
    assert [(a.command, a.result) for a in acks] == [(M.MAV_CMD_DO_CHANGE_SPEED, M.MAV_RESULT_FAILED)]
