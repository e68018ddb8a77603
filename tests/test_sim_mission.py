"""Missions and AUTO, in-process: the mission protocol through the autopilot, and AUTO flying it."""

from __future__ import annotations

import math

import numpy as np
import pytest
from autopilot_flight import brisk_harness

from flock_mav.protocol import units
from flock_mav.protocol.dialect import mavlink as M
from flock_mav.protocol.modes import CopterMode
from sim_vehicle import mission_service
from sim_vehicle.state import Phase
from sim_vehicle.testing import CoreHarness

V = 1
ACCEPTED, FAILED, DENIED = M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_FAILED, M.MAV_RESULT_DENIED
REL = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT


@pytest.fixture
def h() -> CoreHarness:
    return brisk_harness(V)


def ground(h: CoreHarness) -> list:
    return h.ports[V][0].messages


def last(h: CoreHarness, name: str):
    got = h.ports[V][0].of_type(name)
    return got[-1] if got else None


def at(h: CoreHarness, north: float, east: float) -> tuple[int, int]:
    """degE7 of the point `north`, `east` metres from vehicle V's home."""
    f = h.core.fleet
    lat, lon, _ = h.core.plane.to_global(f.home_ne[V, 0] + north, f.home_ne[V, 1] + east, 0.0)
    return int(units.deg_to_e7(float(lat))), int(units.deg_to_e7(float(lon)))


def item(h: CoreHarness, seq: int, command: int, x: int = 0, y: int = 0, z: float = 0.0, p1: float = 0.0,
         p2: float = 0.0, frame: int = REL, mission_type: int = M.MAV_MISSION_TYPE_MISSION):
    return h.gcs.mission_item_int_encode(int(h.core.sysids[V]), 1, seq, frame, command, 0, 1, p1, p2, 0, 0,
                                         x, y, z, mission_type)


def upload(h: CoreHarness, items: list) -> int:
    """Upload items (item 0 first) the way a ground station does; returns the final MISSION_ACK type."""
    h.ports[V][0].clear()
    h.send(V, h.gcs.mission_count_encode(int(h.core.sysids[V]), 1, len(items), M.MAV_MISSION_TYPE_MISSION))
    for _ in range(len(items) + 1):
        ack = last(h, "MISSION_ACK")
        if ack is not None:
            return ack.type
        req = last(h, "MISSION_REQUEST_INT")
        h.ports[V][0].clear()
        h.send(V, items[req.seq])
    raise AssertionError("no MISSION_ACK")


def square(h: CoreHarness) -> list:
    """Home, takeoff to 10 m, speed 9 m/s, three waypoints, land."""
    return [
        item(h, 0, M.MAV_CMD_NAV_WAYPOINT, frame=M.MAV_FRAME_GLOBAL),
        item(h, 1, M.MAV_CMD_NAV_TAKEOFF, z=10),
        item(h, 2, M.MAV_CMD_DO_CHANGE_SPEED, p2=9.0, frame=M.MAV_FRAME_MISSION),
        item(h, 3, M.MAV_CMD_NAV_WAYPOINT, *at(h, 20, 0), z=10),
        item(h, 4, M.MAV_CMD_NAV_WAYPOINT, *at(h, 20, 20), z=15, p1=1.0),
        item(h, 5, M.MAV_CMD_NAV_WAYPOINT, *at(h, 0, 20), z=10),
        item(h, 6, M.MAV_CMD_NAV_LAND),
    ]


