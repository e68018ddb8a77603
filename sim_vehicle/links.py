"""A vehicle's MAVLink links: UDP endpoints, the chain of fault wrappers on top, and the port the core uses.

Outbound: the core hands a payload to its LinkPort, which frames it (the link's own sequence
numbers), signs it on a signed link, and passes it down the chain of wrappers (faults.py) to the
endpoint; telemetry comes already framed in bulk (telemetry.TelemetrySender: `send_joined`,
`send_framed`), and a link nobody hears is not sent any. A vehicle's KeyStore changes its links'
key on SETUP_SIGNING and keeps the key in the vehicle's storage. Inbound: each datagram is first
judged by the link's security (flock_mav/protocol/link_security.py: signature, accepted system
ids, pairing), then goes up the chain before it is decoded. A UDP endpoint streams to the peers
its security paired (senders of valid frames from accepted ids, never of noise), plus any
ground-station out (gcs_out.py: one socket shared by every vehicle, `--out udp:HOST:PORT`).
"""

from __future__ import annotations

import errno
import socket
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Protocol

import numpy as np

from flock_mav.errors import FlockMavError
from flock_mav.protocol import codec
from flock_mav.protocol.dialect import mavlink
from flock_mav.protocol.link_security import (
    LinkSecurity,
    StoredKey,
    SysidPolicy,
    frame_ids,
    load_stored_key,
    save_stored_key,
    split_frames,
)
from flock_mav.protocol.tlog import TlogWriter
from sim_vehicle.core import TELEMETRY

_COMMAND_ACK = codec.spec("COMMAND_ACK")
SIGNER_CLOCK_EVERY = 16
"""A vehicle link's signer reads the wall clock once per 16 frames (links send 20 or more a second)."""


class PortInUseError(FlockMavError):
    """A port the simulator needs is taken (or not allowed); the message names it."""


class Tap:
    """Records frames of a link into a tlog as they pass (one write per datagram: on disk at once),
    stamped with the sim clock as Unix time."""

    def __init__(self, writer: TlogWriter, unix_us: Callable[[], int]) -> None:
        self.writer = writer
        self.unix_us = unix_us

    def add(self, frame: bytes) -> None:
        """Record one frame."""
        self.writer.write(self.unix_us(), (frame,))

    def add_datagram(self, datagram: bytes) -> None:
        """Record every plausible frame of a datagram."""
        frames = []
        start = 0
        while True:
            s, total = codec.next_candidate(datagram, start)
            if s < 0:
                break
            frames.append(datagram[s : s + total])
            start = s + total
        self.writer.write(self.unix_us(), frames)


class Link(Protocol):
    """One layer of a link: the endpoint at the bottom, fault wrappers above it."""

    def send(self, kind: int, frame: bytes, now_us: int) -> None:
        """Send one frame down toward the network."""

    def deliver(self, datagram: bytes, now_us: int) -> list[bytes]:
        """A datagram came up from the network: what of it reaches the vehicle now."""

    def poll(self, now_us: int) -> list[bytes]:
        """Release held traffic due by now_us: sends it, returns inbound datagrams now due."""

    def open_for(self, kind: int) -> bool:
        """Whether a frame of `kind` sent now would reach a receiver."""


def bind_or_explain(sock: socket.socket, bind: str, port: int, what: str) -> None:
    """Bind `sock`, or close it and raise PortInUseError naming the protocol, port and purpose."""
    proto = "TCP" if sock.type == socket.SOCK_STREAM else "UDP"
    try:
        sock.bind((bind, port))
    except OSError as exc:
        sock.close()
        if exc.errno in (errno.EADDRINUSE, errno.EACCES):
            raise PortInUseError(f"{proto} port {port} ({what}) on {bind} is in use or not allowed: "
                                 f"{exc.strerror}") from None
        raise PortInUseError(f"cannot bind {proto} {bind}:{port} ({what}): {exc.strerror}") from None


class Out(Protocol):
    """A fixed destination that also gets every frame of a link (gcs_out.GcsOut)."""

    def send(self, frame: bytes) -> None:
        """Send one datagram."""


