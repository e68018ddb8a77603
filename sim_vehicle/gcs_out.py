"""A ground-station out: every vehicle's ground link streamed to one address, commands routed back.

What MAVProxy `--out` and mavlink-router do for a swarm: one UDP socket per `--out udp:HOST:PORT`
sends every vehicle's ground-link frames (each with its own system id) to that one address, and
takes datagrams back only from that address (the link is pinned to it). Each inbound frame goes to
the vehicle its target_system names, or to every vehicle when it names none or 0
(flock_mav/protocol/routing.py). The out is unsigned inbound (docs/security.md: a station that
cannot sign); each vehicle still applies its SYSID_ENFORCE policy to what the out brings it.
"""

from __future__ import annotations

import socket
from collections.abc import Callable, Sequence

from flock_mav.protocol.link_security import LinkSecurity, SysidPolicy, split_frames
from flock_mav.protocol.routing import BROADCAST, target_system
from sim_vehicle.links import bind_or_explain

Address = tuple[str, int]

SCHEMES = ("udp", "udpout")
"""The schemes `--out` takes (MAVProxy's `udp:`; `udpout:` as pymavlink names it)."""


def parse_out(text: str) -> Address:
    """`udp:HOST:PORT` (or `HOST:PORT`) -> (HOST, PORT); ValueError naming what is wrong."""
    typed, address = text, text
    if text.count(":") >= 2:
        scheme, _, address = text.partition(":")
        if scheme not in SCHEMES:
            raise ValueError(f"only udp:HOST:PORT is supported (a UDP station such as QGroundControl or "
                             f"`mavproxy.py --master udpin:0.0.0.0:PORT`), got {typed!r}")
    host, sep, port = address.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"expected udp:HOST:PORT (a port within 1..65535), got {typed!r}")
    return host, int(port)


def route(datagram: bytes, vehicles_of: Callable[[int], Sequence[int]]) -> dict[int, bytes]:
    """Split one inbound datagram by destination: vehicle index -> the frames for it, in order.

    `vehicles_of(sysid)` gives the indexes with that system id (BROADCAST: every vehicle).
    """
    out: dict[int, list[bytes]] = {}
    for frame in split_frames(datagram):
        for i in vehicles_of(target_system(frame)):
            out.setdefault(i, []).append(frame)
    return {i: b"".join(frames) for i, frames in out.items()}


class GcsOut:
    """One station address every vehicle's ground link streams to, through one socket."""

    def __init__(self, address: Address, sysids: Sequence[int], policies: Sequence[SysidPolicy],
                 clock_s: Callable[[], float], bind: str | None = None) -> None:
        host, port = address
        self.address: Address = (socket.gethostbyname(host), port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        if bind is None:
            bind = "127.0.0.1" if self.address[0].startswith("127.") else "0.0.0.0"
        bind_or_explain(self.sock, bind, 0, f"ground-station out to {host}:{port}")
        self.sock.setblocking(False)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 20)
        self.port = self.sock.getsockname()[1]
        self._by_sysid: dict[int, list[int]] = {}
        for i, s in enumerate(sysids):
            self._by_sysid.setdefault(int(s), []).append(i)
        self._all = list(range(len(sysids)))
        self.security = [LinkSecurity(None, 0, p, clock_s) for p in policies]
        """Each vehicle's judge of what this out brings it: unsigned, its SYSID_ENFORCE policy."""
        self.sent = 0
        self.dropped = 0
        self.strangers = 0
        """Datagrams from any address but the station's: refused (the out is pinned to its address)."""

    def vehicles_of(self, sysid: int) -> Sequence[int]:
        """The vehicle indexes a frame for `sysid` goes to."""
        return self._all if sysid == BROADCAST else self._by_sysid.get(sysid, ())

    def send(self, frame: bytes) -> None:
        """Send one datagram to the station (UDP drops it if the buffer is full)."""
        try:
            self.sock.sendto(frame, self.address)
            self.sent += 1
        except OSError:
            self.dropped += 1

    def receive(self, datagram: bytes, source: Address) -> dict[int, bytes]:
        """One datagram from `source` -> the frames for each vehicle (nothing from a stranger)."""
        if source != self.address:
            self.strangers += 1
            return {}
        return route(datagram, self.vehicles_of)

    def close(self) -> None:
        """Close the socket."""
        self.sock.close()