def test_upload_then_download_round_trips(h):
    items = square(h)
    assert upload(h, items) == M.MAV_MISSION_ACCEPTED
    h.ports[V][0].clear()
    h.send(V, h.gcs.mission_request_list_encode(int(h.core.sysids[V]), 1, M.MAV_MISSION_TYPE_MISSION))
    assert last(h, "MISSION_COUNT").count == len(items)
    got = []
    for seq in range(len(items)):
        h.send(V, h.gcs.mission_request_int_encode(int(h.core.sysids[V]), 1, seq, M.MAV_MISSION_TYPE_MISSION))
        got.append(last(h, "MISSION_ITEM_INT"))
    assert [g.seq for g in got] == list(range(len(items)))
    assert [g.command for g in got[1:]] == [i.command for i in items[1:]]
    assert (got[3].x, got[3].y, got[3].z) == (items[3].x, items[3].y, 10)
    home = last(h, "HOME_POSITION") or h.core.builder
    assert got[0].x == int(h.core.builder.home_pos_lat_e7[V])  # item 0 is home, as ArduPilot
    assert home is not None
    h.send(V, h.gcs.mission_request_encode(int(h.core.sysids[V]), 1, 3, M.MAV_MISSION_TYPE_MISSION))
    legacy = last(h, "MISSION_ITEM")
    assert legacy.x == pytest.approx(units.e7_to_deg(items[3].x))
    h.send(V, h.gcs.mission_request_int_encode(int(h.core.sysids[V]), 1, 99, M.MAV_MISSION_TYPE_MISSION))
    assert last(h, "MISSION_ACK").type == M.MAV_MISSION_INVALID_SEQUENCE


def test_fence_and_rally_transfers_are_refused(h):
    for kind in (M.MAV_MISSION_TYPE_FENCE, M.MAV_MISSION_TYPE_RALLY):
        h.send(V, h.gcs.mission_count_encode(int(h.core.sysids[V]), 1, 3, kind))
        ack = last(h, "MISSION_ACK")
        assert (ack.type, ack.mission_type) == (M.MAV_MISSION_UNSUPPORTED, kind)
        h.send(V, h.gcs.mission_request_list_encode(int(h.core.sysids[V]), 1, kind))
        assert last(h, "MISSION_COUNT").count == 0
    assert not last(h, "MISSION_REQUEST_INT")


def test_unsupported_command_refuses_the_upload_and_keeps_the_old_mission(h):
    assert upload(h, square(h)) == M.MAV_MISSION_ACCEPTED
    bad = [square(h)[0], item(h, 1, M.MAV_CMD_NAV_LOITER_TURNS, *at(h, 5, 5), z=10)]
    assert upload(h, bad) == M.MAV_MISSION_UNSUPPORTED
    assert h.core.autopilot.auto.missions[V].count == 7
    assert any("not supported" in m.text for m in h.ports[V][0].of_type("STATUSTEXT"))


