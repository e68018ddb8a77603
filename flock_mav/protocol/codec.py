"""MAVLink 2 framing: fast encoding (one record or a numpy batch) and datagram decoding.

The wire layout of each message (field order, struct format, CRC extra) comes from the generated
dialect module, so this file holds no message definitions. Encoding here is about four times
faster than pymavlink's `pack` and gives byte-identical frames (tests check this), and `frame_rows`
frames thousands at once in numpy (the simulator's telemetry), byte for byte the same; decoding
delegates to pymavlink's `decode`, frame by frame, so one bad frame never hides the next.
"""

from __future__ import annotations

import re
import struct
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import cache
from typing import Any

import numpy as np
from fastcrc import crc16

from flock_mav.protocol.dialect import mavlink

_mcrf4xx = crc16.mcrf4xx
STX_V2 = 0xFD
STX_V1 = 0xFE
HEADER_LEN_V2 = 10
HEADER_LEN_V1 = 6
CHECKSUM_LEN = 2
SIGNATURE_LEN = 13
INCOMPAT_SIGNED = 0x01
MAX_PAYLOAD = 255
_HEADER_AFTER_STX = struct.Struct("<BBBBBBHB")
_CRC = struct.Struct("<H")
_NUMPY_CODE = {
    "B": "u1",
    "b": "i1",
    "H": "<u2",
    "h": "<i2",
    "I": "<u4",
    "i": "<i4",
    "Q": "<u8",
    "q": "<i8",
    "f": "<f4",
    "d": "<f8",
}
_TOKEN = re.compile(r"(\d*)([a-zA-Z])")


@dataclass(frozen=True)
class MessageSpec:
    """Wire layout of one message type: id, CRC extra, fields in wire order, struct and numpy dtype."""

    name: str
    msg_id: int
    crc_extra: int
    wire_fields: tuple[str, ...]
    element_counts: tuple[int, ...]
    """Per wire field, how many values it holds (an array's length; 1 for a scalar or a string)."""
    has_strings: bool
    """Whether a field is a string (char array): pymavlink encodes and trims those."""
    struct: struct.Struct
    dtype: np.dtype
    id_low: int
    id_high: int
    crc_extra_byte: bytes

    @property
    def size(self) -> int:
        """Untruncated payload length in bytes."""
        return self.struct.size


@cache
def spec(name: str) -> MessageSpec:
    """The layout of message `name` (e.g. "LOCAL_POSITION_NED"); KeyError for unknown names."""
    cls = mavlink.mavlink_map[getattr(mavlink, f"MAVLINK_MSG_ID_{name}")]
    fmt = cls.unpacker.format
    tokens = _TOKEN.findall(fmt.lstrip("<"))
    wire = tuple(cls.ordered_fieldnames)
    if len(tokens) != len(wire):
        raise AssertionError(f"{name}: cannot align {fmt} with {wire}")
    dtype_fields = []
    counts = []
    for field_name, (count, code) in zip(wire, tokens, strict=True):
        n = int(count) if count else 1
        counts.append(1 if code in ("s", "c") else n)
        if code in ("s", "c"):
            dtype_fields.append((field_name, f"S{n}"))
        elif n > 1:
            dtype_fields.append((field_name, _NUMPY_CODE[code], (n,)))
        else:
            dtype_fields.append((field_name, _NUMPY_CODE[code]))
    dtype = np.dtype(dtype_fields)
    if dtype.itemsize != cls.unpacker.size:
        raise AssertionError(f"{name}: dtype size {dtype.itemsize} != {cls.unpacker.size}")
    return MessageSpec(
        name=name,
        msg_id=cls.id,
        crc_extra=cls.crc_extra,
        wire_fields=wire,
        element_counts=tuple(counts),
        has_strings=any(code in ("s", "c") for _, code in tokens),
        struct=cls.unpacker,
        dtype=dtype,
        id_low=cls.id & 0xFFFF,
        id_high=cls.id >> 16,
        crc_extra_byte=bytes((cls.crc_extra,)),
    )


