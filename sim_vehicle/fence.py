"""ArduCopter's circular and altitude geofence, as pure functions over the fleet's arrays.

The fence is a cylinder about home: FENCE_RADIUS (m) horizontally, FENCE_ALT_MAX (m) above home.
A vehicle flying outside it with FENCE_ENABLE set is in breach; on a new breach FENCE_ACTION says
what it does (ArduCopter's numbers): 0 report only, 1 RTL (LAND if RTL is not possible), 2 LAND.
The breach shows in SYS_STATUS (geofence bit not healthy) and in a STATUSTEXT.
"""

from __future__ import annotations

import numpy as np

ALT_MAX = 1
"""Breach bit: above FENCE_ALT_MAX (ArduPilot's AC_FENCE_TYPE_ALT_MAX)."""
CIRCLE = 2
"""Breach bit: outside FENCE_RADIUS (ArduPilot's AC_FENCE_TYPE_CIRCLE)."""
ACTION_REPORT_ONLY = 0
ACTION_RTL_OR_LAND = 1
ACTION_LAND = 2


def breaches(
    offset_ne: np.ndarray, alt_m: np.ndarray, radius_m: np.ndarray, alt_max_m: np.ndarray, enabled: np.ndarray
) -> np.ndarray:
    """(n,) breach bits (ALT_MAX | CIRCLE) of vehicles at `offset_ne` (n, 2) from home and alt_m above it."""
    out = np.where(np.hypot(offset_ne[:, 0], offset_ne[:, 1]) > radius_m, CIRCLE, 0)
    out |= np.where(alt_m > alt_max_m, ALT_MAX, 0)
    return np.where(enabled, out, 0)


def describe(bits: int) -> str:
    """The STATUSTEXT of a breach, in ArduCopter's words."""
    kinds = [name for bit, name in ((ALT_MAX, "Max Alt"), (CIRCLE, "Circle")) if bits & bit]
    return "Fence Breached: " + " and ".join(kinds) if kinds else "Fence breach cleared"
