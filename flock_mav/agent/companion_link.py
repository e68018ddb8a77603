"""The agent's link to its vehicle: one UDP socket connected to the vehicle, through the link-security layer.

`udpout:HOST:PORT` connects the socket to the vehicle's companion port, so the kernel drops every
datagram from any other source; `udpin:HOST:PORT` listens and connects to the first sender whose
frame passes the security layer. Every datagram is judged by flock_mav/protocol/link_security.py
(signature, the vehicle's system id) before it is decoded, and every frame sent is signed there
on a signed link. The object looks like a mavutil connection to the shell: `mav`, `recv_msg()`,
`port`, `close()`. Given the ids it `reads`, it decodes only those frames and counts the others by id
(`skipped`), undecoded (flock_mav/protocol/peek.py). The agent's swarm channel (telemetry
perception) uses it too, connected to the simulator's swarm port (or pairing with the first radio
that sends to a `udpin:` one).
"""

from __future__ import annotations

import contextlib
import socket
import time
from collections import deque
from collections.abc import Collection, Iterator, Mapping
from typing import Any

from flock_mav.errors import ParameterError
from flock_mav.protocol import codec
from flock_mav.protocol.dialect import mavlink
from flock_mav.protocol.link_security import COMPANION_LINK_ID, LinkSecurity, SysidPolicy
from flock_mav.protocol.peek import decode_wanted

SCHEMES = ("udpout", "udpin")
MAX_BATCH_BYTES = 1400
"""A batch of frames (`batch`) leaves in datagrams of at most this much (one Ethernet MTU, less headers)."""


def parse_address(connect: str, option: str = "--connect") -> tuple[str, str, int]:
    """(scheme, host, port) of `udpout:HOST:PORT` or `udpin:HOST:PORT`; ParameterError (naming `option`)
    otherwise."""
    scheme, _, rest = connect.partition(":")
    host, _, port = rest.rpartition(":")
    if scheme not in SCHEMES or not host or not port.isdigit() or not 0 <= int(port) < 65536:
        raise ParameterError(option, "with this link use udpout:HOST:PORT or udpin:HOST:PORT", connect)
    return scheme, host, int(port)


class CompanionLink:
    """A connected UDP socket to one vehicle, with its security (signing, accepted system id)."""

    def __init__(self, connect: str, source_system: int, source_component: int, key: bytes | None,
                 vehicle_sysid: int | None, link_id: int = COMPANION_LINK_ID, require_signed: bool = True,
                 reads: Collection[int] | None = None) -> None:
        """vehicle_sysid None: frames of any system id (the swarm channel: every neighbour's);
        require_signed False: sign what leaves but take unsigned frames (the radio's fixes are not signed);
        reads: the message ids to decode (None: all)."""
        scheme, host, port = parse_address(connect)
        policy = SysidPolicy(enforce=vehicle_sysid is not None, my_gcs=vehicle_sysid or 255, own_sysid=vehicle_sysid)
        self.security = LinkSecurity(key, link_id, policy, time.time, pin=True, max_peers=1,
                                     require_signed=require_signed)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setblocking(False)
        self.connected = scheme == "udpout"
        if self.connected:
            self.sock.connect((host, port))
        else:
            self.sock.bind((host, port))
        self.port = self.sock.fileno()
        self.mav = mavlink.MAVLink(self, srcSystem=source_system, srcComponent=source_component)
        self.mav.robust_parsing = True
        self._inbox: deque[Any] = deque()
        self.bad_frames = 0
        self._reads = None if reads is None else frozenset(reads)
        self._held: list[bytes] | None = None
        self.skipped: dict[int, int] = {}
        """Frames passed over undecoded, by message id."""

    def write(self, buf: bytes) -> None:
        """Send one packed frame (pymavlink's `mav.send` calls this), signed on a signed link; inside
        `batch`, held for the batch's datagram."""
        if not self.connected:
            return  # udpin: nobody paired yet, nobody to send to
        frame = self.security.outbound(bytes(buf))
        if self._held is not None:
            self._held.append(frame)
            return
        self._send(frame)

    def send(self, name: str, fields: Mapping[str, Any]) -> None:
        """Send message `name` as `mav.send(mav.<name>_encode(**fields))` would, byte for byte."""
        frame = self.pack(name, fields)
        if frame is not None:
            self.write(frame)

    def pack(self, name: str, fields: Mapping[str, Any]) -> bytes | None:
        """The frame of message `name` that `mav.send(mav.<name>_encode(**fields))` would write (the same
        struct, codec's framing, mav's sequence number and source ids, which it advances), without
        pymavlink's message object; a message with string fields is sent by pymavlink here (None)."""
        mav = self.mav
        msg = codec.spec(name)
        try:
            body = codec.struct_payload(msg, fields)
        except ValueError:
            mav.send(getattr(mav, name.lower() + "_encode")(**fields))
            return None
        frame = codec.frame(msg, body, mav.seq, mav.srcSystem, mav.srcComponent)
        mav.seq = (mav.seq + 1) % 256
        mav.total_packets_sent += 1
        mav.total_bytes_sent += len(frame)
        return frame

    def _send(self, data: bytes) -> None:
        with contextlib.suppress(OSError):  # the vehicle is not there (yet): UDP drops it, so do we
            self.sock.send(data)

    @contextlib.contextmanager
    def batch(self) -> Iterator[None]:
        """Frames written inside leave together, in order, in as few datagrams as MAX_BATCH_BYTES allows
        (an activation's answer: its setpoint first, then its beliefs): one wake-up of the vehicle."""
        self._held = []
        try:
            yield
        finally:
            held, self._held = self._held, None
            out = b""
            for frame in held:
                if out and len(out) + len(frame) > MAX_BATCH_BYTES:
                    self._send(out)
                    out = b""
                out += frame
            if out:
                self._send(out)

    def recv_msg(self) -> Any:
        """The next message that passed the security layer, or None if none is waiting."""
        while not self._inbox:
            try:
                data, source = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return None
            except OSError:
                return None  # an ICMP error (no vehicle there yet) surfaced on the socket
            verdict = self.security.inbound(data, None if self.connected else source)
            if not verdict.data:
                continue
            if not self.connected:
                self.sock.connect(source)  # paired: from now on the kernel drops every other sender
                self.connected = True
            self._inbox.extend(self.decode(verdict.data))
        return self._inbox.popleft()

    def decode(self, data: bytes) -> list[Any]:
        """The messages of frames that passed the security layer (only those it reads, if told), counting
        bad frames and those passed over."""
        if self._reads is None:
            msgs, bad = codec.decode_datagram(self.mav, data)
        else:
            msgs, bad, skipped = decode_wanted(self.mav, data, self._reads)
            for mid in skipped:
                self.skipped[mid] = self.skipped.get(mid, 0) + 1
        self.bad_frames += bad
        return msgs

    def close(self) -> None:
        """Close the socket."""
        self.sock.close()