def frame(msg: MessageSpec, payload: bytes, seq: int, sysid: int, compid: int, incompat: int = 0) -> bytes:
    """One MAVLink 2 frame carrying `payload` (untruncated; trailing zeros are cut here). `incompat`
    INCOMPAT_SIGNED: the header says a signature follows (link_security.Signer.append adds it)."""
    body = payload.rstrip(b"\0") or b"\0"
    head_body = _HEADER_AFTER_STX.pack(len(body), incompat, 0, seq & 0xFF, sysid, compid, msg.id_low,
                                       msg.id_high) + body
    return b"\xfd" + head_body + _CRC.pack(_mcrf4xx(head_body + msg.crc_extra_byte))


def _crc_distance_table() -> np.ndarray:
    """D[d, b]: what byte b adds to a frame's CRC (X.25, as mcrf4xx) when it stands d bytes from the end
    of the checked bytes (d = 1: the last), the CRC being linear in the bytes for a fixed length."""
    rows = HEADER_LEN_V2 + MAX_PAYLOAD + 2
    table = np.zeros((rows, 256), dtype=np.uint16)
    byte = np.arange(256, dtype=np.uint16)  # the byte itself, then the zeros after it
    crc = np.zeros(256, dtype=np.uint16)  # from state 0: the linear part alone
    for d in range(1, rows):
        tmp = (byte ^ (crc & 0xFF)) & 0xFF
        tmp = (tmp ^ (tmp << 4)) & 0xFF
        crc = (crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)
        table[d] = crc
        byte = np.zeros(256, dtype=np.uint16)
    return table


_CRC_BY_DISTANCE = _crc_distance_table()


_CRC_OF_ZEROS = np.array([_mcrf4xx(bytes(m)) for m in range(len(_CRC_BY_DISTANCE))], dtype=np.uint16)
"""The CRC of m zero bytes (index m)."""


