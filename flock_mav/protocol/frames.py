"""The two frames of the stack and the one conversion between them.

NED (MAVLink LOCAL_NED): x north, y east, z down, metres. Thesis frame (the algorithms): x east,
y north, metres, a plane. Both share the origin (the vehicle's home); only the axes differ, so the
conversion swaps the horizontal axes (and drops or needs altitude). Arrays are (..., 2) or (..., 3).
"""

from __future__ import annotations

import math

import numpy as np


def ned_to_thesis(ned: np.ndarray) -> np.ndarray:
    """(..., 2 or 3) north, east[, down] -> (..., 2) thesis x east, y north."""
    ned = np.asarray(ned, dtype=np.float64)
    if ned.ndim and ned.shape[-1] in (2, 3):
        return ned[..., 1::-1].copy()  # columns east, north: one copy instead of np.stack's Python layers
    return np.stack((ned[..., 1], ned[..., 0]), axis=-1)


def thesis_to_ned(xy: np.ndarray, down_m: float | np.ndarray | None = None) -> np.ndarray:
    """(..., 2) thesis x east, y north -> (..., 2) north, east, or (..., 3) with `down_m` added."""
    xy = np.asarray(xy, dtype=np.float64)
    if down_m is None:
        if xy.ndim and xy.shape[-1] == 2:
            return xy[..., ::-1].copy()
        return np.stack((xy[..., 1], xy[..., 0]), axis=-1)
    down = np.broadcast_to(np.asarray(down_m, dtype=np.float64), xy.shape[:-1])
    return np.stack((xy[..., 1], xy[..., 0], down), axis=-1)


def body_to_ned(forward_m: float, right_m: float, yaw_rad: float) -> tuple[float, float]:
    """A horizontal vector in the body frame (forward, right; yaw clockwise from north) -> (north, east)."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return forward_m * c - right_m * s, forward_m * s + right_m * c


def ned_to_body(north_m: float, east_m: float, yaw_rad: float) -> tuple[float, float]:
    """Inverse of body_to_ned: (north, east) -> (forward, right)."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return north_m * c + east_m * s, -north_m * s + east_m * c
