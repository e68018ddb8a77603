"""The autopilot's parameter table: ArduCopter names and units, a value per vehicle, used by the sim.

Values are stored per vehicle as float64 (n, P); on the wire they are PARAM_VALUE floats with the
C-cast encoding of integer types (advertised as MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flock_mav.protocol.dialect import mavlink

INT8 = mavlink.MAV_PARAM_TYPE_INT8
INT16 = mavlink.MAV_PARAM_TYPE_INT16
INT32 = mavlink.MAV_PARAM_TYPE_INT32
REAL32 = mavlink.MAV_PARAM_TYPE_REAL32
_INT_TYPES = (INT8, INT16, INT32)


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: name (<= 16 chars), default, MAV_PARAM_TYPE, allowed range, what it does."""

    name: str
    default: float
    kind: int
    low: float
    high: float
    doc: str
    read_only: bool = False


TABLE: tuple[ParamSpec, ...] = (
    ParamSpec("SYSID_THISMAV", 1, INT16, 1, 255, "this vehicle's MAVLink system id", read_only=True),
    ParamSpec("WPNAV_SPEED", 500, REAL32, 20, 2000, "horizontal speed limit in GUIDED, RTL (cm/s)"),
    ParamSpec("WPNAV_ACCEL", 250, REAL32, 50, 500, "horizontal acceleration for moves (cm/s/s)"),
    ParamSpec("WPNAV_SPEED_UP", 250, REAL32, 10, 1000, "climb rate limit (cm/s)"),
    ParamSpec("WPNAV_SPEED_DN", 150, REAL32, 10, 500, "descent rate limit (cm/s)"),
    ParamSpec("LAND_SPEED", 50, INT16, 30, 200, "final descent rate in LAND and RTL (cm/s)"),
    ParamSpec("ANGLE_MAX", 3000, INT16, 1000, 8000, "lean angle limit: bounds acceleration (cdeg)"),
    ParamSpec("GUID_TIMEOUT", 3, REAL32, 0.1, 5, "GUIDED velocity/acceleration targets expire (s)"),
    ParamSpec("DISARM_DELAY", 10, INT8, 0, 127, "auto-disarm after this long landed and armed (s; 0 off)"),
    ParamSpec("RTL_ALT", 1500, INT32, 200, 300000, "RTL return altitude above home (cm)"),
    ParamSpec("FENCE_ENABLE", 1, INT8, 0, 1, "fence on: GUIDED targets outside it are rejected, a breach acts "
              "(MAV_CMD_DO_FENCE_ENABLE sets it)"),
    ParamSpec("FENCE_RADIUS", 1000, REAL32, 30, 10000, "fence radius about home (m)"),
    ParamSpec("FENCE_ALT_MAX", 120, REAL32, 10, 1000, "fence ceiling above home (m)"),
    ParamSpec("SYSID_ENFORCE", 0, INT8, 0, 1, "take frames only from SYSID_MYGCS and own system id (set by "
              "--sysid-enforce; read-only here)", read_only=True),
    ParamSpec("SYSID_MYGCS", 255, INT16, 1, 255, "the ground station's system id (set by --sysid-mygcs; "
              "read-only here)", read_only=True),
    ParamSpec("WPNAV_RADIUS", 200, REAL32, 5, 1000, "AUTO: a waypoint is reached within this distance (cm)"),
    ParamSpec("FENCE_ACTION", 1, INT8, 0, 2, "on a breach: 0 report only, 1 RTL (LAND if RTL is not possible), "
              "2 LAND"),
)
INDEX = {p.name: k for k, p in enumerate(TABLE)}


class ParamStore:
    """Every vehicle's parameter values; `column(name)` is the (n,) array the sim reads."""

    def __init__(self, n: int, sysids: list[int]) -> None:
        self.values = np.array([[p.default for p in TABLE]] * n, dtype=np.float64).reshape(n, len(TABLE))
        self.values[:, INDEX["SYSID_THISMAV"]] = sysids
        self.version = 0

    def column(self, name: str) -> np.ndarray:
        """(n,) values of parameter `name` (a view)."""
        return self.values[:, INDEX[name]]

    def get(self, index: int, name: str) -> float:
        """Vehicle `index`'s value of `name`."""
        return float(self.values[index, INDEX[name]])

    def set(self, index: int, name: str, value: float) -> tuple[bool, str]:
        """Set `name` for vehicle `index`: (changed?, reason if not). Values are clamped into range."""
        k = INDEX.get(name)
        if k is None:
            return False, f"unknown parameter {name}"
        p = TABLE[k]
        if p.read_only:
            return False, f"{name} is read-only"
        if not math.isfinite(value):
            return False, f"{name}: value must be finite"
        value = min(max(value, p.low), p.high)
        if p.kind in _INT_TYPES:
            value = float(round(value))
        self.values[index, k] = value
        self.version += 1
        return True, ""

    @staticmethod
    def wire_value(kind: int, value: float) -> float:
        """PARAM_VALUE.param_value of a stored value (C-cast: integers become their float value)."""
        return float(round(value)) if kind in _INT_TYPES else value
