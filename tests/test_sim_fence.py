"""Geofence and home, in-process: DO_FENCE_ENABLE, SYS_STATUS's fence bits, breach actions, DO_SET_HOME."""

from __future__ import annotations

import math

import numpy as np
import pytest
from autopilot_flight import brisk_harness

from flock_mav.protocol import units
from flock_mav.protocol.dialect import mavlink as M
from flock_mav.protocol.modes import CopterMode
from sim_vehicle import fence
from sim_vehicle.state import Phase
from sim_vehicle.testing import CoreHarness

V = 1
ACCEPTED, DENIED = M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_DENIED
GEOFENCE = M.MAV_SYS_STATUS_GEOFENCE


@pytest.fixture
def h() -> CoreHarness:
    return brisk_harness(V)


def param_set(h: CoreHarness, name: str, value: float) -> None:
    h.send(V, h.gcs.param_set_encode(int(h.core.sysids[V]), 1, name.encode(), value, M.MAV_PARAM_TYPE_REAL32))


def last(h: CoreHarness, name: str):
    return h.ports[V][0].of_type(name)[-1]


def sys_status(h: CoreHarness):
    h.ports[V][0].clear()
    h.run(1.1)
    return last(h, "SYS_STATUS")


def fly_to(h: CoreHarness, north: float, alt: float) -> None:
    """Take off in GUIDED and go `north` metres at `alt` (the fence is off meanwhile)."""
    assert h.command(V, M.MAV_CMD_DO_FENCE_ENABLE, 0) == ACCEPTED
    assert h.command(V, M.MAV_CMD_DO_SET_MODE, 1, CopterMode.GUIDED) == ACCEPTED
    assert h.command(V, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
    assert h.command(V, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, alt) == ACCEPTED
    f = h.core.fleet
    h.run_until(lambda: f.phase[V] == Phase.FLYING, 10)
    h.send(V, h.gcs.set_position_target_local_ned_encode(0, int(h.core.sysids[V]), 1, M.MAV_FRAME_LOCAL_NED,
                                                         0x0DF8, north, 0, -alt, 0, 0, 0, 0, 0, 0, 0, 0))
    h.run_until(lambda: abs(f.local_ne(V)[0] - north) < 0.5 and abs(f.vel_ne[V, 0]) < 0.2, 20)
    assert abs(f.local_ne(V)[0] - north) < 1.0


def test_breach_bits_are_pure():
    off = np.array([[0.0, 0.0], [40.0, 0.0], [0.0, 0.0]])
    bits = fence.breaches(off, np.array([5.0, 5.0, 50.0]), np.full(3, 30.0), np.full(3, 20.0), np.ones(3, bool))
    assert bits.tolist() == [0, fence.CIRCLE, fence.ALT_MAX]
    off_bits = fence.breaches(off, np.full(3, 50.0), np.full(3, 30.0), np.full(3, 20.0), np.zeros(3, bool))
    assert off_bits.tolist() == [0] * 3
    assert fence.describe(fence.CIRCLE | fence.ALT_MAX) == "Fence Breached: Max Alt and Circle"


def test_fence_enable_command_sets_the_parameter_and_sys_status(h):
    s = sys_status(h)
    assert s.onboard_control_sensors_present & s.onboard_control_sensors_enabled & GEOFENCE
    assert s.onboard_control_sensors_health & GEOFENCE
    assert h.command(V, M.MAV_CMD_DO_FENCE_ENABLE, 0) == ACCEPTED
    s = sys_status(h)
    assert s.onboard_control_sensors_present & GEOFENCE and not s.onboard_control_sensors_enabled & GEOFENCE
    assert h.core.params.get(V, "FENCE_ENABLE") == 0
    assert h.command(V, M.MAV_CMD_DO_FENCE_ENABLE, 2) == DENIED  # floor-only: there is no floor fence
    assert h.command(V, M.MAV_CMD_DO_FENCE_ENABLE, 1) == ACCEPTED
    assert sys_status(h).onboard_control_sensors_enabled & GEOFENCE


def test_circle_breach_reports_and_returns_home(h):
    param_set(h, "FENCE_RADIUS", 30)
    fly_to(h, 40.0, 10.0)
    assert h.core.fleet.mode[V] == CopterMode.GUIDED  # no fence, no breach
    h.ports[V][0].clear()
    assert h.command(V, M.MAV_CMD_DO_FENCE_ENABLE, 1) == ACCEPTED
    h.run(1.1)
    assert "Fence Breached: Circle" in [m.text for m in h.ports[V][0].of_type("STATUSTEXT")]
    s = last(h, "SYS_STATUS")
    assert s.onboard_control_sensors_enabled & GEOFENCE and not s.onboard_control_sensors_health & GEOFENCE
    assert h.core.fleet.mode[V] == CopterMode.RTL
    f = h.core.fleet
    h.run_until(lambda: f.phase[V] == Phase.GROUND_DISARMED, 45)
    assert f.phase[V] == Phase.GROUND_DISARMED and math.hypot(*f.local_ne(V)) < 1.5
    assert sys_status(h).onboard_control_sensors_health & GEOFENCE  # back inside: healthy again


def test_altitude_breach_lands_with_fence_action_2(h):
    param_set(h, "FENCE_ALT_MAX", 10)
    param_set(h, "FENCE_ACTION", 2)
    fly_to(h, 5.0, 14.0)
    assert h.command(V, M.MAV_CMD_DO_FENCE_ENABLE, 1) == ACCEPTED
    h.run(0.5)
    assert h.core.fleet.mode[V] == CopterMode.LAND
    assert any("Max Alt" in m.text for m in h.ports[V][0].of_type("STATUSTEXT"))
    f = h.core.fleet
    h.run_until(lambda: f.phase[V] == Phase.GROUND_DISARMED, 30)
    assert f.phase[V] == Phase.GROUND_DISARMED and abs(f.local_ne(V)[0] - 5.0) < 1.0  # landed where it was


def test_fence_action_0_only_reports(h):
    param_set(h, "FENCE_RADIUS", 30)
    param_set(h, "FENCE_ACTION", 0)
    fly_to(h, 40.0, 10.0)
    h.ports[V][0].clear()
    assert h.command(V, M.MAV_CMD_DO_FENCE_ENABLE, 1) == ACCEPTED
    h.run(1.1)
    assert h.core.fleet.mode[V] == CopterMode.GUIDED
    assert not last(h, "SYS_STATUS").onboard_control_sensors_health & GEOFENCE


def test_set_home_moves_home_rtl_and_the_fence_but_not_local_ned(h):
    f = h.core.fleet
    lat, lon, _ = h.core.plane.to_global(f.home_ne[V, 0] + 10, f.home_ne[V, 1] + 5, 0.0)
    h.send(V, h.gcs.command_int_encode(int(h.core.sysids[V]), 1, M.MAV_FRAME_GLOBAL, M.MAV_CMD_DO_SET_HOME, 0, 0,
                                       0, 0, 0, 0, int(units.deg_to_e7(float(lat))), int(units.deg_to_e7(float(lon))),
                                       584.0))
    assert last(h, "COMMAND_ACK").result == ACCEPTED
    home = last(h, "HOME_POSITION")
    assert home.latitude == int(units.deg_to_e7(float(lat))) and (home.x, home.y) == pytest.approx((10, 5), abs=0.01)
    h.run(5.5)
    origin = last(h, "GPS_GLOBAL_ORIGIN")
    assert origin.latitude != home.latitude  # the EKF origin (LOCAL_NED's) stays where it was
    fly_to(h, 20.0, 10.0)
    assert h.command(V, M.MAV_CMD_NAV_RETURN_TO_LAUNCH) == ACCEPTED
    h.run_until(lambda: f.phase[V] == Phase.GROUND_DISARMED, 40)
    assert f.phase[V] == Phase.GROUND_DISARMED
    assert f.local_ne(V) == pytest.approx((10, 5), abs=1.5)
    assert h.command(V, M.MAV_CMD_DO_SET_HOME, 1) == ACCEPTED  # here
    assert (last(h, "HOME_POSITION").x, last(h, "HOME_POSITION").y) == pytest.approx(tuple(f.local_ne(V)), abs=0.01)
    assert h.command(V, M.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, 91.0, 0, 0) == DENIED
