"""MAVLink 2 link security, sans-IO: signing, accepted system ids and peer pairing, with counters.

The one layer every link the project controls goes through (the simulator's vehicle links and the
agent's companion link): it is handed raw datagrams with their source address and says which frames
pass; it signs what leaves; it counts what it refused and why. Nothing above it re-checks.

Wire format (mavlink.io "Message Signing"; pymavlink, MAVProxy and ArduPilot use the same): the
incompatibility flag 0x01 is set, and 13 bytes follow the CRC: link id (1), timestamp (6, little
endian, units of 10 us since 2015-01-01 00:00 UTC, strictly increasing per sender stream) and the
first 6 bytes of SHA-256(secret key (32) + header + payload + CRC + link id + timestamp).
The secret key is SHA-256 of a passphrase, as MAVProxy's `signing setup PASSPHRASE` makes it.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import secrets
import stat
import struct
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

from fastcrc import crc16

from flock_mav.errors import FlockMavError
from flock_mav.protocol import codec
from flock_mav.protocol.dialect import mavlink

SECRET_LEN = 32
SIGNATURE_LEN = codec.SIGNATURE_LEN
EPOCH_2015_UNIX_S = 1_420_070_400
TIMESTAMP_PER_S = 100_000
"""Signing timestamps count 10 us units."""
NEW_STREAM_WINDOW = 60 * TIMESTAMP_PER_S
"""A stream never heard before is accepted if its timestamp is at most one minute behind ours (as
ArduPilot and pymavlink)."""
UNSIGNED_ALLOWED = frozenset({mavlink.MAVLINK_MSG_ID_RADIO_STATUS, 166})
"""Unsigned messages a signed link still takes (ArduPilot's and MAVProxy's choice: a radio's own,
RADIO_STATUS and ardupilotmega's RADIO, 166)."""
GROUND_LINK_ID, COMPANION_LINK_ID, SWARM_LINK_ID = 0, 1, 2
"""Signing link ids of a vehicle's links (ground and companion: the simulator's link indexes too)."""
MAX_PEERS = 8
PEER_SILENCE_S = 5.0
"""A pinned link (one paired station) may pair anew after this long without a frame from its peer."""
COMMANDS = frozenset({mavlink.MAVLINK_MSG_ID_COMMAND_LONG, mavlink.MAVLINK_MSG_ID_COMMAND_INT})

CAUSES = ("malformed", "unknown_message", "unsigned", "bad_signature", "replayed", "stale", "sysid", "unpaired")
"""Why a frame is refused: bad CRC or length; an id the dialect lacks; unsigned on a signed link;
a signature that does not verify; a timestamp not newer than the last of its stream; a new stream
more than a minute old; a system id not accepted (SYSID_ENFORCE); an address other than the paired
station's."""

_mcrf4xx = crc16.mcrf4xx
_TS = struct.Struct("<Q")
_CRC = struct.Struct("<H")
Address = tuple[str, int]


class KeyFileError(FlockMavError):
    """A signing key file that is missing, empty, not text or readable by others; the message says which."""


def key_from_passphrase(passphrase: str) -> bytes:
    """The 32-byte secret key of a passphrase: SHA-256 of its ASCII bytes (MAVProxy's convention)."""
    try:
        raw = passphrase.encode("ascii")
    except UnicodeEncodeError:
        raise KeyFileError("a signing passphrase must be ASCII (MAVProxy hashes its ASCII bytes)") from None
    if not raw:
        raise KeyFileError("a signing passphrase must not be empty")
    return hashlib.sha256(raw).digest()


def read_secret(path: str | Path, what: str = "signing key") -> str:
    """The one ASCII line of a secret file (a key's passphrase, a token); refused if others may use the file."""
    p = Path(path)
    try:
        mode = p.stat().st_mode
        text = p.read_bytes()
    except OSError as exc:
        raise KeyFileError(f"{what} {p}: cannot read it: {exc.strerror}") from None
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise KeyFileError(f"{what} {p}: readable or writable by others (mode {stat.S_IMODE(mode):04o}); "
                           "chmod 600 it")
    try:
        secret = text.decode("ascii").strip()
    except UnicodeDecodeError:
        raise KeyFileError(f"{what} {p}: not ASCII text") from None
    if not secret or "\n" in secret:
        raise KeyFileError(f"{what} {p}: must hold one non-empty line")
    return secret


def read_key(path: str | Path) -> bytes:
    """The secret key in a key file (one passphrase line); refused if others may read or write the file."""
    return key_from_passphrase(read_secret(path))


def write_key(path: str | Path) -> Path:
    """Make a new secret file (a random 64-hex-digit line: a key's passphrase or a control token),
    owner-only from its creation; refuses to overwrite."""
    p = Path(path)
    fd = os.open(p, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w", encoding="ascii") as f:
        f.write(secrets.token_hex(32) + "\n")
    return p


@dataclass(frozen=True)
class StoredKey:
    """A vehicle's signing key as its storage keeps it (ArduPilot's SigningKey): the secret and the
    timestamp it came with. An all-zero secret with timestamp 0 means signing off."""

    secret: bytes = field(repr=False)
    timestamp: int

    @property
    def disables(self) -> bool:
        """Whether this is the all-zero key with timestamp 0 (SETUP_SIGNING's "signing off")."""
        return self.timestamp == 0 and not any(self.secret)


def save_stored_key(path: str | Path, key: StoredKey) -> Path:
    """Write a vehicle's stored key (one line: secret in hex, timestamp), owner-only from its creation,
    replacing any earlier one whole (a crash leaves the old or the new, never half)."""
    p = Path(path)
    tmp = p.with_name(p.name + ".tmp")
    with contextlib.suppress(FileNotFoundError):
        tmp.unlink()
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w", encoding="ascii") as f:
        f.write(f"{key.secret.hex()} {key.timestamp}\n")
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, p)
    return p


def load_stored_key(path: str | Path) -> StoredKey | None:
    """A vehicle's stored key, or None if it has none; KeyFileError if the file is readable by others
    or not what save_stored_key writes."""
    p = Path(path)
    if not p.exists():
        return None
    line = read_secret(p, "stored signing key")
    parts = line.split()
    try:
        secret, timestamp = bytes.fromhex(parts[0]), int(parts[1])
    except (ValueError, IndexError):
        raise KeyFileError(f"stored signing key {p}: not a hex secret and a timestamp") from None
    if len(secret) != SECRET_LEN or len(parts) != 2 or timestamp < 0:
        raise KeyFileError(f"stored signing key {p}: not a {SECRET_LEN}-byte secret and a timestamp")
    return StoredKey(secret, timestamp)


def timestamp_of(unix_s: float) -> int:
    """The signing timestamp of a Unix time (10 us units since 2015-01-01 UTC, never negative)."""
    ts = int((unix_s - EPOCH_2015_UNIX_S) * TIMESTAMP_PER_S)
    return ts if ts > 0 else 0


@dataclass(frozen=True)
class SysidPolicy:
    """Which senders a vehicle takes frames from: SYSID_ENFORCE and SYSID_MYGCS as ArduPilot has them.

    With enforcement on, only the ground station's system id (SYSID_MYGCS) and the vehicle's own
    system id (its components: the companion computer) are accepted; off, any.
    """

    enforce: bool = False
    my_gcs: int = 255
    own_sysid: int | None = None

    def accepts(self, sysid: int) -> bool:
        """Whether frames from system `sysid` are taken."""
        return not self.enforce or sysid in (self.my_gcs, self.own_sysid)


@dataclass
class LinkCounters:
    """What one link end saw: frames in (signed, unsigned, accepted), refused by cause, signed out."""

    signed_in: int = 0
    unsigned_in: int = 0
    accepted: int = 0
    refused: dict[str, int] = field(default_factory=lambda: dict.fromkeys(CAUSES, 0))
    noise: int = 0
    """Datagrams with no plausible frame at all."""
    denied_commands: int = 0
    signed_out: int = 0

    def refuse(self, cause: str) -> None:
        """Count one refused frame."""
        self.refused[cause] += 1

    def as_dict(self) -> dict[str, object]:
        """Plain data for logs and summaries."""
        return {"signed_in": self.signed_in, "unsigned_in": self.unsigned_in, "accepted": self.accepted,
                "refused": dict(self.refused), "noise": self.noise, "denied_commands": self.denied_commands,
                "signed_out": self.signed_out}

    def add(self, other: LinkCounters) -> None:
        """Add another link's counts to these (fleet totals)."""
        self.signed_in += other.signed_in
        self.unsigned_in += other.unsigned_in
        self.accepted += other.accepted
        self.noise += other.noise
        self.denied_commands += other.denied_commands
        self.signed_out += other.signed_out
        for k, v in other.refused.items():
            self.refused[k] += v


@dataclass
class Inbound:
    """The verdict on one datagram: the frames that pass (one datagram), and stranger's commands to deny."""

    data: bytes
    denied: list[bytes]
    """COMMAND_LONG / COMMAND_INT frames refused for their system id: each is owed a COMMAND_ACK DENIED."""


_CRC_EXTRA = {msg_id: bytes((cls.crc_extra,)) for msg_id, cls in mavlink.mavlink_map.items()}
"""Each message id's CRC extra byte, from the dialect."""


def frame_ids(frame: bytes) -> tuple[int, int, int]:
    """(sysid, compid, message id) of one MAVLink 1 or 2 frame."""
    if frame[0] == codec.STX_V2:
        return frame[5], frame[6], frame[7] | frame[8] << 8 | frame[9] << 16
    return frame[3], frame[4], frame[5]


def crc_ok(frame: bytes) -> bool | None:
    """Whether a frame's CRC holds (None: a message id our dialect lacks, so it cannot be checked)."""
    _, _, msg_id = frame_ids(frame)
    extra = _CRC_EXTRA.get(msg_id)
    if extra is None:
        return None
    end = (codec.HEADER_LEN_V2 if frame[0] == codec.STX_V2 else codec.HEADER_LEN_V1) + frame[1]
    return _mcrf4xx(frame[1:end] + extra) == _CRC.unpack_from(frame, end)[0]


def split_frames(datagram: bytes) -> list[bytes]:
    """Every plausible frame of a datagram, in order (garbage between them skipped)."""
    out = []
    i = 0
    while True:
        start, total = codec.next_candidate(datagram, i)
        if start < 0:
            return out
        out.append(datagram[start:start + total])
        i = start + total


class Signer:
    """Signs outgoing MAVLink 2 frames for one (link id, key), its timestamps strictly increasing."""

    def __init__(self, key: bytes, link_id: int, clock_s: Callable[[], float], clock_every: int = 1) -> None:
        """clock_every: read the clock once per this many frames, counting on by one in between (a busy
        link's saving: at 20 frames/s, 16 keeps its timestamps within 0.8 s of the clock)."""
        if len(key) != SECRET_LEN:
            raise ValueError(f"a signing key is {SECRET_LEN} bytes, not {len(key)}")
        if not 0 <= link_id <= 255:
            raise ValueError(f"link id must be within [0, 255], not {link_id}")
        if clock_every < 1:
            raise ValueError(f"clock_every must be >= 1, not {clock_every}")
        self._hash = hashlib.sha256(key)
        self._link_id = bytes((link_id,))
        self.clock_s = clock_s
        self.timestamp = 0
        self.clock_every = clock_every
        self._count = clock_every - 1

    def append(self, frame: bytes) -> bytes:
        """A frame framed with the signed flag already set (codec.frame(..., incompat=INCOMPAT_SIGNED)),
        with its signature block added."""
        return self.append_all((frame,))[0]

    def append_all(self, frames: Iterable[bytes]) -> list[bytes]:
        """`append` of each frame in turn, in one call (a link's telemetry of one simulator frame).

        Each timestamp is one more than the last, caught up with the clock every `clock_every` frames
        (and at the first), so it stays strictly increasing and near real time."""
        base = self._hash
        link_id = self._link_id
        every = self.clock_every
        ts, count = self.timestamp, self._count
        out = []
        for frame in frames:
            ts += 1
            count += 1
            if count >= every:
                count = 0
                ts = max(ts, timestamp_of(self.clock_s()))
            body = frame + link_id + ts.to_bytes(6, "little")
            h = base.copy()
            h.update(body)
            out.append(body + h.digest()[:6])
        self.timestamp, self._count = ts, count
        return out

    def sign(self, frame: bytes) -> bytes:
        """The signed copy of one unsigned MAVLink 2 frame (flag set, CRC recomputed, 13 bytes added)."""
        if frame[0] != codec.STX_V2 or frame[2] & codec.INCOMPAT_SIGNED:
            raise ValueError("only unsigned MAVLink 2 frames can be signed")
        extra = _CRC_EXTRA.get(frame_ids(frame)[2])
        if extra is None:
            raise ValueError("a frame of a message our dialect lacks cannot be signed")
        end = codec.HEADER_LEN_V2 + frame[1]
        head = b"%c%c%s" % (frame[1], frame[2] | codec.INCOMPAT_SIGNED, frame[3:end])
        return self.append(b"%c%s%s" % (codec.STX_V2, head, _CRC.pack(_mcrf4xx(head + extra))))

    def sign_datagram(self, datagram: bytes) -> bytes:
        """Sign every frame of a datagram (several frames to a datagram are kept together)."""
        return b"".join(self.sign(f) for f in split_frames(datagram))


class Verifier:
    """Checks signed frames: signature, timestamp window and replay, per (sysid, compid, link id) stream."""

    def __init__(self, key: bytes, clock_s: Callable[[], float]) -> None:
        if len(key) != SECRET_LEN:
            raise ValueError(f"a signing key is {SECRET_LEN} bytes, not {len(key)}")
        self._hash = hashlib.sha256(key)
        self.clock_s = clock_s
        self.streams: dict[tuple[int, int, int], int] = {}
        self.highest = 0
        """The newest timestamp accepted on any stream (ours moves on with it, as pymavlink's)."""

    def check(self, frame: bytes) -> str | None:
        """None if the signed frame verifies (its stream then moves on), else the cause of refusal."""
        body, sig = frame[:-6], frame[-6:]
        h = self._hash.copy()
        h.update(body)
        if h.digest()[:6] != sig:
            return "bad_signature"
        ts = _TS.unpack(frame[-12:-6] + b"\0\0")[0]
        key = (frame[5], frame[6], frame[-13])
        last = self.streams.get(key)
        if last is not None:
            if ts <= last:
                return "replayed"
        elif ts + NEW_STREAM_WINDOW < max(self.highest, timestamp_of(self.clock_s())):
            return "stale"
        self.streams[key] = ts
        self.highest = max(self.highest, ts)
        return None


class LinkSecurity:
    """One link end's security: what passes inbound (and from whom), what is signed outbound.

    `key` None: unsigned link (frames signed or not are taken, as a vehicle with no key takes them).
    `pin` True: the link pairs with one station (address) at a time: frames from any other address
    are refused while the paired one has been heard within PEER_SILENCE_S. Peers (who the link
    streams to) are learned only from well-formed frames of accepted system ids that pass.
    """

    def __init__(self, key: bytes | None, link_id: int, policy: SysidPolicy, clock_s: Callable[[], float],
                 pin: bool = False, max_peers: int = MAX_PEERS, clock_every: int = 1,
                 require_signed: bool = True) -> None:
        """require_signed False (with a key): sign what leaves, take what arrives signed or not (a link
        whose far end cannot sign: the swarm radio's fixes)."""
        self.link_id = link_id
        self.clock_s = clock_s
        self.clock_every = clock_every
        self.require_signed = require_signed
        self.signer: Signer | None = None
        self.verifier: Verifier | None = None
        self._last_stamp = 0
        """The last timestamp signed on this link under an earlier key."""
        self.set_key(key)
        self.policy = policy
        self.clock_s = clock_s
        self.pin = pin
        self.max_peers = max_peers
        self.peers: dict[Address, float] = {}
        """Each peer and when it last sent a frame that passed (clock seconds), oldest first."""
        self.counters = LinkCounters()

    @property
    def signed(self) -> bool:
        """Whether this link requires signatures."""
        return self.verifier is not None

    def set_key(self, key: bytes | None, timestamp: int = 0) -> None:
        """Sign and verify with `key` from now on (None: unsigned); what leaves is stamped after
        `timestamp` (SETUP_SIGNING's initial timestamp), the clock and the link's last stamp, whichever
        is latest (a peer keeps its replay state per stream whatever the key, as pymavlink does). What
        arrives starts new streams: the old key's replay state means nothing to the new key."""
        if self.signer is not None:
            self._last_stamp = self.signer.timestamp
        if key is None:
            self.signer = self.verifier = None
            return
        self.signer = Signer(key, self.link_id, self.clock_s, self.clock_every)
        self.signer.timestamp = max(0, timestamp - 1, self._last_stamp)
        self.verifier = Verifier(key, self.clock_s) if self.require_signed else None

    def outbound(self, frame: bytes) -> bytes:
        """A frame about to leave: signed on a signed link, unchanged otherwise."""
        if self.signer is None:
            return frame
        self.counters.signed_out += 1
        return self.signer.sign(frame)

    def inbound(self, datagram: bytes, source: Address | None = None) -> Inbound:
        """Judge every frame of one datagram from `source` (None: a connected socket's only peer)."""
        c = self.counters
        frames = split_frames(datagram)
        if not frames:
            c.noise += 1
            return Inbound(b"", [])
        passed: list[bytes] = []
        denied: list[bytes] = []
        now = self.clock_s()
        for f in frames:
            cause = self._judge(f, source, now)
            if cause is None:
                passed.append(f)
                c.accepted += 1
            else:
                c.refuse(cause)
                if cause == "sysid" and frame_ids(f)[2] in COMMANDS:
                    denied.append(f)
                    c.denied_commands += 1
        if passed and source is not None:
            self._pair(source, now)
        return Inbound(b"".join(passed), denied)

    def _judge(self, f: bytes, source: Address | None, now: float) -> str | None:
        signed = f[0] == codec.STX_V2 and bool(f[2] & codec.INCOMPAT_SIGNED)
        ok = crc_ok(f)
        if ok is None:
            return "unknown_message"
        if not ok:
            return "malformed"
        c = self.counters
        if signed:
            c.signed_in += 1
        else:
            c.unsigned_in += 1
        sysid, _, msg_id = frame_ids(f)
        if self.verifier is not None:
            if not signed:
                if msg_id not in UNSIGNED_ALLOWED:
                    return "unsigned"
            else:
                cause = self.verifier.check(f)
                if cause is not None:
                    return cause
        if not self.policy.accepts(sysid):
            return "sysid"
        if self.pin and source is not None and source not in self.peers and self._paired_alive(now):
            return "unpaired"
        return None

    def _paired_alive(self, now: float) -> bool:
        return any(now - t <= PEER_SILENCE_S for t in self.peers.values())

    def _pair(self, source: Address, now: float) -> None:
        peers = self.peers
        if source in peers:
            del peers[source]  # re-inserted last: most recently heard
        elif self.pin:
            peers.clear()  # the paired station changed (the old one fell silent)
        peers[source] = now
        while len(peers) > self.max_peers:
            del peers[next(iter(peers))]

    def peer_list(self) -> list[Address]:
        """The addresses this link streams to (oldest heard first)."""
        return list(self.peers)


def totals(links: Iterable[LinkSecurity]) -> LinkCounters:
    """The sum of several links' counters."""
    out = LinkCounters()
    for s in links:
        out.add(s.counters)
    return out


def summary_line(counts: dict[str, object]) -> str:
    """One line of counters (LinkCounters.as_dict()) for a log: in signed/unsigned, refused by cause."""
    refused = counts["refused"]
    assert isinstance(refused, dict)
    causes = ", ".join(f"{k} {v}" for k, v in refused.items() if v) or "none"
    return (f"link security: in signed {counts['signed_in']} unsigned {counts['unsigned_in']}, accepted "
            f"{counts['accepted']}, refused {sum(refused.values())} ({causes}), noise {counts['noise']}, "
            f"commands denied {counts['denied_commands']}, signed out {counts['signed_out']}")
