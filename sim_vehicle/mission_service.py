"""The MAVLink mission protocol of one vehicle, sans I/O: upload, download, clear and set-current.

Follows ArduPilot's GCS_MAVLink mission handling as stock ground stations see it: item 0 is home,
uploads are driven by the vehicle (MISSION_COUNT -> MISSION_REQUEST_INT per item -> MISSION_ACK),
downloads by the station (MISSION_REQUEST_LIST -> MISSION_COUNT -> items on request). Only
mission_type MISSION is kept; fence and rally transfers are refused with MAV_MISSION_UNSUPPORTED.
Every method returns the messages to send as `Out` (name and fields); the autopilot addresses them.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

from flock_mav.protocol import units
from flock_mav.protocol.dialect import mavlink as R

MISSION = R.MAV_MISSION_TYPE_MISSION
MAX_ITEMS = 700
"""Most items a mission may hold (ArduPilot's storage on a small board holds about this many)."""
RESEND_US = 1_000_000
"""An upload's MISSION_REQUEST_INT is sent again after this long without the item (sim time)."""
UPLOAD_TIMEOUT_US = 30_000_000
"""An upload that makes no progress for this long is cancelled (MISSION_ACK OPERATION_CANCELLED)."""

NAV_WAYPOINT = R.MAV_CMD_NAV_WAYPOINT
NAV_TAKEOFF = R.MAV_CMD_NAV_TAKEOFF
NAV_LAND = R.MAV_CMD_NAV_LAND
NAV_RETURN_TO_LAUNCH = R.MAV_CMD_NAV_RETURN_TO_LAUNCH
DO_CHANGE_SPEED = R.MAV_CMD_DO_CHANGE_SPEED
SUPPORTED_COMMANDS = frozenset({NAV_WAYPOINT, NAV_TAKEOFF, NAV_LAND, NAV_RETURN_TO_LAUNCH, DO_CHANGE_SPEED})
"""Mission commands AUTO flies (sim_vehicle/auto_mission.py); others are refused at upload."""
NAV_COMMANDS = frozenset({NAV_WAYPOINT, NAV_TAKEOFF, NAV_LAND, NAV_RETURN_TO_LAUNCH})
"""Commands that move the vehicle and are reported by MISSION_ITEM_REACHED."""
GLOBAL_FRAMES = frozenset({
    R.MAV_FRAME_GLOBAL, R.MAV_FRAME_GLOBAL_INT,
    R.MAV_FRAME_GLOBAL_RELATIVE_ALT, R.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
})
"""Frames accepted for items (the altitude's reference is resolved when flown)."""
FRAMES = GLOBAL_FRAMES | {R.MAV_FRAME_MISSION}


@dataclass(frozen=True)
class MissionItem:
    """One stored mission item, as MISSION_ITEM_INT carries it (x, y in degE7, z metres)."""

    seq: int
    frame: int
    command: int
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0
    autocontinue: int = 1

    def fields(self, current: int) -> dict[str, Any]:
        """MISSION_ITEM_INT fields of this item (without the target ids)."""
        return {
            "seq": self.seq, "frame": self.frame, "command": self.command, "current": int(current == self.seq),
            "autocontinue": self.autocontinue, "param1": self.param1, "param2": self.param2,
            "param3": self.param3, "param4": self.param4, "x": self.x, "y": self.y, "z": self.z,
            "mission_type": MISSION,
        }


def item_from_message(m: Any) -> MissionItem:
    """A MissionItem from a MISSION_ITEM_INT (degE7) or a legacy MISSION_ITEM (float degrees)."""
    if m.get_type() == "MISSION_ITEM":
        x, y = int(units.deg_to_e7(m.x)), int(units.deg_to_e7(m.y))
    else:
        x, y = int(m.x), int(m.y)
    return MissionItem(int(m.seq), int(m.frame), int(m.command), float(m.param1), float(m.param2),
                       float(m.param3), float(m.param4), x, y, float(m.z), int(m.autocontinue))


def check_item(item: MissionItem) -> int:
    """MAV_MISSION_ACCEPTED, or the MAV_MISSION_RESULT that refuses this item."""
    if item.command not in SUPPORTED_COMMANDS:
        return R.MAV_MISSION_UNSUPPORTED
    if item.frame not in FRAMES:
        return R.MAV_MISSION_UNSUPPORTED_FRAME
    if item.command in NAV_COMMANDS and item.seq > 0:
        if item.frame not in GLOBAL_FRAMES:
            return R.MAV_MISSION_UNSUPPORTED_FRAME
        if not (-900_000_000 <= item.x <= 900_000_000):
            return R.MAV_MISSION_INVALID_PARAM5_X
        if not (-1_800_000_000 <= item.y <= 1_800_000_000):
            return R.MAV_MISSION_INVALID_PARAM6_Y
    return R.MAV_MISSION_ACCEPTED


@dataclass(frozen=True)
class Out:
    """A message to send to the peer of a transfer: its name and fields (target ids added by the caller)."""

    name: str
    fields: dict[str, Any]
    to: tuple[int, int]
    everywhere: bool = False


def ack(to: tuple[int, int], result: int, mission_type: int = MISSION) -> Out:
    """MISSION_ACK to `to`."""
    return Out("MISSION_ACK", {"type": result, "mission_type": mission_type}, to)


@dataclass
class _Upload:
    count: int
    peer: tuple[int, int]
    items: list[MissionItem] = field(default_factory=list)
    asked_us: int = 0
    progress_us: int = 0


class MissionProtocol:
    """One vehicle's mission and the transfer in progress; `home` is item 0 (refreshed by the caller)."""

    def __init__(self, home: MissionItem | None = None) -> None:
        self.items: list[MissionItem] = [home or MissionItem(0, R.MAV_FRAME_GLOBAL, NAV_WAYPOINT)]
        self.current = 0
        self.version = 0
        """Bumped whenever the stored mission changes (AUTO restarts from the new one)."""
        self._upload: _Upload | None = None

    @property
    def count(self) -> int:
        """Items stored, home included (MISSION_COUNT's count)."""
        return len(self.items)

    def set_home(self, home: MissionItem) -> None:
        """Replace item 0 (home), as ArduPilot keeps it in step with the home position."""
        self.items[0] = replace(home, seq=0)

    # ---- upload ---------------------------------------------------------------------------
    def on_count(self, count: int, mission_type: int, peer: tuple[int, int], now_us: int) -> list[Out]:
        """MISSION_COUNT: start an upload of `count` items (or clear, for 0)."""
        if mission_type != MISSION:
            return [ack(peer, R.MAV_MISSION_UNSUPPORTED, mission_type)]
        if count > MAX_ITEMS:
            return [ack(peer, R.MAV_MISSION_NO_SPACE)]
        if count <= 1:
            self._store([])
            return [ack(peer, R.MAV_MISSION_ACCEPTED)]
        self._upload = _Upload(count, peer, asked_us=now_us, progress_us=now_us)
        return [self._request(0)]

    def _request(self, seq: int) -> Out:
        assert self._upload is not None
        return Out("MISSION_REQUEST_INT", {"seq": seq, "mission_type": MISSION}, self._upload.peer)

    def on_item(self, item: MissionItem, mission_type: int, peer: tuple[int, int], now_us: int) -> list[Out]:
        """MISSION_ITEM_INT (or MISSION_ITEM) during an upload."""
        up = self._upload
        if mission_type != MISSION:
            return [ack(peer, R.MAV_MISSION_UNSUPPORTED, mission_type)]
        if up is None or peer != up.peer:
            return [ack(peer, R.MAV_MISSION_ERROR)] if up is None else []
        expected = len(up.items)
        if item.seq != expected:
            return []  # a duplicate or one ahead of its turn: the pending request stands (resent on timeout)
        result = check_item(item)
        if result != R.MAV_MISSION_ACCEPTED:
            self._upload = None
            return [ack(peer, result)]
        up.items.append(item)
        up.asked_us = up.progress_us = now_us
        if len(up.items) < up.count:
            return [self._request(len(up.items))]
        self._upload = None
        self._store(up.items[1:])
        return [ack(peer, R.MAV_MISSION_ACCEPTED)]

    def _store(self, items: list[MissionItem]) -> None:
        self.items = [self.items[0], *(replace(it, seq=k + 1) for k, it in enumerate(items))]
        self.current = 0
        self.version += 1

    def tick(self, now_us: int) -> list[Out]:
        """Resend the pending MISSION_REQUEST_INT, or cancel an upload that stalled."""
        up = self._upload
        if up is None:
            return []
        if now_us - up.progress_us > UPLOAD_TIMEOUT_US:
            self._upload = None
            return [ack(up.peer, R.MAV_MISSION_OPERATION_CANCELLED)]
        if now_us - up.asked_us >= RESEND_US:
            up.asked_us = now_us
            return [self._request(len(up.items))]
        return []

    @property
    def uploading(self) -> bool:
        """Whether an upload is in progress."""
        return self._upload is not None

    # ---- download, clear, current ---------------------------------------------------------
    def on_request_list(self, mission_type: int, peer: tuple[int, int]) -> list[Out]:
        """MISSION_REQUEST_LIST: the count (fence and rally lists are empty here, as before)."""
        count = self.count if mission_type == MISSION else 0
        return [Out("MISSION_COUNT", {"count": count, "mission_type": mission_type}, peer)]

    def on_request(self, seq: int, mission_type: int, peer: tuple[int, int], legacy: bool = False) -> list[Out]:
        """MISSION_REQUEST_INT (or legacy MISSION_REQUEST, answered with MISSION_ITEM): item `seq`."""
        if mission_type != MISSION:
            return [ack(peer, R.MAV_MISSION_UNSUPPORTED, mission_type)]
        if not 0 <= seq < self.count:
            return [ack(peer, R.MAV_MISSION_INVALID_SEQUENCE)]
        f = self.items[seq].fields(self.current)
        if legacy:
            f["x"], f["y"] = units.e7_to_deg(f["x"]), units.e7_to_deg(f["y"])
            return [Out("MISSION_ITEM", f, peer)]
        return [Out("MISSION_ITEM_INT", f, peer)]

    def on_clear_all(self, mission_type: int, peer: tuple[int, int]) -> list[Out]:
        """MISSION_CLEAR_ALL: forget every item but home."""
        if mission_type not in (MISSION, R.MAV_MISSION_TYPE_ALL):
            return [ack(peer, R.MAV_MISSION_UNSUPPORTED, mission_type)]
        self._upload = None
        self._store([])
        return [ack(peer, R.MAV_MISSION_ACCEPTED, mission_type)]

    def valid_current(self, seq: int) -> bool:
        """Whether `seq` can be made the current item (ArduPilot refuses home and out-of-range)."""
        return 1 <= seq < self.count
