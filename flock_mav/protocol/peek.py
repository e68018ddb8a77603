"""Decode only the messages a reader uses: each frame's message id is read from its header first.

A companion computer hears its autopilot's whole stream but reads a few of its messages; pymavlink's
decoder (CRC, unpacking, a message object) costs most of a frame's handling, so frames of other ids
are only counted, by id, never decoded; those it reads are light messages (light.py: the same field
values, unpacked by the dialect's struct), pymavlink's only for MAVLink 1 frames and messages with
string fields. Framing (where a frame starts and ends) is codec's.
"""

from __future__ import annotations

from collections.abc import Collection
from typing import Any

from flock_mav.protocol import codec, light
from flock_mav.protocol.dialect import mavlink


def msg_id(data: bytes, start: int) -> int:
    """The message id in the header of the frame that starts at `start` (MAVLink 2 or 1)."""
    if data[start] == codec.STX_V2:
        return data[start + 7] | data[start + 8] << 8 | data[start + 9] << 16
    return data[start + 5]


def decode_wanted(parser: Any, data: bytes, wanted: Collection[int]) -> tuple[list[Any], int, list[int]]:
    """Decode the frames of `data` whose message id is in `wanted`, as codec.decode_datagram does (light
    messages where light.kind has one); returns (messages, bad candidates among them, ids of the frames
    passed over undecoded)."""
    skipped: list[int] = []
    kind = light.kind

    def unwanted(data: bytes, start: int, total: int) -> object | None:
        mid = msg_id(data, start)
        if mid in wanted:
            k = kind(mid) if data[start] == codec.STX_V2 else None
            return None if k is None else light.decode_frame(data, start, total, k)
        skipped.append(mid)
        return codec.SKIP

    msgs, bad = codec.decode_datagram(parser, data, unwanted)
    return msgs, bad, skipped


def ids_of(names: Collection[str]) -> frozenset[int]:
    """The message ids of these message names (KeyError for a name the dialect lacks)."""
    return frozenset(codec.spec(n).msg_id for n in names)


def name_of(mid: int) -> str:
    """The dialect's name of message id `mid` (`UNKNOWN_<id>` if it has none)."""
    cls = mavlink.mavlink_map.get(mid)
    return cls.msgname if cls is not None else f"UNKNOWN_{mid}"
