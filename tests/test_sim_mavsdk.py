"""Acceptance with stock MAVSDK 4 (native binding, asyncio) flying vehicle 2 of a 3-vehicle world."""

from __future__ import annotations

import asyncio
import math

import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.offboard import OffboardAsync, PositionNedYaw
from mavsdk.asyncio.plugins.telemetry import FlightMode, LandedState, TelemetryAsync
from mavsdk_helpers import first

from sim_vehicle.testing import SimProcess

VEHICLE = 2



async def fly(port: int) -> dict:
    seen: dict = {}
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as mavsdk:
        await mavsdk.add_any_connection(f"udpout://127.0.0.1:{port}")
        system = await mavsdk.first_autopilot(timeout_s=10.0)
        assert system is not None
        seen["sysid"] = await system.get_system_id()
        tel, act, off = TelemetryAsync(system), ActionAsync(system), OffboardAsync(system)
        health = await first(tel.subscribe_health(), lambda h: h.is_global_position_ok and h.is_home_position_ok)
        seen["health"] = health
        seen["home"] = await first(tel.subscribe_home())
        seen["position"] = await first(tel.subscribe_position())
        seen["armed_before"] = await first(tel.subscribe_armed())
        seen["in_air_before"] = await first(tel.subscribe_in_air())
        seen["mode_before"] = await first(tel.subscribe_flight_mode())

        await act.set_takeoff_altitude(10.0)
        await act.arm()
        await first(tel.subscribe_armed(), lambda a: a)
        await act.takeoff()
        top = await first(tel.subscribe_position(), lambda p: p.relative_altitude_m > 9.8)
        seen["takeoff_alt"] = top.relative_altitude_m
        seen["in_air"] = await first(tel.subscribe_in_air(), lambda a: a)

        home = seen["home"]
        north_deg = 15.0 / 111318.8  # 15 m north of home
        await act.goto_location(home.latitude_deg + north_deg, home.longitude_deg, home.absolute_altitude_m + 12, 0)
        seen["goto"] = await first(
            tel.subscribe_position_velocity_ned(),
            lambda pv: math.dist((pv.position.north_m, pv.position.east_m, pv.position.down_m), (15, 0, -12)) < 0.3,
        )
        await off.set_position_ned(PositionNedYaw(15.0, 8.0, -10.0, 90.0))
        await off.start()
        seen["offboard_mode"] = await first(tel.subscribe_flight_mode(), lambda m: m == FlightMode.OFFBOARD)
        seen["offboard"] = await first(
            tel.subscribe_position_velocity_ned(),
            lambda pv: math.dist((pv.position.north_m, pv.position.east_m, pv.position.down_m), (15, 8, -10)) < 0.3,
        )
        seen["heading"] = await first(tel.subscribe_heading(), lambda h: abs(h.heading_deg - 90.0) < 2.0)
        await off.stop()
        seen["hold"] = await first(tel.subscribe_flight_mode(), lambda m: m == FlightMode.HOLD)
        await act.land()
        seen["landing"] = await first(tel.subscribe_landed_state(), lambda s: s == LandedState.LANDING)
        seen["landed"] = await first(tel.subscribe_landed_state(), lambda s: s == LandedState.ON_GROUND, 40)
        await act.disarm()
        seen["armed_after"] = await first(tel.subscribe_armed(), lambda a: not a)
        seen["final"] = await first(tel.subscribe_position_velocity_ned())
    return seen


@pytest.mark.timeout(120)
def test_mavsdk_flies_vehicle_2_of_3():
    with SimProcess(["--count", "3", "--speedup", "8"]) as sim:
        seen = asyncio.run(fly(sim.ground_port(VEHICLE)))
        status = sim.control("status")
        assert sim.alive()
    assert sim.returncode == 0
    assert seen["sysid"] == VEHICLE + 1
    h = seen["health"]
    assert h.is_armable and h.is_local_position_ok and h.is_gyrometer_calibration_ok
    assert seen["home"].relative_altitude_m == 0 and seen["position"].relative_altitude_m == pytest.approx(0)
    assert seen["home"].latitude_deg == pytest.approx(seen["position"].latitude_deg, abs=1e-7)
    assert not seen["armed_before"] and not seen["in_air_before"]
    assert seen["mode_before"] == FlightMode.STABILIZED
    assert seen["takeoff_alt"] == pytest.approx(10.0, abs=0.2)
    assert seen["in_air"] and seen["offboard_mode"] == FlightMode.OFFBOARD and seen["hold"] == FlightMode.HOLD
    final = seen["final"].position
    assert math.hypot(final.north_m - 15, final.east_m - 8) < 0.5 and final.down_m == pytest.approx(0, abs=0.01)
    assert not seen["armed_after"]
    v = status["vehicles"]
    assert [x["armed"] for x in v] == [False, False, False]
    assert (v[0]["north_m"], v[0]["east_m"], v[1]["north_m"], v[1]["east_m"]) == (0, 0, 0, 0)  # nobody else moved
    assert status["collisions"] == 0
