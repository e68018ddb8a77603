"""Acceptance: stock MAVSDK 4's mission plugin uploads and flies a three-waypoint mission.

As on a real ArduCopter (measured with ArduCopter 4.7.2 SITL and MAVSDK 4.2.1): the plan's first
item lands in seq 0, which the vehicle keeps as home, so a placeholder comes first; MAVSDK adds a
DO_CHANGE_SPEED after each item with a speed; Mission.download_mission refuses home's
MAV_FRAME_GLOBAL (UNSUPPORTED), so the mission is read back with MissionRaw.
"""

from __future__ import annotations

import asyncio
import math

import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.mission import MissionAsync
from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from mavsdk.plugins.mission import MissionItem, MissionPlan
from mavsdk_helpers import first

from sim_vehicle.testing import SimProcess

METRE_DEG = 1 / 111318.8

WAIT_S = 30.0
"""How long each telemetry condition gets (a mission's legs take longer than one command)."""



def waypoint(lat: float, lon: float, alt: float) -> MissionItem:
    return MissionItem(latitude_deg=lat, longitude_deg=lon, relative_altitude_m=alt, speed_m_s=6.0,
                       is_fly_through=True, acceptance_radius_m=1.0, vehicle_action=MissionItem.VehicleAction.NONE)


async def fly(port: int) -> dict:
    seen: dict = {}
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as mavsdk:
        await mavsdk.add_any_connection(f"udpout://127.0.0.1:{port}")
        system = await mavsdk.first_autopilot(timeout_s=10.0)
        assert system is not None
        tel, act, mis = TelemetryAsync(system), ActionAsync(system), MissionAsync(system)
        await first(tel.subscribe_health(), lambda h: h.is_global_position_ok and h.is_home_position_ok,
                    timeout_s=WAIT_S)
        home = await first(tel.subscribe_home(), timeout_s=WAIT_S)
        lat, lon = home.latitude_deg, home.longitude_deg
        seen["home_alt"] = home.absolute_altitude_m
        east = 15 * METRE_DEG / math.cos(math.radians(lat))
        plan = MissionPlan([
            waypoint(lat, lon, 8.0),  # the placeholder for home (seq 0)
            waypoint(lat + 15 * METRE_DEG, lon, 8.0),
            waypoint(lat + 15 * METRE_DEG, lon + east, 10.0),
            waypoint(lat, lon + east, 8.0),
        ])
        await mis.upload_mission(plan)
        seen["raw"] = await MissionRawAsync(system).download_mission()
        await act.set_takeoff_altitude(8.0)
        await act.arm()
        await first(tel.subscribe_armed(), lambda a: a, timeout_s=WAIT_S)
        await act.takeoff()
        await first(tel.subscribe_position(), lambda p: p.relative_altitude_m > 7.5, timeout_s=WAIT_S)
        await mis.start_mission()
        progress = []

        async def watch():
            async for p in mis.subscribe_mission_progress():
                progress.append((p.current, p.total))

        watcher = asyncio.ensure_future(watch())
        track = []

        async def record():
            async for pv in tel.subscribe_position_velocity_ned():
                track.append((pv.position.north_m, pv.position.east_m, -pv.position.down_m))

        recorder = asyncio.ensure_future(record())
        await first(mis.subscribe_mission_progress(), lambda p: p.total > 0 and p.current == p.total, 60)
        seen["finished"] = await mis.is_mission_finished()
        await act.return_to_launch()
        await first(tel.subscribe_in_air(), lambda a: not a, 60)
        await asyncio.sleep(0.3)
        watcher.cancel()
        recorder.cancel()
        seen["progress"] = progress
        seen["track"] = track
        seen["armed_after"] = await first(tel.subscribe_armed(), timeout_s=WAIT_S)
    return seen


@pytest.mark.timeout(120)
def test_mavsdk_mission_plugin_flies_three_waypoints():
    with SimProcess(["--count", "2", "--speedup", "10"]) as sim:
        seen = asyncio.run(fly(sim.ground_port(1)))
        status = sim.control("status")
    assert sim.returncode == 0
    raw = seen["raw"]
    assert [it.seq for it in raw] == list(range(8)) and [it.command for it in raw] == [16, 178] * 4
    assert raw[0].frame == 0 and raw[0].z == pytest.approx(seen["home_alt"], abs=0.01)  # home, AMSL
    assert raw[2].frame == 3 and raw[2].x - raw[0].x == pytest.approx(15 * 1e7 * METRE_DEG, abs=2)
    assert raw[4].z == pytest.approx(10.0) and raw[1].param2 == pytest.approx(6.0)
    for north, east, alt in ((15, 0, 8), (15, 15, 10), (0, 15, 8)):
        closest = min(math.dist(p, (north, east, alt)) for p in seen["track"])
        assert closest < 2.0, (north, east, alt, closest)
    assert seen["progress"][-1] == (4, 4) and seen["finished"]
    assert [c for c, _ in seen["progress"]] == sorted(c for c, _ in seen["progress"])
    assert not seen["armed_after"]
    v = status["vehicles"][1]
    assert math.hypot(v["north_m"], v["east_m"]) < 1.5  # RTL brought it home