class UdpEndpoint:
    """A bound, non-blocking UDP socket that streams to its peers (learned) and outs (fixed)."""

    def __init__(self, bind: str, port: int, what: str, outs: Sequence[Out] = ()) -> None:
        self.what = what
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        bind_or_explain(self.sock, bind, port, what)
        self.sock.setblocking(False)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 20)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self.port = self.sock.getsockname()[1]
        self.peers: list[tuple[str, int]] = []
        """Who it streams to: set by the link's security (link_security.LinkSecurity.peer_list)."""
        self.outs = list(outs)
        self.tap: Tap | None = None
        self.sent = 0
        self.dropped = 0

    def send(self, kind: int, frame: bytes, now_us: int) -> None:
        if self.tap is not None:
            self.tap.add_datagram(frame)
        for addr in self.peers or ():
            self._sendto(frame, addr)
        for out in self.outs:
            out.send(frame)

    def sendto(self, frame: bytes, addr: tuple[str, int]) -> None:
        """Send one datagram to one address (an answer to a sender that is no peer)."""
        if self.tap is not None:
            self.tap.add_datagram(frame)
        self._sendto(frame, addr)

    def _sendto(self, frame: bytes, addr: tuple[str, int]) -> None:
        try:
            self.sock.sendto(frame, addr)
            self.sent += 1
        except OSError:
            self.dropped += 1  # full buffer or unreachable peer: UDP drops it, so do we

    def deliver(self, datagram: bytes, now_us: int) -> list[bytes]:
        return [datagram]

    def poll(self, now_us: int) -> list[bytes]:
        return []

    def open_for(self, kind: int) -> bool:
        return bool(self.peers or self.outs)

    def close(self) -> None:
        self.sock.close()


class SinkEndpoint:
    """A link that encodes and counts but sends nothing (benchmarks); it counts as a listener unless told not to."""

    def __init__(self) -> None:
        self.sent = 0
        self.bytes = 0
        self.port = 0
        self.peers: list[tuple[str, int]] = []
        self.tap: Tap | None = None
        self.listener = True
        """False: a link with no peer (benchmarks: what skipping unheard links saves)."""

    def send(self, kind: int, frame: bytes, now_us: int) -> None:
        if self.tap is not None:
            self.tap.add_datagram(frame)
        self.sent += 1
        self.bytes += len(frame)

    def deliver(self, datagram: bytes, now_us: int) -> list[bytes]:
        return [datagram]

    def poll(self, now_us: int) -> list[bytes]:
        return []

    def open_for(self, kind: int) -> bool:
        return self.listener

    def close(self) -> None:
        pass


def security_for(signing_key: bytes | None, unsigned_ground: bool, policy: SysidPolicy, link: int,
                 clock_s: Callable[[], float]) -> LinkSecurity:
    """The security of one vehicle link: signed with `signing_key` (the ground link unsigned but pinned
    to one station if `unsigned_ground`), taking frames from the ids `policy` accepts."""
    from sim_vehicle.telemetry import LINK_GROUND

    ground = link == LINK_GROUND
    key = None if ground and unsigned_ground else signing_key
    return LinkSecurity(key, link, policy, clock_s, pin=ground and unsigned_ground and signing_key is not None,
                        clock_every=SIGNER_CLOCK_EVERY)


UNHEARD, PLAIN, SIGNED = 0, 1, 2
"""LinkPort.telemetry_mode: nobody listens, unsigned, signed."""


class SharedSeqChannel(codec.Channel):
    """A Channel whose sequence number is an element of a shared array, so that numpy can number the
    frames of every link at once (telemetry.TelemetrySender) while replies still go one by one."""

    __slots__ = ("_at", "_seqs")

    def __init__(self, sysid: int, compid: int, seqs: np.ndarray, at: int) -> None:
        self._seqs = seqs
        self._at = at
        self.sysid = sysid
        self.compid = compid

    @property  # type: ignore[override]
    def seq(self) -> int:
        return int(self._seqs[self._at])

    @seq.setter
    def seq(self, value: int) -> None:
        self._seqs[self._at] = value


BUNDLE_BYTES = 1200
"""Telemetry frames due together go out as one datagram up to this size (MAVLink over UDP allows
several frames per datagram; MAVSDK, MAVProxy and pymavlink read them all)."""


