"""GUIDED setpoints as ArduCopter reads them: frames and type_mask rules, as pure functions.

SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT in, a Target in the vehicle's LOCAL_NED out, or a
Refusal saying why and whether ArduCopter would stop the vehicle (an unusable frame or type_mask)
or only ignore the message (values that are not finite or not sane).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from flock_mav.protocol import units
from flock_mav.protocol.dialect import mavlink as R
from flock_mav.protocol.frames import body_to_ned

Vec3 = tuple[float, float, float]

POS_BITS = 0x007
VEL_BITS = 0x038
ACC_BITS = 0x1C0
FORCE_BIT = 0x200
YAW_BIT = 0x400
POSITION_ONLY = 0x0DF8
POSITION_AND_YAW = 0x09F8
SANE_POSITION_M = 1e5
SANE_SPEED_M_S = 100.0

LOCAL_FRAMES = (R.MAV_FRAME_LOCAL_NED, R.MAV_FRAME_LOCAL_OFFSET_NED, R.MAV_FRAME_BODY_NED, R.MAV_FRAME_BODY_OFFSET_NED)
BODY_FRAMES = (R.MAV_FRAME_BODY_NED, R.MAV_FRAME_BODY_OFFSET_NED)
OFFSET_FRAMES = (R.MAV_FRAME_LOCAL_OFFSET_NED, *BODY_FRAMES)
AMSL_FRAMES = (R.MAV_FRAME_GLOBAL, R.MAV_FRAME_GLOBAL_INT)
RELATIVE_FRAMES = (
    R.MAV_FRAME_GLOBAL_RELATIVE_ALT,
    R.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    R.MAV_FRAME_GLOBAL_TERRAIN_ALT,
    R.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
)
"""Terrain is flat here: terrain altitude = altitude above home."""


@dataclass(frozen=True)
class Target:
    """What the vehicle should do, LOCAL_NED: a position, velocity and/or acceleration, a yaw."""

    pos: Vec3 | None
    vel: Vec3 | None
    acc: Vec3 | None
    yaw_rad: float | None
    type_mask: int


@dataclass(frozen=True)
class Refusal:
    """Why a setpoint is not obeyed; `stop`: ArduCopter stops and holds instead of ignoring it."""

    reason: str
    stop: bool


def groups(mask: int) -> tuple[bool, bool, bool] | None:
    """(position, velocity, acceleration) a type_mask uses, or None if ArduCopter rejects it.

    A group is ignored if any of its bits is set; position, position + velocity, velocity and
    acceleration are the valid combinations; the force bit is not supported.
    """
    if mask & FORCE_BIT:
        return None
    use = (not mask & POS_BITS, not mask & VEL_BITS, not mask & ACC_BITS)
    return use if use in _VALID_GROUPS else None


_VALID_GROUPS = frozenset({(True, False, False), (True, True, False), (False, True, False), (False, False, True)})
_isfinite = math.isfinite


def _finite(*vectors: Any) -> bool:
    for v in vectors:  # a loop, not all() over generators: every setpoint passes here
        if v is not None:
            for c in v:
                if not _isfinite(c):
                    return False
    return True


def _sane(t: Target) -> Target | Refusal:
    for v, limit in ((t.pos, SANE_POSITION_M), (t.vel, SANE_SPEED_M_S), (t.acc, SANE_SPEED_M_S)):
        if v is not None:
            for c in v:  # finite by now (_finite first), so "any beyond" is "the largest beyond"
                if abs(c) > limit:
                    return Refusal("Setpoint ignored: absurd value", stop=False)
    return t


def from_local_ned(m: Any, here_ned: Vec3, yaw_now_rad: float) -> Target | Refusal:
    """A SET_POSITION_TARGET_LOCAL_NED read for a vehicle at here_ned (LOCAL_NED) heading yaw_now_rad."""
    frame, mask = m.coordinate_frame, m.type_mask
    if frame not in LOCAL_FRAMES:
        return Refusal(f"Setpoint: frame {frame} not supported, stopping", stop=True)
    use = groups(mask)
    if use is None:
        return Refusal(f"Setpoint: type_mask 0x{mask:04X} not supported, stopping", stop=True)
    pos = (m.x, m.y, m.z) if use[0] else None
    vel = (m.vx, m.vy, m.vz) if use[1] else None
    acc = (m.afx, m.afy, m.afz) if use[2] else None
    yaw = None if mask & YAW_BIT else m.yaw
    if not _finite(pos, vel, acc, (yaw,) if yaw is not None else None):
        return Refusal("Setpoint ignored: not finite", stop=False)
    body = frame in BODY_FRAMES
    if pos is not None:
        x, y, z = pos
        if body:
            x, y = body_to_ned(x, y, yaw_now_rad)
        if frame in OFFSET_FRAMES:
            x, y, z = x + here_ned[0], y + here_ned[1], z + here_ned[2]
        pos = (x, y, z)
    if vel is not None and body:
        vel = (*body_to_ned(vel[0], vel[1], yaw_now_rad), vel[2])
    if acc is not None and body:
        acc = (*body_to_ned(acc[0], acc[1], yaw_now_rad), acc[2])
    if yaw is not None and frame == R.MAV_FRAME_BODY_OFFSET_NED:
        yaw = yaw + yaw_now_rad
    return _sane(Target(pos, vel, acc, yaw, mask))


def altitude_above_home(z: float, frame: int, home_alt_m: float, current_alt_m: float) -> float | None:
    """Altitude above home of a global target's z in `frame` (NaN keeps the current one), or None."""
    if not math.isfinite(z):
        return current_alt_m if math.isnan(z) else None
    if frame in AMSL_FRAMES:
        return z - home_alt_m
    if frame in RELATIVE_FRAMES:
        return z
    return None


def from_global_int(
    m: Any, to_local_ne: Callable[[float, float], tuple[float, float]], home_alt_m: float, current_alt_m: float
) -> Target | Refusal:
    """A SET_POSITION_TARGET_GLOBAL_INT read with `to_local_ne(lat, lon)` -> the vehicle's LOCAL_NED."""
    frame, mask = m.coordinate_frame, m.type_mask
    if frame not in AMSL_FRAMES + RELATIVE_FRAMES:
        return Refusal(f"Setpoint: frame {frame} not supported, stopping", stop=True)
    use = groups(mask)
    if use is None:
        return Refusal(f"Setpoint: type_mask 0x{mask:04X} not supported, stopping", stop=True)
    vel = (m.vx, m.vy, m.vz) if use[1] else None
    acc = (m.afx, m.afy, m.afz) if use[2] else None
    yaw = None if mask & YAW_BIT else m.yaw
    pos = None
    if use[0]:
        lat, lon = units.e7_to_deg(m.lat_int), units.e7_to_deg(m.lon_int)
        alt = altitude_above_home(m.alt, frame, home_alt_m, current_alt_m) if math.isfinite(m.alt) else None
        if alt is None or not (-90 <= lat <= 90 and -180 <= lon <= 180):
            return Refusal("Setpoint ignored: bad location", stop=False)
        north, east = to_local_ne(lat, lon)
        pos = (north, east, -alt)
    if not _finite(pos, vel, acc, (yaw,) if yaw is not None else None):
        return Refusal("Setpoint ignored: not finite", stop=False)
    return _sane(Target(pos, vel, acc, yaw, mask))
