"""Inbound datagrams decoded as `codec.decode_datagram` does, the setpoint messages without pymavlink.

A scripted swarm sends thousands of GUIDED setpoints a second; pymavlink's decoder (a CRC in Python, a
message object with a dozen bookkeeping attributes) costs most of their handling. The ids in FAST are
decoded here: the same checks in the same order (length from next_candidate, the CRC with the CRC
extra; a signature, if any, is the link's security's, as before), the payload padded to its full
length (MAVLink 2 cuts trailing zeros) and unpacked with the dialect's own struct into a light
message (flock_mav.protocol.light, as the agent reads its messages): a tuple with the same field
names and pymavlink's getters. Every other frame (other ids, MAVLink 1) goes to pymavlink, frame by
frame, as before.
"""

from __future__ import annotations

from typing import Any

from flock_mav.protocol import codec, light
from flock_mav.protocol.peek import msg_id

_HEAD = codec.HEADER_LEN_V2
_TAIL = codec.CHECKSUM_LEN

FAST_NAMES = ("SET_POSITION_TARGET_LOCAL_NED", "SET_POSITION_TARGET_GLOBAL_INT")
"""The messages decoded here (what a swarm's agents send many of); the rest go to pymavlink."""


def _kind(name: str) -> Any:
    k = light.kind(codec.spec(name).msg_id)
    if k is None:
        raise AssertionError(f"{name}: string fields are pymavlink's to decode")
    return k


FAST = {codec.spec(n).msg_id: _kind(n) for n in FAST_NAMES}
"""Message id -> how to decode it lightly (flock_mav.protocol.light)."""
LIGHT_LOCAL_NED: type = FAST[codec.spec("SET_POSITION_TARGET_LOCAL_NED").msg_id].cls
"""The light SET_POSITION_TARGET_LOCAL_NED (what core.SimCore.receive_many takes in bulk)."""


def _fast(data: bytes, start: int, total: int) -> Any:
    """codec's frame hook: a FAST id's light message (BAD on a wrong CRC), None for pymavlink's frames."""
    k = FAST.get(msg_id(data, start)) if data[start] == codec.STX_V2 else None  # MAVLink 1: pymavlink's
    return None if k is None else light.decode_frame(data, start, total, k)


def decode_datagram(parser: Any, data: bytes) -> tuple[list[Any], int]:
    """Every valid frame of one datagram, as codec.decode_datagram (same messages, same bad count); the
    FAST ids as light messages, the others decoded by `parser`."""
    if len(data) > _HEAD and len(data) == _HEAD + data[1] + _TAIL and data[0] == codec.STX_V2 and not data[2]:
        # exactly one unsigned MAVLink 2 frame (what a setpoint datagram is): the scan would find it first,
        # then nothing after it; a CRC that fails takes the scan's path (it looks for frames inside)
        msg = _fast(data, 0, len(data))
        if msg is not None and msg is not codec.BAD:
            return [msg], 0
    return codec.decode_datagram(parser, data, _fast)