class LinkPort:
    """The core's Port for one (vehicle, link): frames payloads and sends them through the chain.

    Telemetry is bundled: frames accumulate until `flush()` (the core calls it after each frame)
    and leave as one datagram. Replies leave at once, one frame per datagram; the parts of one
    snapshot leave at once too, packed several to a datagram (`send_all`).
    """

    def __init__(
        self, endpoint: UdpEndpoint | SinkEndpoint, channel: codec.Channel, clock_us: Callable[[], int],
        security: LinkSecurity | None = None,
    ) -> None:
        self.endpoint = endpoint
        self.channel = channel
        self.clock_us = clock_us
        self.security = security
        """The link's signing, accepted ids and pairing (None: the swarm radio's ports, which have none)."""
        self._signer = security.signer if security is not None else None
        self.top: Link = endpoint
        self._bundle: list[bytes] = []
        self._bundle_bytes = 0
        self.frames = 0
        """Frames encoded on this link (whatever the faults then did to them)."""

    def wrap(self, make: Callable[[Link], Link]) -> Link:
        """Put a wrapper on top of the chain; returns it."""
        self.top = make(self.top)
        return self.top

    def unwrap(self, kind: type) -> None:
        """Remove every wrapper of type `kind` from the chain."""
        layers: list[Link] = []
        node = self.top
        while node is not self.endpoint:
            layers.append(node)
            node = node.inner  # type: ignore[attr-defined]
        top: Link = self.endpoint
        for layer in reversed(layers):
            if not isinstance(layer, kind):
                layer.inner = top  # type: ignore[attr-defined]
                top = layer
        self.top = top

    def layers(self) -> list[Link]:
        """The wrappers from the top down (the endpoint excluded)."""
        out = []
        node = self.top
        while node is not self.endpoint:
            out.append(node)
            node = node.inner  # type: ignore[attr-defined]
        return out

    def _frame(self, spec: codec.MessageSpec, payload: bytes) -> bytes:
        """One MAVLink frame on this link's channel (its next sequence number)."""
        ch = self.channel
        ch.seq = (ch.seq + 1) & 0xFF
        self.frames += 1
        signer = self._signer
        if signer is None:
            return codec.frame(spec, payload, (ch.seq - 1) & 0xFF, ch.sysid, ch.compid)
        self.security.counters.signed_out += 1  # type: ignore[union-attr]
        return signer.append(codec.frame(spec, payload, (ch.seq - 1) & 0xFF, ch.sysid, ch.compid,
                                         codec.INCOMPAT_SIGNED))

    def send(self, kind: int, spec: codec.MessageSpec, payload: bytes) -> None:
        frame = self._frame(spec, payload)
        if kind == TELEMETRY:
            self._bundle.append(frame)
            self._bundle_bytes += len(frame)
            if self._bundle_bytes >= BUNDLE_BYTES:
                self.flush()
        else:
            self.top.send(kind, frame, self.clock_us())

    def send_all(self, kind: int, spec: codec.MessageSpec, payloads: Sequence[bytes]) -> None:
        """Send messages of one kind at once, packed several frames to a datagram up to BUNDLE_BYTES
        (a whole snapshot in one or a few datagrams instead of one per part)."""
        batch: list[bytes] = []
        size = 0
        for payload in payloads:
            frame = self._frame(spec, payload)
            if batch and size + len(frame) > BUNDLE_BYTES:
                self.top.send(kind, b"".join(batch), self.clock_us())
                batch, size = [], 0
            batch.append(frame)
            size += len(frame)
        if batch:
            self.top.send(kind, b"".join(batch), self.clock_us())

    @property
    def signs(self) -> bool:
        """Whether what this port sends is signed."""
        return self._signer is not None

    def telemetry_mode(self) -> int:
        """How telemetry sent now leaves: UNHEARD (nobody could get it: no peer or out, no tlog, no fault
        wrapper, which may hold it or draw on its random numbers; so it need not be encoded), PLAIN or SIGNED."""
        ep = self.endpoint
        if self.top is ep and ep.tap is None and not ep.open_for(TELEMETRY):
            return UNHEARD
        return PLAIN if self._signer is None else SIGNED

    def set_key(self, key: bytes | None, timestamp: int = 0) -> None:
        """Sign and verify with `key` from now on (None: unsigned): SETUP_SIGNING (KeyStore)."""
        assert self.security is not None, "the swarm radio's ports have no security to re-key"
        self.security.set_key(key, timestamp)
        self._signer = self.security.signer

    def share_seq(self, seqs: np.ndarray, at: int) -> None:
        """Keep this link's sequence number in seqs[at] from now on (the bulk telemetry sender's array)."""
        ch = self.channel
        self.channel = SharedSeqChannel(ch.sysid, ch.compid, seqs, at)

    def send_joined(self, data: bytes, count: int) -> None:
        """Telemetry framed elsewhere (telemetry.TelemetrySender): `count` unsigned frames of this port's
        channel joined, sent as send() and flush() would have sent them one by one."""
        if self._bundle or len(data) >= BUNDLE_BYTES:
            frames = []
            start = 0
            for _ in range(count):
                s, total = codec.next_candidate(data, start)
                frames.append(data[s : s + total])
                start = s + total
            self._queue(frames)
            return
        self.frames += count
        self.top.send(TELEMETRY, data, self.clock_us())

    def send_framed(self, frames: Sequence[bytes]) -> None:
        """Telemetry framed elsewhere with the signed flag set: signed here, in order, then sent as
        send() and flush() would have sent it."""
        signer = self._signer
        assert signer is not None and self.security is not None
        self.security.counters.signed_out += len(frames)
        if self._bundle or sum(map(len, frames)) + codec.SIGNATURE_LEN * len(frames) >= BUNDLE_BYTES:
            self._queue(signer.append_all(frames))
            return
        self.frames += len(frames)
        self.top.send(TELEMETRY, b"".join(signer.append_all(frames)), self.clock_us())

    def _queue(self, frames: Sequence[bytes]) -> None:
        for frame in frames:
            self.frames += 1
            self._bundle.append(frame)
            self._bundle_bytes += len(frame)
            if self._bundle_bytes >= BUNDLE_BYTES:
                self.flush()
        self.flush()

    def flush(self) -> None:
        """Send the bundled telemetry as one datagram."""
        if self._bundle:
            data = b"".join(self._bundle)
            self._bundle.clear()
            self._bundle_bytes = 0
            self.top.send(TELEMETRY, data, self.clock_us())

    def accepts(self, kind: int) -> bool:
        return self.top.open_for(kind)

    def deliver(self, datagram: bytes, source: tuple[str, int] | None = None) -> list[bytes]:
        """Inbound datagram from `source` -> datagrams the vehicle receives now.

        Its security judges it first: only the frames that pass go on (up the fault chain), the link's
        peers become those it paired, and a stranger's command is answered COMMAND_ACK DENIED.
        """
        sec = self.security
        if sec is not None:
            verdict = sec.inbound(datagram, source)
            if isinstance(self.endpoint, UdpEndpoint):
                self.endpoint.peers = sec.peer_list()
            for frame in verdict.denied:
                self._deny(frame, self._reply_to(source))
            if not verdict.data:
                return []
            datagram = verdict.data
        out = self.top.deliver(datagram, self.clock_us())
        self._tap_in(out)
        return out

    def deliver_from(self, datagram: bytes, security: LinkSecurity, reply: Callable[[bytes], None]) -> list[bytes]:
        """Inbound frames for this vehicle from a ground-station out (gcs_out.py) -> datagrams it receives now.

        Judged by `security` (the out's judge for this vehicle), never paired with this link's own
        peers; a refused command is answered through `reply` (the out's socket). The out is unsigned, so
        on a signed link its SETUP_SIGNING is refused as unsigned (it would set or drop the link's key).
        """
        verdict = security.inbound(datagram, None)
        data = verdict.data
        if data and self.security is not None and self.security.signed:
            frames = split_frames(data)
            kept = [f for f in frames if frame_ids(f)[2] != mavlink.MAVLINK_MSG_ID_SETUP_SIGNING]
            for _ in range(len(frames) - len(kept)):
                security.counters.refuse("unsigned")
            data = b"".join(kept)
        tap = self.endpoint.tap

        def answer(ack: bytes) -> None:
            if tap is not None:
                tap.add_datagram(ack)
            reply(ack)

        for frame in verdict.denied:
            self._deny(frame, answer)
        if not data:
            return []
        out = self.top.deliver(data, self.clock_us())
        self._tap_in(out)
        return out

    def _reply_to(self, source: tuple[str, int] | None) -> Callable[[bytes], None] | None:
        endpoint = self.endpoint
        if source is None or not isinstance(endpoint, UdpEndpoint):
            return None
        return lambda ack: endpoint.sendto(ack, source)

    def _deny(self, frame: bytes, reply: Callable[[bytes], None] | None) -> None:
        """Answer a command refused for its sender's system id (every command gets one COMMAND_ACK)."""
        sysid, compid, msg_id = frame[5], frame[6], frame[7] | frame[8] << 8 | frame[9] << 16
        spec = codec.spec("COMMAND_LONG" if msg_id == mavlink.MAVLINK_MSG_ID_COMMAND_LONG else "COMMAND_INT")
        body = frame[codec.HEADER_LEN_V2:codec.HEADER_LEN_V2 + frame[1]].ljust(spec.size, b"\0")
        fields = dict(zip(spec.wire_fields, spec.struct.unpack(body), strict=True))
        from sim_vehicle.faults import Silenced

        if fields["target_system"] not in (0, self.channel.sysid) or any(
                isinstance(layer, Silenced) for layer in self.layers()):
            return  # not ours to answer, or the vehicle is silent (crashed)
        ack = self._frame(_COMMAND_ACK, codec.payload(_COMMAND_ACK, {
            "command": fields["command"], "result": mavlink.MAV_RESULT_DENIED,
            "target_system": sysid, "target_component": compid}))
        if reply is not None:
            reply(ack)

    def poll(self) -> list[bytes]:
        """Release held traffic; returns inbound datagrams due now."""
        out = self.top.poll(self.clock_us())
        self._tap_in(out)
        return out

    def _tap_in(self, datagrams: list[bytes]) -> None:
        tap = self.endpoint.tap
        if tap is not None:
            for d in datagrams:
                tap.add_datagram(d)