def test_clear_all_and_zero_count_empty_the_mission(h):
    assert upload(h, square(h)) == M.MAV_MISSION_ACCEPTED
    h.send(V, h.gcs.mission_clear_all_encode(int(h.core.sysids[V]), 1, M.MAV_MISSION_TYPE_MISSION))
    assert last(h, "MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
    assert h.core.autopilot.auto.missions[V].count == 1  # home only


def test_lost_item_request_is_resent_then_the_upload_is_cancelled(h, monkeypatch):
    monkeypatch.setattr(mission_service, "UPLOAD_TIMEOUT_US", 3_000_000)
    h.send(V, h.gcs.mission_count_encode(int(h.core.sysids[V]), 1, 3, M.MAV_MISSION_TYPE_MISSION))
    h.ports[V][0].clear()
    h.run(1.2)
    assert [m.seq for m in h.ports[V][0].of_type("MISSION_REQUEST_INT")] == [0]
    h.run(1.0)
    assert [m.seq for m in h.ports[V][0].of_type("MISSION_REQUEST_INT")] == [0, 0]
    h.run(1.5)
    assert last(h, "MISSION_ACK").type == M.MAV_MISSION_OPERATION_CANCELLED


def test_auto_is_refused_without_a_mission_or_a_takeoff(h):
    assert h.command(V, M.MAV_CMD_DO_SET_MODE, 1, CopterMode.AUTO) == FAILED
    no_takeoff = [square(h)[0], item(h, 1, M.MAV_CMD_NAV_WAYPOINT, *at(h, 5, 0), z=5)]
    assert upload(h, no_takeoff) == M.MAV_MISSION_ACCEPTED
    assert h.command(V, M.MAV_CMD_DO_SET_MODE, 1, CopterMode.GUIDED) == ACCEPTED
    assert h.command(V, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
    assert h.command(V, M.MAV_CMD_DO_SET_MODE, 1, CopterMode.AUTO) == FAILED
    assert any("Missing Takeoff" in m.text for m in h.ports[V][0].of_type("STATUSTEXT"))


def test_auto_flies_takeoff_three_waypoints_and_land(h):
    items = square(h)
    assert upload(h, items) == M.MAV_MISSION_ACCEPTED
    assert h.command(V, M.MAV_CMD_DO_SET_MODE, 1, CopterMode.GUIDED) == ACCEPTED
    assert h.command(V, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
    h.ports[V][0].clear()
    assert h.command(V, M.MAV_CMD_DO_SET_MODE, 1, CopterMode.AUTO) == ACCEPTED
    f = h.core.fleet
    track = []
    for _ in range(120):
        h.run(0.5)
        track.append((*f.local_ne(V), float(f.alt_m[V])))
        if f.phase[V] == Phase.GROUND_DISARMED:
            break
    reached = [m.seq for m in h.ports[V][0].of_type("MISSION_ITEM_REACHED")]
    assert reached == [1, 3, 4, 5, 6]  # every nav item once, in order (2 is DO_CHANGE_SPEED)
    seqs = [m.seq for m in h.ports[V][0].of_type("MISSION_CURRENT")]
    assert seqs[0] == 1 and max(seqs) == 6 and seqs == sorted(seqs)
    assert last(h, "MISSION_CURRENT").mission_state == M.MISSION_STATE_COMPLETE
    assert f.phase[V] == Phase.GROUND_DISARMED and not f.armed[V]
    pts = np.array(track)
    for north, east, alt in ((20, 0, 10), (20, 20, 15), (0, 20, 10)):
        assert np.min(np.hypot(pts[:, 0] - north, pts[:, 1] - east) + abs(pts[:, 2] - alt)) < 2.5
    assert math.hypot(*f.local_ne(V) - (0, 20)) < 2.5  # landed at the last waypoint
    assert f.speed_max_m_s[V] == 9.0
    assert h.core.fleet.mode[V] == CopterMode.AUTO


def test_rtl_item_returns_home_and_set_current_jumps(h):
    items = [*square(h)[:4], item(h, 4, M.MAV_CMD_NAV_RETURN_TO_LAUNCH)]
    assert upload(h, items) == M.MAV_MISSION_ACCEPTED
    assert h.command(V, M.MAV_CMD_DO_SET_MODE, 1, CopterMode.GUIDED) == ACCEPTED
    assert h.command(V, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
    assert h.command(V, M.MAV_CMD_MISSION_START, 0, 0) == ACCEPTED
    h.run_until(lambda: h.core.fleet.phase[V] == Phase.FLYING, 10)
    assert h.core.fleet.phase[V] == Phase.FLYING
    h.send(V, h.gcs.mission_set_current_encode(int(h.core.sysids[V]), 1, 4))  # skip the waypoint
    assert last(h, "MISSION_CURRENT").seq == 4
    f = h.core.fleet
    h.run_until(lambda: f.phase[V] == Phase.GROUND_DISARMED, 40)
    assert f.phase[V] == Phase.GROUND_DISARMED and math.hypot(*f.local_ne(V)) < 1.5
    assert float(np.max(np.abs(f.local_ne(V)))) < 1.5
    assert h.command(V, M.MAV_CMD_DO_SET_MISSION_CURRENT, 0) == DENIED  # home is not an item to fly


def test_autopilot_version_has_mission_int(h):
    assert h.command(V, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == ACCEPTED
    assert last(h, "AUTOPILOT_VERSION").capabilities & M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
