"""A CoreHarness whose vehicle flies briskly, for the autopilot-service tests (missions, fence)."""

from __future__ import annotations

from sim_vehicle.config import SimConfig
from sim_vehicle.testing import CoreHarness

FAST = {"WPNAV_SPEED": 1200, "WPNAV_ACCEL": 500, "WPNAV_SPEED_UP": 600, "WPNAV_SPEED_DN": 500, "LAND_SPEED": 200,
        "RTL_ALT": 800}
"""Brisk limits, to keep the flights (and the tests) short."""


def brisk_harness(vehicle: int, count: int = 3) -> CoreHarness:
    """An in-process core of `count` vehicles, `vehicle` with the FAST limits."""
    harness = CoreHarness(SimConfig(count=count))
    for name, value in FAST.items():
        harness.core.params.set(vehicle, name, value)
    return harness