def stored_key_path(storage: Path, index: int) -> Path:
    """Where vehicle `index` keeps a key set by SETUP_SIGNING, in the vehicles' storage folder."""
    return storage / f"signing-vehicle{index:03d}.key"


class KeyStore:
    """One vehicle's signing key storage, as ArduPilot's (GCS_Signing): a key set by SETUP_SIGNING goes to
    every link of the vehicle at once and into storage (a file, owner-only), and a stored key is the
    one the vehicle starts with. The all-zero key with timestamp 0 turns signing off.

    A ground link left unsigned for MAVSDK (`unsigned_ground`) stays unsigned whatever the key.
    """

    def __init__(self, ports: Sequence[LinkPort], path: Path | None, unsigned_ground: bool = False) -> None:
        from sim_vehicle.telemetry import LINK_GROUND

        self.path = path
        """The storage file (None: no storage; a key set then lasts as long as the process)."""
        self.ports = list(ports)
        self._keyed = [p for link, p in enumerate(self.ports) if not (unsigned_ground and link == LINK_GROUND)]

    def link_signed(self, link: int) -> bool:
        """Whether frames on `link` must be signed (so one that reached the vehicle was verified)."""
        sec = self.ports[link].security
        return sec is not None and sec.signed

    def signing(self) -> bool:
        """Whether any link of the vehicle requires signatures."""
        return any(self.link_signed(link) for link in range(len(self.ports)))

    def load(self) -> StoredKey | None:
        """Start with the stored key, if storage holds one (KeyFileError if it is unreadable or exposed)."""
        if self.path is None:
            return None
        key = load_stored_key(self.path)
        if key is not None:
            self._apply(key)
        return key

    def setup(self, key: StoredKey) -> bool:
        """Apply a SETUP_SIGNING key to every link now and store it; False if there is no storage (or it
        failed: OSError is left to the caller, the key not applied)."""
        stored = False
        if self.path is not None:
            save_stored_key(self.path, key)
            stored = True
        self._apply(key)
        return stored

    def _apply(self, key: StoredKey) -> None:
        for port in self._keyed:
            port.set_key(None if key.disables else key.secret, key.timestamp)
