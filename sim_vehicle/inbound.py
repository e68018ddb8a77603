"""Inbound datagrams decoded as `codec.decode_datagram` does, the setpoint messages without pymavlink.

A scripted swarm sends thousands of GUIDED setpoints a second; pymavlink's decoder (a CRC in Python, a
message object with a dozen bookkeeping attributes) costs most of their handling. The ids in FAST are
decoded here: the same checks in the same order (length from next_candidate, the CRC with the CRC
extra; a signature, if any, is the link's security's, as before), the payload padded to its full
length (MAVLink 2 cuts trailing zeros) and unpacked with the dialect's own struct into a light
message: a tuple subclass with the same field names and the getters the simulator reads. Every other
frame (other ids, MAVLink 1) goes to pymavlink, frame by frame, as before.
"""

from __future__ import annotations

from collections import namedtuple
from typing import Any

from fastcrc import crc16

from flock_mav.protocol import codec
from flock_mav.protocol.peek import msg_id

_mcrf4xx = crc16.mcrf4xx
_HEAD = codec.HEADER_LEN_V2
_TAIL = codec.CHECKSUM_LEN
_SIG = codec.SIGNATURE_LEN
_SRC = ("src_system", "src_component")
_new = tuple.__new__

FAST_NAMES = ("SET_POSITION_TARGET_LOCAL_NED", "SET_POSITION_TARGET_GLOBAL_INT")
"""The messages decoded here (what a swarm's agents send many of); the rest go to pymavlink."""


class _LightBase(tuple):
    """Getters of a pymavlink message that the simulator uses, on a tuple of (wire fields..., src ids)."""

    __slots__ = ()
    msgname = ""
    id = -1

    def get_type(self) -> str:
        """The message name, as pymavlink's get_type."""
        return self.msgname

    def get_msgId(self) -> int:
        """The message id."""
        return self.id

    def get_srcSystem(self) -> int:
        """The sender's system id (from the frame header)."""
        return self[-2]

    def get_srcComponent(self) -> int:
        """The sender's component id (from the frame header)."""
        return self[-1]


def _light_class(spec: codec.MessageSpec) -> type:
    fields = namedtuple(f"_{spec.name}", (*spec.wire_fields, *_SRC))
    cls = type(f"Light_{spec.name}", (fields, _LightBase), {"__slots__": (), "msgname": spec.name, "id": spec.msg_id})
    return cls


class _Fast:
    __slots__ = ("cls", "crc_extra", "size", "unpack")

    def __init__(self, spec: codec.MessageSpec) -> None:
        if any(spec.dtype[k].shape or spec.dtype[k].kind == "S" for k in spec.wire_fields):
            raise AssertionError(f"{spec.name}: arrays and strings are pymavlink's to decode")
        self.cls = _light_class(spec)
        self.crc_extra = spec.crc_extra_byte
        self.size = spec.size
        self.unpack = spec.struct.unpack


FAST: dict[int, _Fast] = {codec.spec(n).msg_id: _Fast(codec.spec(n)) for n in FAST_NAMES}
"""Message id -> how to decode it here."""
LIGHT_LOCAL_NED: type = FAST[codec.spec("SET_POSITION_TARGET_LOCAL_NED").msg_id].cls
"""The light SET_POSITION_TARGET_LOCAL_NED (what core.SimCore.receive_many takes in bulk)."""


def _fast(data: bytes, start: int, total: int) -> Any:
    """codec's frame hook: a FAST id's light message (BAD on a wrong CRC), None for pymavlink's frames."""
    fast = FAST.get(msg_id(data, start)) if data[start] == codec.STX_V2 else None  # MAVLink 1: pymavlink's
    if fast is None:
        return None
    end = start + total - (_SIG if data[start + 2] else 0)  # one past the CRC
    if _mcrf4xx(data[start + 1 : end - _TAIL] + fast.crc_extra) != data[end - 2] | data[end - 1] << 8:
        return codec.BAD
    body = data[start + _HEAD : end - _TAIL]
    size = fast.size
    if len(body) < size:
        body += bytes(size - len(body))
    elif len(body) > size:
        body = body[:size]
    return _new(fast.cls, (*fast.unpack(body), data[start + 5], data[start + 6]))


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
