"""Neighbour snapshots on the wire: split into FLOCK_SNAPSHOT parts, and assembled back. Sans-IO.

The simulator splits; an onboard agent assembles (and drops partial or malformed snapshots,
counting them). Positions are in the receiving vehicle's LOCAL_NED (north, east, down), metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from flock_mav.protocol.codec import spec

SNAPSHOT = spec("FLOCK_SNAPSHOT")
ENTRIES_PER_PART: int = SNAPSHOT.dtype["x"].shape[0]
MAX_PARTS = 255
MAX_ENTRIES = ENTRIES_PER_PART * MAX_PARTS


@dataclass(frozen=True)
class WireSnapshot:
    """A whole snapshot as sent: own position (3,), robots (m, 3), obstacle points (q, 3), NED metres."""

    snapshot_id: int
    time_boot_ms: int
    own_ned: np.ndarray
    robots_ned: np.ndarray
    obstacles_ned: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))


def split(snap: WireSnapshot) -> np.ndarray:
    """The FLOCK_SNAPSHOT parts of `snap`, as a structured array of the message's wire dtype."""
    entries = np.concatenate(
        (np.asarray(snap.robots_ned).reshape(-1, 3), np.asarray(snap.obstacles_ned).reshape(-1, 3))
    )
    total = len(entries)
    if total > MAX_ENTRIES:
        raise ValueError(f"a snapshot holds at most {MAX_ENTRIES} entries, got {total}")
    parts = max(1, math.ceil(total / ENTRIES_PER_PART))
    recs = np.zeros(parts, dtype=SNAPSHOT.dtype)
    recs["time_boot_ms"] = snap.time_boot_ms
    recs["snapshot_id"] = snap.snapshot_id
    recs["own_x"], recs["own_y"], recs["own_z"] = snap.own_ned[0], snap.own_ned[1], snap.own_ned[2]
    recs["robot_count"] = len(snap.robots_ned)
    recs["obstacle_count"] = len(snap.obstacles_ned)
    recs["part_index"] = np.arange(parts)
    recs["part_count"] = parts
    padded = np.zeros((parts * ENTRIES_PER_PART, 3), dtype=np.float32)
    padded[:total] = entries
    padded = padded.reshape(parts, ENTRIES_PER_PART, 3)
    recs["x"], recs["y"], recs["z"] = padded[..., 0], padded[..., 1], padded[..., 2]
    recs["count"] = np.minimum(ENTRIES_PER_PART, total - np.arange(parts) * ENTRIES_PER_PART).clip(min=0)
    return recs


class Assembler:
    """Collects FLOCK_SNAPSHOT parts into whole snapshots; anything partial or inconsistent is dropped.

    `dropped` counts snapshots abandoned (a newer id arrived first), `malformed` parts that break
    the message's rules and `repeats` parts of the snapshot last delivered (the simulator resends an
    unanswered snapshot). A complete snapshot is returned once, by the `add` of its last part.
    """

    def __init__(self) -> None:
        self.dropped = 0
        self.malformed = 0
        self.repeats = 0
        self.completed = 0
        self._id: int | None = None
        self._head: tuple[int, int, int, int, float, float, float] | None = None
        self._parts: dict[int, Any] = {}
        self._last_done: int | None = None

    def add(self, msg: Any) -> WireSnapshot | None:
        """Feed one FLOCK_SNAPSHOT message; returns the snapshot it completes, if any."""
        head = (
            int(msg.time_boot_ms),
            int(msg.robot_count),
            int(msg.obstacle_count),
            int(msg.part_count),
            float(msg.own_x),
            float(msg.own_y),
            float(msg.own_z),
        )
        if not self._valid(msg):
            self.malformed += 1
            return None
        sid = int(msg.snapshot_id)
        if sid == self._last_done:
            self.repeats += 1
            return None
        if self._id != sid:
            if self._id is not None and self._parts:
                self.dropped += 1
            self._id, self._head, self._parts = sid, head, {}
        elif head != self._head:
            self.malformed += 1
            self.dropped += 1
            self._id, self._head, self._parts = None, None, {}
            return None
        self._parts[int(msg.part_index)] = msg
        if len(self._parts) < head[3]:
            return None
        return self._finish(sid, head)

    def reopen(self) -> None:
        """Let the snapshot last delivered be assembled again from a resent copy (it was not used)."""
        self._last_done = None

    @staticmethod
    def _valid(msg: Any) -> bool:
        count, index, parts = int(msg.count), int(msg.part_index), int(msg.part_count)
        total = int(msg.robot_count) + int(msg.obstacle_count)
        if not (parts >= 1 and index < parts and count <= ENTRIES_PER_PART):
            return False
        expected = min(ENTRIES_PER_PART, max(0, total - index * ENTRIES_PER_PART))
        if count != expected or parts != max(1, math.ceil(total / ENTRIES_PER_PART)):
            return False
        finite = math.isfinite
        return (finite(msg.own_x) and finite(msg.own_y) and finite(msg.own_z)
                and all(map(finite, msg.x[:count])) and all(map(finite, msg.y[:count]))
                and all(map(finite, msg.z[:count])))

    def _finish(self, sid: int, head: tuple[int, int, int, int, float, float, float]) -> WireSnapshot:
        time_ms, robots, obstacles, parts = head[:4]
        xs: list[float] = []
        ys: list[float] = []
        zs: list[float] = []
        for i in range(parts):
            m = self._parts[i]
            c = int(m.count)
            xs += m.x[:c]
            ys += m.y[:c]
            zs += m.z[:c]
        entries = np.ascontiguousarray(np.array((xs, ys, zs), dtype=np.float64).T)  # one array, not one per part
        self._id, self._head, self._parts = None, None, {}
        self._last_done = sid
        self.completed += 1
        return WireSnapshot(
            snapshot_id=sid,
            time_boot_ms=time_ms,
            own_ned=np.array(head[4:7], dtype=np.float64),
            robots_ned=entries[:robots].reshape(-1, 3),
            obstacles_ned=entries[robots : robots + obstacles].reshape(-1, 3),
        )
