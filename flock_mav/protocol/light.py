"""Light messages: a frame unpacked by the dialect's own struct into a tuple, without pymavlink's decoder.

pymavlink's `decode` (its CRC in Python, the fields reordered, a message object with a dozen bookkeeping
attributes) costs tens of microseconds a frame; a companion that reads a few messages many times a
second needs only their fields. A light message holds the same field values pymavlink gives (the same
struct unpacks the same padded payload; array fields as lists, as pymavlink makes them) under the same
names, and the getters a reader uses (`get_type`, `get_srcSystem`, `get_srcComponent`, `get_msgId`).
Messages with string fields are left to pymavlink (it decodes and trims them).
"""

from __future__ import annotations

from collections import namedtuple
from collections.abc import Callable
from functools import cache
from typing import Any

from fastcrc import crc16

from flock_mav.protocol import codec

_mcrf4xx = crc16.mcrf4xx
_HEAD = codec.HEADER_LEN_V2
_SIG = codec.SIGNATURE_LEN
_new = tuple.__new__


class LightMessage(tuple):
    """Getters of a pymavlink message, on a tuple of (fields in wire order..., src system, src component)."""

    __slots__ = ()
    _msgname = ""  # underscored: a field may be called `id` (namedtuple fields never start with _)
    _msgid = -1

    def get_type(self) -> str:
        """The message name, as pymavlink's get_type."""
        return self._msgname

    def get_msgId(self) -> int:
        """The message id."""
        return self._msgid

    def get_srcSystem(self) -> int:
        """The sender's system id (from the frame header)."""
        return self[-2]

    def get_srcComponent(self) -> int:
        """The sender's component id (from the frame header)."""
        return self[-1]


class _Kind:
    """How to make one message's light message from its frame."""

    __slots__ = ("cls", "crc_extra", "make", "size")

    def __init__(self, spec: codec.MessageSpec) -> None:
        fields = namedtuple(f"_{spec.name}", (*spec.wire_fields, "src_system", "src_component"))  # type: ignore[misc]
        self.cls = type(f"Light_{spec.name}", (fields, LightMessage),
                        {"__slots__": (), "_msgname": spec.name, "_msgid": spec.msg_id})
        self.crc_extra = spec.crc_extra_byte
        self.size = spec.size
        self.make = _maker(self.cls, spec)


def _maker(cls: type, spec: codec.MessageSpec) -> Callable[[bytes, int, int], Any]:
    """payload (full length), src system, src component -> the light message."""
    unpack = spec.struct.unpack
    if not any(n > 1 for n in spec.element_counts):
        return lambda body, sysid, compid: _new(cls, (*unpack(body), sysid, compid))
    spans = []  # (start, end) in the flat tuple of each field; arrays become lists, as pymavlink's
    at = 0
    for n in spec.element_counts:
        spans.append((at, at + n, n > 1))
        at += n

    def make(body: bytes, sysid: int, compid: int) -> Any:
        t = unpack(body)
        return _new(cls, (*[list(t[a:b]) if arr else t[a] for a, b, arr in spans], sysid, compid))

    return make


@cache
def kind(msg_id: int) -> _Kind | None:
    """How to decode message `msg_id` lightly, or None (not in the dialect, or it has string fields)."""
    from flock_mav.protocol.dialect import mavlink

    cls = mavlink.mavlink_map.get(msg_id)
    if cls is None:
        return None
    spec = codec.spec(cls.msgname)
    if spec.has_strings:
        return None
    return _Kind(spec)


def decode_frame(data: bytes, start: int, total: int, k: _Kind) -> Any:
    """The light message of the MAVLink 2 frame data[start:start + total] (as codec.next_candidate found it),
    or codec.BAD when its CRC (with the CRC extra) does not hold, as pymavlink would refuse it."""
    end = start + total - (_SIG if data[start + 2] & codec.INCOMPAT_SIGNED else 0)  # one past the CRC
    if _mcrf4xx(data[start + 1 : end - 2] + k.crc_extra) != data[end - 2] | data[end - 1] << 8:
        return codec.BAD
    body = data[start + _HEAD : end - 2]
    size = k.size
    if len(body) < size:
        body += bytes(size - len(body))
    elif len(body) > size:
        body = body[:size]
    return k.make(body, data[start + 5], data[start + 6])
