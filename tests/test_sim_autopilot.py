"""The ArduCopter personality, driven in-process through the core with recording ports."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flock_mav.protocol import units
from flock_mav.protocol.dialect import mavlink as M
from flock_mav.protocol.modes import CopterMode
from sim_vehicle import lifecycle
from sim_vehicle.config import SimConfig
from sim_vehicle.lifecycle import Event
from sim_vehicle.params import TABLE
from sim_vehicle.state import Phase
from sim_vehicle.testing import CoreHarness

ACCEPTED, FAILED, DENIED, UNSUPPORTED = (
    M.MAV_RESULT_ACCEPTED,
    M.MAV_RESULT_FAILED,
    M.MAV_RESULT_DENIED,
    M.MAV_RESULT_UNSUPPORTED,
)
V = 1  # the vehicle under test (sysid 2)


@pytest.fixture
def h() -> CoreHarness:
    return CoreHarness(SimConfig(count=3))


def flying(h: CoreHarness, alt: float = 10.0) -> None:
    assert h.command(V, M.MAV_CMD_DO_SET_MODE, 1, CopterMode.GUIDED) == ACCEPTED
    assert h.command(V, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
    assert h.command(V, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, alt) == ACCEPTED
    h.run(8.0)
    assert h.core.fleet.phase[V] == Phase.FLYING


def local(h: CoreHarness) -> np.ndarray:
    f = h.core.fleet
    return np.array([*f.local_ne(V), -f.alt_m[V]])


def texts(h: CoreHarness) -> list[str]:
    return [m.text for m in h.ports[V][0].of_type("STATUSTEXT")]


def target_local(
    h: CoreHarness,
    x,
    y,
    z,
    frame=M.MAV_FRAME_LOCAL_NED,
    mask=0x0DF8,
    yaw=0.0,
    vel=(0, 0, 0),
    acc=(0, 0, 0),
    target=None,
):
    sysid = int(h.core.sysids[V]) if target is None else target
    return h.gcs.set_position_target_local_ned_encode(0, sysid, 1, frame, mask, x, y, z, *vel, *acc, yaw, 0)


def test_transition_table_has_no_dead_ends():
    reachable = {Phase.GROUND_DISARMED}
    frontier = [Phase.GROUND_DISARMED]
    while frontier:
        p = frontier.pop()
        for (src, _), dst in lifecycle.TRANSITIONS.items():
            if src == p and dst not in reachable:
                reachable.add(dst)
                frontier.append(dst)
    assert reachable == set(Phase)
    for p in set(Phase) - {Phase.CRASHED, Phase.GROUND_DISARMED}:
        assert any(src == p for src, _ in lifecycle.TRANSITIONS), p
    assert lifecycle.next_phase(Phase.CRASHED, Event.ARM) is None


@pytest.mark.parametrize("mode", sorted(set(lifecycle.MODES) - {CopterMode.AUTO}))  # AUTO: test_sim_mission.py
def test_arming_is_allowed_exactly_in_armable_modes(h, mode):
    assert h.command(V, M.MAV_CMD_DO_SET_MODE, 1, mode) == ACCEPTED
    result = h.command(V, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    if lifecycle.MODES[mode].armable:
        assert result == ACCEPTED and h.core.fleet.armed[V]
    else:
        assert result == FAILED and not h.core.fleet.armed[V]
        assert any("not armable" in t for t in texts(h))


@pytest.mark.parametrize("mode", [CopterMode.ACRO, CopterMode.CIRCLE, 99])
def test_unsupported_modes_are_refused(h, mode):
    assert h.command(V, M.MAV_CMD_DO_SET_MODE, 1, mode) == FAILED
    assert h.core.fleet.mode[V] == CopterMode.STABILIZE


def test_do_set_mode_needs_the_custom_mode_flag(h):
    assert h.command(V, M.MAV_CMD_DO_SET_MODE, 0, CopterMode.GUIDED) == UNSUPPORTED


def test_set_mode_message_is_acknowledged_as_command_11(h):
    h.send(V, h.gcs.set_mode_encode(int(h.core.sysids[V]), M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, CopterMode.LOITER))
    ack = h.ports[V][0].of_type("COMMAND_ACK")[-1]
    assert (ack.command, ack.result) == (M.MAVLINK_MSG_ID_SET_MODE, ACCEPTED)
    assert h.core.fleet.mode[V] == CopterMode.LOITER


def test_takeoff_rules(h):
    assert h.command(V, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 10) == FAILED  # not GUIDED
    h.command(V, M.MAV_CMD_DO_SET_MODE, 1, CopterMode.GUIDED)
    assert h.command(V, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 10) == FAILED  # not armed
    h.command(V, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    for bad in (0.0, -5.0, float("nan"), 1e6):
        assert h.command(V, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, bad) == FAILED
    assert h.command(V, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 10) == ACCEPTED
    h.run(1.0)
    state = h.ports[V][0].of_type("EXTENDED_SYS_STATE")[-1]
    assert state.landed_state == M.MAV_LANDED_STATE_TAKEOFF
    h.run(7.0)
    assert h.core.fleet.alt_m[V] == pytest.approx(10.0, abs=0.1)
    assert h.ports[V][0].of_type("EXTENDED_SYS_STATE")[-1].landed_state == M.MAV_LANDED_STATE_IN_AIR
    assert h.command(V, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 10) == FAILED  # already flying
    others = [i for i in range(3) if i != V]
    assert all(h.core.fleet.alt_m[i] == 0 for i in others)


def test_climb_never_exceeds_wpnav_speed_up(h):
    h.command(V, M.MAV_CMD_DO_SET_MODE, 1, CopterMode.GUIDED)
    h.command(V, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    h.command(V, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 20)
    rates = []
    for _ in range(200):
        h.run(0.04)
        rates.append(h.core.fleet.climb_m_s[V])
    assert max(rates) <= 2.5 + 1e-9 and max(rates) > 2.4


def test_heartbeat_reports_mode_armed_and_state(h):
    flying(h)
    h.run(1.0)
    hb = h.ports[V][0].of_type("HEARTBEAT")[-1]
    assert (hb.type, hb.autopilot) == (M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_ARDUPILOTMEGA)
    assert hb.custom_mode == CopterMode.GUIDED
    assert hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED and hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert hb.system_status == M.MAV_STATE_ACTIVE and hb.get_srcComponent() == 1


def test_disarm_in_flight_is_refused_unless_forced(h):
    flying(h)
    assert h.command(V, M.MAV_CMD_COMPONENT_ARM_DISARM, 0) == FAILED
    assert h.core.fleet.armed[V]
    assert h.command(V, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196) == ACCEPTED
    assert not h.core.fleet.armed[V] and h.core.fleet.phase[V] == Phase.FALLING
    h.run(3.0)
    assert h.core.fleet.phase[V] == Phase.GROUND_DISARMED and h.core.fleet.alt_m[V] == 0


def test_land_descends_at_land_speed_and_disarms_on_touchdown(h):
    flying(h, alt=5.0)
    assert h.command(V, M.MAV_CMD_NAV_LAND) == ACCEPTED
    assert h.core.fleet.mode[V] == CopterMode.LAND
    h.run(2.0)
    assert h.core.fleet.climb_m_s[V] == pytest.approx(-0.5, abs=1e-6)
    h.run(10.0)
    assert h.core.fleet.alt_m[V] == 0 and not h.core.fleet.armed[V]
    assert h.ports[V][0].of_type("EXTENDED_SYS_STATE")[-1].landed_state == M.MAV_LANDED_STATE_ON_GROUND


def test_auto_disarm_after_disarm_delay_and_not_when_zero(h):
    h.command(V, M.MAV_CMD_DO_SET_MODE, 1, CopterMode.GUIDED)
    h.command(V, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    h.run(9.5)
    assert h.core.fleet.armed[V]
    h.run(1.0)
    assert not h.core.fleet.armed[V]
    h.send(V, h.gcs.param_set_encode(int(h.core.sysids[V]), 1, b"DISARM_DELAY", 0, M.MAV_PARAM_TYPE_INT8))
    h.command(V, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    h.run(20.0)
    assert h.core.fleet.armed[V]


def test_position_target_in_each_local_frame(h):
    flying(h)
    f = h.core.fleet
    h.send(V, target_local(h, 10, 5, -12))
    h.run(12.0)
    assert local(h) == pytest.approx([10, 5, -12], abs=0.05)
    h.send(V, target_local(h, 2, -3, 1, frame=M.MAV_FRAME_LOCAL_OFFSET_NED))
    h.run(8.0)
    assert local(h) == pytest.approx([12, 2, -11], abs=0.05)
    f.target_yaw_rad[V] = math.pi / 2  # face east
    h.run(3.0)
    assert f.yaw_rad[V] == pytest.approx(math.pi / 2, abs=1e-3)
    h.send(V, target_local(h, 4, 0, 0, frame=M.MAV_FRAME_BODY_OFFSET_NED))  # 4 m forward = east
    h.run(8.0)
    assert local(h) == pytest.approx([12, 6, -11], abs=0.05)
    h.send(V, target_local(h, 0, 2, 0, frame=M.MAV_FRAME_BODY_NED))  # 2 m right = south
    h.run(8.0)
    assert local(h) == pytest.approx([10, 6, -11], abs=0.05)


def test_global_position_targets_in_each_altitude_frame(h):
    flying(h)
    hb = h.core.builder
    lat0, lon0 = units.e7_to_deg(int(hb.home_lat_e7[V])), units.e7_to_deg(int(hb.home_lon_e7[V]))
    north, east, _ = h.core.plane.to_local(lat0, lon0)
    lat, lon, _ = h.core.plane.to_global(north + 8.0, east - 6.0)
    for frame, alt, want in (
        (M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 15.0, 15.0),
        (M.MAV_FRAME_GLOBAL_INT, 584.0 + 7.0, 7.0),
    ):
        msg = h.gcs.set_position_target_global_int_encode(
            0,
            int(h.core.sysids[V]),
            1,
            frame,
            0x0DF8,
            units.deg_to_e7(lat),
            units.deg_to_e7(lon),
            alt,
            0,
            0,
            0,
            0,
            0,
            0,
            0,
            0,
        )
        h.send(V, msg)
        h.run(12.0)
        assert local(h) == pytest.approx([8.0, -6.0, -want], abs=0.05)


def test_velocity_target_expires_after_guid_timeout_but_position_holds(h):
    flying(h)
    h.send(V, target_local(h, 0, 0, 0, mask=0x0DC7, vel=(2.0, 0.0, 0.0)))
    h.run(2.5)
    assert h.core.fleet.vel_ne[V, 0] == pytest.approx(2.0, abs=0.05)
    h.run(3.0)
    assert abs(h.core.fleet.vel_ne[V, 0]) < 0.2  # stopped after GUID_TIMEOUT = 3 s
    h.send(V, target_local(h, 20, 0, -10))
    h.run(30.0)
    assert local(h)[0] == pytest.approx(20.0, abs=0.05)


@pytest.mark.parametrize("mask", [0x0000, 0x0FFF, 0x0DF8 | 0x200, 0x0C00 | 0x007])
def test_unsupported_type_masks_stop_the_vehicle(h, mask):
    flying(h)
    h.send(V, target_local(h, 0, 0, 0, mask=0x0DC7, vel=(3.0, 0.0, 0.0)))
    h.run(2.0)
    h.send(V, target_local(h, 50, 50, -10, mask=mask))
    h.run(4.0)
    assert np.hypot(*h.core.fleet.vel_ne[V]) < 0.2
    assert any("not supported, stopping" in t for t in texts(h))


def test_unsupported_frame_stops_the_vehicle(h):
    flying(h)
    h.send(V, target_local(h, 0, 0, 0, mask=0x0DC7, vel=(3.0, 0.0, 0.0)))
    h.run(2.0)
    h.send(V, target_local(h, 50, 50, -10, frame=M.MAV_FRAME_GLOBAL))
    h.run(4.0)
    assert np.hypot(*h.core.fleet.vel_ne[V]) < 0.2


def test_setpoints_are_ignored_outside_guided_with_one_statustext_per_second(h):
    flying(h)
    h.command(V, M.MAV_CMD_DO_SET_MODE, 1, CopterMode.LOITER)
    h.run(2.0)
    before = local(h)
    for _ in range(20):
        h.send(V, target_local(h, 30, 30, -10))
    h.run(5.0)
    assert local(h) == pytest.approx(before, abs=0.05)
    assert sum("not in GUIDED" in t for t in texts(h)) == 1


@pytest.mark.parametrize(
    "values",
    [(float("nan"), 0, -10), (0, float("inf"), -10), (2e5, 0, -10), (5000, 0, -10), (0, 0, -500)],
)
def test_absurd_or_fenced_targets_are_ignored(h, values):
    flying(h)
    before = local(h)
    h.send(V, target_local(h, *values))
    h.run(3.0)
    assert local(h) == pytest.approx(before, abs=0.05)
    assert texts(h)


def test_messages_for_another_system_are_ignored(h):
    flying(h)
    before = local(h)
    h.send(V, target_local(h, 10, 0, -10, target=7))
    h.send(V, h.gcs.command_long_encode(7, 1, M.MAV_CMD_NAV_LAND, 0, 0, 0, 0, 0, 0, 0, 0))
    h.run(3.0)
    assert local(h) == pytest.approx(before, abs=0.05)
    assert h.core.fleet.mode[V] == CopterMode.GUIDED
    assert not any(a.command == M.MAV_CMD_NAV_LAND for a in h.ports[V][0].of_type("COMMAND_ACK"))


def test_unknown_commands_are_unsupported(h):
    assert h.command(V, 31337) == UNSUPPORTED
    assert h.command(V, M.MAV_CMD_DO_REPOSITION) == UNSUPPORTED  # only as COMMAND_INT


def test_reposition_changes_mode_only_when_asked(h):
    flying(h)
    h.command(V, M.MAV_CMD_DO_SET_MODE, 1, CopterMode.LOITER)
    hb = h.core.builder
    lat, lon = int(hb.home_lat_e7[V]) + 900, int(hb.home_lon_e7[V])  # ~10 m north
    cmd = h.gcs.command_int_encode(
        int(h.core.sysids[V]),
        1,
        M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        M.MAV_CMD_DO_REPOSITION,
        0,
        0,
        -1,
        0,
        0,
        float("nan"),
        lat,
        lon,
        12.0,
    )
    h.send(V, cmd)
    assert h.ports[V][0].of_type("COMMAND_ACK")[-1].result == DENIED
    cmd.param2 = M.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE
    h.send(V, cmd)
    assert h.ports[V][0].of_type("COMMAND_ACK")[-1].result == ACCEPTED
    assert h.core.fleet.mode[V] == CopterMode.GUIDED
    h.run(12.0)
    assert local(h)[0] == pytest.approx(10.0, abs=0.2) and local(h)[2] == pytest.approx(-12.0, abs=0.05)


def test_brake_stops_and_loiter_holds(h):
    flying(h)
    h.send(V, target_local(h, 0, 0, 0, mask=0x0DC7, vel=(4.0, 0.0, 0.0)))
    h.run(2.0)
    h.command(V, M.MAV_CMD_DO_SET_MODE, 1, CopterMode.BRAKE)
    h.run(3.0)
    stop = local(h)
    assert np.hypot(*h.core.fleet.vel_ne[V]) < 0.05
    h.command(V, M.MAV_CMD_DO_SET_MODE, 1, CopterMode.LOITER)
    h.run(10.0)
    assert local(h) == pytest.approx(stop, abs=0.1)


def test_rtl_climbs_returns_lands_and_disarms(h):
    flying(h, alt=5.0)
    h.send(V, target_local(h, 20, 0, -5))
    h.run(10.0)
    assert h.command(V, M.MAV_CMD_NAV_RETURN_TO_LAUNCH) == ACCEPTED
    peak = 0.0
    for _ in range(80):
        h.run(0.5)
        peak = max(peak, float(h.core.fleet.alt_m[V]))
    assert peak == pytest.approx(15.0, abs=0.3)  # RTL_ALT 1500 cm
    assert np.hypot(*h.core.fleet.local_ne(V)) < 1.0
    assert h.core.fleet.alt_m[V] == 0 and not h.core.fleet.armed[V]


def test_parameter_protocol(h):
    sysid = int(h.core.sysids[V])
    h.send(V, h.gcs.param_request_list_encode(sysid, 1))
    values = h.ports[V][0].of_type("PARAM_VALUE")
    assert [m.param_id for m in values] == [p.name for p in TABLE]
    assert {m.param_count for m in values} == {len(TABLE)} and [m.param_index for m in values] == list(
        range(len(TABLE))
    )
    by_name = {m.param_id: m for m in values}
    assert by_name["SYSID_THISMAV"].param_value == float(sysid)  # C-cast: the integer's value
    h.ports[V][0].clear()
    h.send(V, h.gcs.param_set_encode(sysid, 1, b"WPNAV_SPEED", 300.0, M.MAV_PARAM_TYPE_REAL32))
    h.send(V, h.gcs.param_set_encode(sysid, 1, b"SYSID_THISMAV", 9.0, M.MAV_PARAM_TYPE_INT16))
    h.send(V, h.gcs.param_set_encode(sysid, 1, b"LAND_SPEED", 9999.0, M.MAV_PARAM_TYPE_INT16))
    h.send(V, h.gcs.param_set_encode(sysid, 1, b"RTL_ALT", float("nan"), M.MAV_PARAM_TYPE_INT32))
    echoes = [(m.param_id, m.param_value) for m in h.ports[V][0].of_type("PARAM_VALUE")]
    assert echoes == [
        ("WPNAV_SPEED", 300.0),
        ("SYSID_THISMAV", float(sysid)),
        ("LAND_SPEED", 200.0),
        ("RTL_ALT", 1500.0),
    ]
    assert any("read-only" in t for t in texts(h))
    h.ports[V][0].clear()
    h.send(V, h.gcs.param_request_read_encode(sysid, 1, b"WPNAV_SPEED", -1))
    h.send(V, h.gcs.param_request_read_encode(sysid, 1, b"", 2))
    assert [m.param_id for m in h.ports[V][0].of_type("PARAM_VALUE")] == ["WPNAV_SPEED", TABLE[2].name]
    flying(h)
    h.send(V, target_local(h, 60, 0, -10))
    h.run(15.0)
    assert np.hypot(*h.core.fleet.vel_ne[V]) <= 3.0 * 1.02  # the new WPNAV_SPEED is obeyed


def test_ftp_is_answered_with_a_nak(h):
    req = bytearray(251)
    req[0], req[1], req[3], req[4] = 7, 0, 4, 5  # seq 7, OpenFileRO, size 5
    req[12:17] = b"@PARA"
    h.send(V, h.gcs.file_transfer_protocol_encode(0, int(h.core.sysids[V]), 1, list(req)))
    nak = bytes(h.ports[V][0].of_type("FILE_TRANSFER_PROTOCOL")[-1].payload)
    assert nak[0] == 8 and nak[3] == 129 and nak[5] == 4 and nak[12] == 10  # seq+1, NAK, of OpenFileRO, FileNotFound


def test_requested_messages_and_message_intervals(h):
    assert h.command(V, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == ACCEPTED
    ver = h.ports[V][0].of_type("AUTOPILOT_VERSION")[-1]
    assert ver.capabilities & M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
    assert ver.capabilities & M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert h.command(V, M.MAV_CMD_REQUEST_MESSAGE, 12345) == UNSUPPORTED
    assert h.command(V, M.MAV_CMD_GET_HOME_POSITION) == ACCEPTED
    assert h.ports[V][0].of_type("HOME_POSITION")
    h.ports[V][0].clear()
    assert h.command(V, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 50_000) == ACCEPTED
    assert h.command(V, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_SYS_STATUS, -1) == ACCEPTED
    assert h.command(V, M.MAV_CMD_SET_MESSAGE_INTERVAL, 4242, 1000) == DENIED
    h.run(2.0)
    assert len(h.ports[V][0].of_type("ATTITUDE")) == pytest.approx(40, abs=2)
    assert not h.ports[V][0].of_type("SYS_STATUS")
    assert len(h.ports[V][1].of_type("ATTITUDE")) == pytest.approx(8, abs=1)  # the companion link is unchanged
    assert h.command(V, M.MAV_CMD_GET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE) == ACCEPTED
    assert h.ports[V][0].of_type("MESSAGE_INTERVAL")[-1].interval_us == 50_000
    h.ports[V][0].clear()
    h.send(V, h.gcs.request_data_stream_encode(int(h.core.sysids[V]), 1, M.MAV_DATA_STREAM_ALL, 10, 1))
    h.run(2.0)
    assert len(h.ports[V][0].of_type("VFR_HUD")) == pytest.approx(20, abs=2)
    assert len(h.ports[V][0].of_type("GLOBAL_POSITION_INT")) == pytest.approx(20, abs=2)


def test_default_telemetry_rates(h):
    h.run(10.0)
    got = {
        name: len(h.ports[V][0].of_type(name))
        for name in (
            "HEARTBEAT",
            "SYS_STATUS",
            "GLOBAL_POSITION_INT",
            "LOCAL_POSITION_NED",
            "EXTENDED_SYS_STATE",
            "HOME_POSITION",
            "GPS_GLOBAL_ORIGIN",
            "SYSTEM_TIME",
            "POSITION_TARGET_LOCAL_NED",
        )
    }
    assert got["HEARTBEAT"] == pytest.approx(10, abs=1) and got["GLOBAL_POSITION_INT"] == pytest.approx(40, abs=1)
    assert got["HOME_POSITION"] >= 2 and got["GPS_GLOBAL_ORIGIN"] >= 2
    assert got["POSITION_TARGET_LOCAL_NED"] == 0  # only in GUIDED
    st = h.ports[V][0].of_type("SYSTEM_TIME")[-1]
    assert st.time_unix_usec - 1_700_000_000_000_000 == st.time_boot_ms * 1000


def test_fence_list_is_empty_and_mission_uploads_start(h):
    h.send(V, h.gcs.mission_request_list_encode(int(h.core.sysids[V]), 1, M.MAV_MISSION_TYPE_FENCE))
    mc = h.ports[V][0].of_type("MISSION_COUNT")[-1]
    assert mc.count == 0 and mc.mission_type == M.MAV_MISSION_TYPE_FENCE
    h.send(V, h.gcs.mission_count_encode(int(h.core.sysids[V]), 1, 3, 0))
    assert h.ports[V][0].of_type("MISSION_REQUEST_INT")[-1].seq == 0  # the rest: test_sim_mission.py


@pytest.mark.parametrize(
    ("mask", "use"),
    [
        (0x0DF8, (True, False, False)),  # position (pymavlink's usual)
        (0x09F8, (True, False, False)),  # position + yaw (MAVSDK offboard)
        (0x0DC0, (True, True, False)),  # position + velocity
        (0x0DC7, (False, True, False)),  # velocity
        (0x0C3F, (False, False, True)),  # acceleration
        (0x0000, None),  # everything at once
        (0x0FFF, None),  # nothing
        (0x0DF9, None),  # half a position group counts as ignoring the group: then nothing is left
        (0x0DF8 | 0x0200, None),  # force bit
    ],
)
def test_type_mask_groups(mask, use):
    from sim_vehicle.setpoints import groups

    assert groups(mask) == use