def _crc_step(crc: np.ndarray, byte: np.ndarray) -> np.ndarray:
    """One byte more into CRC states (X.25, as mcrf4xx), elementwise."""
    tmp = (byte ^ (crc & 0xFF)) & 0xFF
    tmp = (tmp ^ (tmp << 4)) & 0xFF
    return ((crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF


def _zeros_undone() -> tuple[np.ndarray, np.ndarray]:
    """U[z] undoes z zero bytes fed to a CRC state, as two tables (low byte, high byte) of 256 entries each:
    the step with a zero byte is linear and one to one, so its inverse is too."""
    states = np.arange(1 << 16, dtype=np.int64)
    undo = np.empty(1 << 16, dtype=np.int64)
    undo[_crc_step(states, np.zeros_like(states))] = states
    low, high = np.arange(256, dtype=np.int64), np.arange(256, dtype=np.int64) << 8
    lows, highs = [low], [high]
    for _ in range(MAX_PAYLOAD):
        low, high = undo[low], undo[high]
        lows.append(low)
        highs.append(high)
    return np.concatenate(lows).astype(np.uint16), np.concatenate(highs).astype(np.uint16)


_UNDO_LOW, _UNDO_HIGH = _zeros_undone()


def body_rows(msg: MessageSpec, records: np.ndarray, width: int | None = None) -> np.ndarray:
    """Untruncated payloads of `msg` records as rows of a uint8 array, zero-padded to `width` columns."""
    n = len(records)
    raw = np.ascontiguousarray(records, dtype=msg.dtype).view(np.uint8).reshape(n, msg.size)
    if width is None or width == msg.size:
        return raw
    out = np.zeros((n, width), dtype=np.uint8)
    out[:, : msg.size] = raw
    return out


def frame_rows(
    bodies: np.ndarray, msg_id: np.ndarray, crc_extra: np.ndarray, seq: np.ndarray, sysid: np.ndarray,
    compid: np.ndarray, incompat: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Many MAVLink 2 frames at once, byte for byte what `frame` makes of each: frame k is the first
    lengths[k] bytes of row k of the uint8 array returned; row k of `bodies` is its untruncated payload
    (zero-padded: messages of several types may share one call), the other arguments one per frame.

    The simulator's telemetry path: numpy over every vehicle and stream instead of one Python call per
    frame. Trailing zeros are cut by a search per row; the CRC, linear in the bytes for a given
    length, is the CRC of as many zeros plus one table entry per (byte, distance from the end), each
    column of bytes one numpy lookup.
    """
    n, width = bodies.shape
    # the cut: one past the last nonzero byte (at least one byte), by a reduction down the columns
    cols = bodies.T.copy()
    last = np.max((cols != 0) * np.arange(1, width + 1, dtype=np.uint8 if width < 255 else np.int64)[:, None],
                  axis=0)
    length = np.maximum(last, 1).astype(np.int64)
    rows = np.zeros((n, HEADER_LEN_V2 + width + CHECKSUM_LEN), dtype=np.uint8)
    rows[:, 0] = STX_V2
    rows[:, 1] = length
    rows[:, 2] = incompat
    rows[:, 4] = seq
    rows[:, 5] = sysid
    rows[:, 6] = compid
    msg_id = np.asarray(msg_id, dtype=np.int64)
    rows[:, 7] = msg_id & 0xFF
    rows[:, 8] = (msg_id >> 8) & 0xFF
    rows[:, 9] = msg_id >> 16
    rows[:, HEADER_LEN_V2 : HEADER_LEN_V2 + width] = bodies
    # the CRC state after the header and the whole zero-padded payload: a fixed length, so each column's
    # byte adds a table entry of its own distance from the end; then the padding zeros are undone (the
    # frame ends at its cut) and the CRC extra goes in
    checked = rows[:, 1 : HEADER_LEN_V2 + width].T.copy()
    total = len(checked)
    state = np.full(n, _CRC_OF_ZEROS[total], dtype=np.uint16)
    for c in range(total):
        state ^= np.take(_CRC_BY_DISTANCE[total - c], checked[c])
    pad = (width - length) * 256
    state = _UNDO_LOW[pad + (state & 0xFF)] ^ _UNDO_HIGH[pad + (state >> 8)]
    crc = _crc_step(state.astype(np.int64), np.asarray(crc_extra, dtype=np.int64))
    at = np.arange(n)
    rows[at, HEADER_LEN_V2 + length] = crc & 0xFF
    rows[at, HEADER_LEN_V2 + 1 + length] = crc >> 8
    return rows, length + HEADER_LEN_V2 + CHECKSUM_LEN


def payload(msg: MessageSpec, fields: Mapping[str, Any]) -> bytes:
    """The untruncated payload of `msg` from field values by name (missing fields are zero)."""
    rec = np.zeros(1, dtype=msg.dtype)
    for key, value in fields.items():
        if key not in msg.dtype.names:
            raise KeyError(f"{msg.name} has no field {key!r}")
        if isinstance(value, str):
            value = value.encode("utf-8")
        rec[key] = value
    return rec.tobytes()


def struct_payload(msg: MessageSpec, fields: Mapping[str, Any]) -> bytes:
    """The untruncated payload of `msg` from every field's value by name, packed as pymavlink packs it
    (the same struct over the values in wire order, array fields by their first elements): the bytes of
    pymavlink's `<name>_encode(**fields).pack` without its message object. Missing fields: KeyError;
    messages with string fields (pymavlink encodes them) are not packed here: ValueError."""
    return msg.struct.pack(*_flat(msg, fields))


def _flat(msg: MessageSpec, fields: Mapping[str, Any]) -> list[Any]:
    out: list[Any] = []
    if msg.has_strings:
        raise ValueError(f"{msg.name} has string fields: pymavlink packs those")
    for name, n in zip(msg.wire_fields, msg.element_counts, strict=True):
        if n == 1:
            out.append(fields[name])
        else:
            value = fields[name]
            out += [value[i] for i in range(n)]  # pymavlink indexes each element (a short list: IndexError)
    return out


def payloads(msg: MessageSpec, records: np.ndarray) -> list[bytes]:
    """Untruncated payloads of a structured array of `msg.dtype` records, one per record."""
    raw = np.ascontiguousarray(records, dtype=msg.dtype).tobytes()
    size = msg.size
    return [raw[j : j + size] for j in range(0, len(raw), size)]


class Channel:
    """One sender (sysid, compid) on one link: owns the link's sequence counter."""

    __slots__ = ("compid", "seq", "sysid")

    def __init__(self, sysid: int, compid: int) -> None:
        self.sysid = sysid
        self.compid = compid
        self.seq = 0

    def pack_payload(self, msg: MessageSpec, body: bytes) -> bytes:
        """Frame an untruncated payload and advance the sequence number."""
        out = frame(msg, body, self.seq, self.sysid, self.compid)
        self.seq = (self.seq + 1) & 0xFF
        return out

    def pack(self, name: str, **fields: Any) -> bytes:
        """Frame message `name` from field values by name."""
        msg = spec(name)
        return self.pack_payload(msg, payload(msg, fields))


def next_candidate(data: bytes, i: int = 0) -> tuple[int, int]:
    """(start, length) of the first plausible MAVLink frame at or after byte i, or (-1, 0).

    Plausible: a start byte, a header that fits, known incompatibility flags and a length that
    fits in `data`. Whether its CRC holds is for the decoder.
    """
    n = len(data)
    while i < n:
        b = data[i]
        if b == STX_V2:
            if i + HEADER_LEN_V2 + CHECKSUM_LEN > n:
                return -1, 0
            incompat = data[i + 2]
            total = HEADER_LEN_V2 + data[i + 1] + CHECKSUM_LEN + (SIGNATURE_LEN if incompat else 0)
            # unknown incompatibility flags: MAVLink 2 says drop the frame
            if not incompat & ~INCOMPAT_SIGNED and i + total <= n:
                return i, total
            i += 1
        elif b == STX_V1:
            if i + HEADER_LEN_V1 + CHECKSUM_LEN > n:
                return -1, 0
            total = HEADER_LEN_V1 + data[i + 1] + CHECKSUM_LEN
            if i + total <= n:
                return i, total
            i += 1
        else:
            j2 = data.find(b"\xfd", i + 1)
            j1 = data.find(b"\xfe", i + 1)
            i = min(j for j in (j1, j2, n) if j >= 0)
    return -1, 0


SKIP = object()
"""A frame hook's answer: pass this frame over undecoded (the scan goes on after it)."""
BAD = object()
"""A frame hook's answer: a bad candidate (counted; the scan resumes one byte after its start)."""
FrameHook = Callable[[bytes, int, int], Any]
"""first(data, start, total): a message, SKIP, BAD, or None for pymavlink to decode the frame."""


def decode_datagram(parser: Any, data: bytes, first: FrameHook | None = None) -> tuple[list[Any], int]:
    """Decode every valid frame of one datagram; returns (messages, number of bad candidates).

    A candidate with a wrong CRC or length is counted and the scan resumes one byte after its
    start, so a valid frame after garbage is still found. Messages of ids the dialect lacks are
    dropped silently. `first`, if given, sees each candidate before pymavlink does (a reader that
    skips ids it does not read, a decoder of its own for hot messages): see FrameHook.
    """
    out: list[Any] = []
    bad = 0
    data = bytes(data)
    i = 0
    while True:
        start, total = next_candidate(data, i)
        if start < 0:
            return out, bad
        msg = first(data, start, total) if first is not None else None
        if msg is None:
            try:
                msg = parser.decode(bytearray(data[start : start + total]))
            except Exception:
                msg = BAD
        if msg is BAD:
            bad += 1
            i = start + 1
            continue
        i = start + total
        if msg is not SKIP and not isinstance(msg, mavlink.MAVLink_unknown):
            out.append(msg)
