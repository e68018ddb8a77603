"""The mission's ground station, through MAVSDK 4 (the real client a user would fly with).

Connects to every vehicle's ground link, waits for health and home, arms, takes off to the mission
altitude (ArduCopter stays in GUIDED after NAV_TAKEOFF, which is where the onboard agents take
over), and at the end lands whoever still answers. It carries commands; the mission decides.
"""

from __future__ import annotations

import asyncio
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from flock_mav.errors import FlockMavError


def _log_mavsdk_to(path: Path) -> None:
    """Send MAVSDK's own log lines to a file instead of our stdout (it logs from its C++ threads)."""
    from mavsdk import logging as mavsdk_logging

    log = open(path, "a", encoding="utf-8", buffering=1)  # noqa: SIM115  (lives as long as MAVSDK)

    def handler(level: Any, message: str, file: str | None, line: int) -> bool:
        log.write(f"{time.strftime('%H:%M:%S')} {level.name:<5} {message}\n")
        return True

    mavsdk_logging.log_subscribe(handler)


LANDED_ALT_M = 1.0
"""Highest altitude above home at which a disarm is a touchdown; a vehicle disarmed higher up fell."""


class GroundStationError(FlockMavError):
    """A vehicle did not do what the ground station asked in time."""


@dataclass
class VehicleLink:
    """One vehicle as MAVSDK sees it."""

    index: int
    sysid: int
    port: int
    system: Any = None
    action: Any = None
    telemetry: Any = None
    relative_alt_m: float = math.nan
    armed: bool = False
    in_air: bool = False
    disarmed_alt_m: float | None = None
    """Altitude above home when it was last seen to disarm (None: not since it was last asked to land)."""
    tasks: list[asyncio.Task[None]] = field(default_factory=list)


class GroundStation:
    """MAVSDK connections to a fleet's ground links (udpout to each vehicle's port)."""

    def __init__(self, ports: list[int], host: str = "127.0.0.1", log_path: Path | None = None) -> None:
        from mavsdk.asyncio import ComponentType, Configuration, Mavsdk

        if log_path is not None:
            _log_mavsdk_to(log_path)

        config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        self._mavsdk = Mavsdk(config)
        self.host = host
        self.vehicles = [VehicleLink(i, i + 1, p) for i, p in enumerate(ports)]

    async def connect(self, timeout_s: float = 30.0) -> None:
        """Add every connection and wait until each vehicle's autopilot is discovered."""
        from mavsdk.asyncio.plugins.action import ActionAsync
        from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

        for v in self.vehicles:
            await self._mavsdk.add_any_connection(f"udpout://{self.host}:{v.port}")
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout_s
        pending = {v.sysid: v for v in self.vehicles}
        while pending:
            for system in await self._mavsdk.get_systems():
                sid = await system.get_system_id()
                if sid in pending and await system.has_autopilot():
                    v = pending.pop(sid)
                    v.system = system
                    v.action = ActionAsync(system)
                    v.telemetry = TelemetryAsync(system)
            if loop.time() > deadline:
                raise GroundStationError(f"vehicles {sorted(pending)} not discovered within {timeout_s:g} s")
            if pending:
                await asyncio.sleep(0.2)
        for v in self.vehicles:
            v.tasks.append(asyncio.create_task(self._follow(v)))

    async def _follow(self, v: VehicleLink) -> None:
        async def position() -> None:
            async for p in v.telemetry.subscribe_position():
                v.relative_alt_m = float(p.relative_altitude_m)

        async def armed() -> None:
            async for a in v.telemetry.subscribe_armed():
                if v.armed and not a:
                    v.disarmed_alt_m = v.relative_alt_m
                v.armed = bool(a)

        async def in_air() -> None:
            async for a in v.telemetry.subscribe_in_air():
                v.in_air = bool(a)

        await asyncio.gather(position(), armed(), in_air(), return_exceptions=True)

    async def wait_ready(self, timeout_s: float = 30.0) -> None:
        """Wait until every vehicle reports a global position and a home position."""

        async def one(v: VehicleLink) -> None:
            async for h in v.telemetry.subscribe_health():
                if h.is_global_position_ok and h.is_home_position_ok:
                    return

        try:
            await asyncio.wait_for(asyncio.gather(*(one(v) for v in self.vehicles)), timeout_s)
        except TimeoutError:
            raise GroundStationError(f"vehicles not healthy with a home within {timeout_s:g} s") from None

    async def take_off(self, altitude_m: float, timeout_s: float = 60.0, tolerance_m: float = 0.5) -> None:
        """Arm every vehicle and take off to `altitude_m` above home; wait until all are up."""

        async def one(v: VehicleLink) -> None:
            await v.action.set_takeoff_altitude(altitude_m)
            await v.action.arm()
            await v.action.takeoff()

        await asyncio.gather(*(one(v) for v in self.vehicles))
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout_s
        while not all(v.relative_alt_m >= altitude_m - tolerance_m for v in self.vehicles):
            if loop.time() > deadline:
                low = [v.index for v in self.vehicles if not v.relative_alt_m >= altitude_m - tolerance_m]
                raise GroundStationError(f"vehicles {low} not at {altitude_m:g} m within {timeout_s:g} s")
            await asyncio.sleep(0.1)

    async def land(self, indexes: list[int], timeout_s: float = 60.0) -> list[int]:
        """Land the given vehicles; returns those this landing brought down: flying when asked, then on
        the ground and disarmed there in time (not one that was down already, or fell disarmed)."""
        chosen = [self.vehicles[i] for i in indexes]

        async def one(v: VehicleLink) -> bool:
            if not (v.armed and v.in_air):
                return False
            v.disarmed_alt_m = None
            try:
                await asyncio.wait_for(v.action.land(), 5.0)
            except Exception:  # a vehicle that no longer answers is not landed by us
                return False
            loop = asyncio.get_running_loop()
            deadline = loop.time() + timeout_s
            while v.in_air or v.armed:
                if loop.time() > deadline:
                    return False
                await asyncio.sleep(0.2)
            return v.disarmed_alt_m is not None and v.disarmed_alt_m <= LANDED_ALT_M

        results = await asyncio.gather(*(one(v) for v in chosen))
        return [v.index for v, ok in zip(chosen, results, strict=True) if ok]

    async def close(self) -> None:
        """Stop following telemetry and release MAVSDK."""
        for v in self.vehicles:
            for t in v.tasks:
                t.cancel()
        await asyncio.gather(*(t for v in self.vehicles for t in v.tasks), return_exceptions=True)
        destroy = getattr(self._mavsdk, "destroy", None)
        if destroy is not None:
            result = destroy()
            if asyncio.iscoroutine(result):
                await result
