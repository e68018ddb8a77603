"""Which system a MAVLink frame is for: the target_system a router reads (as mavlink-router does).

A frame whose message has a `target_system` field is for that system (0: every system); a frame
whose message has none (HEARTBEAT, telemetry) is for every system. Sans-IO: bytes in, an id out.
"""

from __future__ import annotations

from functools import cache

from flock_mav.protocol import codec
from flock_mav.protocol.dialect import mavlink
from flock_mav.protocol.link_security import frame_ids

BROADCAST = 0
"""target_system 0: every system."""


@cache
def target_offset(msg_id: int) -> int | None:
    """Byte offset of `target_system` in the payload of message `msg_id` (None: it has no target)."""
    cls = mavlink.mavlink_map.get(msg_id)
    if cls is None or "target_system" not in cls.ordered_fieldnames:
        return None
    return int(codec.spec(cls.msgname).dtype.fields["target_system"][1])  # the wire layout's offset


def target_system(frame: bytes) -> int:
    """The system id `frame` is for: its target_system, or BROADCAST if its message has none.

    MAVLink 2 trims trailing zero bytes of a payload, so a target beyond the sent length is 0.
    """
    _, _, msg_id = frame_ids(frame)
    offset = target_offset(msg_id)
    if offset is None:
        return BROADCAST
    header = codec.HEADER_LEN_V2 if frame[0] == codec.STX_V2 else codec.HEADER_LEN_V1
    if offset >= frame[1]:
        return BROADCAST
    return frame[header + offset]
