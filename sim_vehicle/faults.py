"""Faults as wrappers around a link: crash silence, a stopped snapshot sensor, loss and latency,
and a companion link without our dialect (a stock autopilot).

Each wrapper has the Link interface (links.py) and an `inner` link; LinkPort.wrap / unwrap put
them on and take them off. Nothing else in the simulator knows that a link is faulty.
"""

from __future__ import annotations

import heapq
import itertools

import numpy as np

from flock_mav.protocol import codec
from sim_vehicle.core import SNAPSHOT_PART
from sim_vehicle.links import Link


class Wrapper:
    """Passes everything through to `inner`; subclasses change one thing."""

    def __init__(self, inner: Link) -> None:
        self.inner = inner

    def send(self, kind: int, frame: bytes, now_us: int) -> None:
        self.inner.send(kind, frame, now_us)

    def deliver(self, datagram: bytes, now_us: int) -> list[bytes]:
        return self.inner.deliver(datagram, now_us)

    def poll(self, now_us: int) -> list[bytes]:
        return self.inner.poll(now_us)

    def open_for(self, kind: int) -> bool:
        return self.inner.open_for(kind)


class Silenced(Wrapper):
    """A crashed vehicle's link: nothing goes out, nothing comes in, ever."""

    def send(self, kind: int, frame: bytes, now_us: int) -> None:
        pass

    def deliver(self, datagram: bytes, now_us: int) -> list[bytes]:
        return []

    def poll(self, now_us: int) -> list[bytes]:
        self.inner.poll(now_us)  # drain held traffic without delivering it
        return []

    def open_for(self, kind: int) -> bool:
        return False


class SnapshotsStopped(Wrapper):
    """The neighbour sensor is off: snapshot parts are not sent (so no activation happens)."""

    def send(self, kind: int, frame: bytes, now_us: int) -> None:
        if kind != SNAPSHOT_PART:
            self.inner.send(kind, frame, now_us)

    def open_for(self, kind: int) -> bool:
        return kind != SNAPSHOT_PART and self.inner.open_for(kind)


class Lossy(Wrapper):
    """Each packet, either way, is lost with probability `drop`."""

    def __init__(self, inner: Link, drop: float, rng: np.random.Generator) -> None:
        super().__init__(inner)
        self.drop = drop
        self._rng = rng

    def send(self, kind: int, frame: bytes, now_us: int) -> None:
        if self._rng.random() >= self.drop:
            self.inner.send(kind, frame, now_us)

    def deliver(self, datagram: bytes, now_us: int) -> list[bytes]:
        return [d for d in self.inner.deliver(datagram, now_us) if self._rng.random() >= self.drop]


class Delayed(Wrapper):
    """Each packet, either way, arrives `latency_us` of sim time late (order kept)."""

    def __init__(self, inner: Link, latency_us: int) -> None:
        super().__init__(inner)
        self.latency_us = latency_us
        self._out: list[tuple[int, int, int, bytes]] = []
        self._in: list[tuple[int, int, bytes]] = []
        self._seq = itertools.count()

    def send(self, kind: int, frame: bytes, now_us: int) -> None:
        heapq.heappush(self._out, (now_us + self.latency_us, next(self._seq), kind, frame))

    def deliver(self, datagram: bytes, now_us: int) -> list[bytes]:
        for d in self.inner.deliver(datagram, now_us):
            heapq.heappush(self._in, (now_us + self.latency_us, next(self._seq), d))
        return []

    def poll(self, now_us: int) -> list[bytes]:
        while self._out and self._out[0][0] <= now_us:
            _, _, kind, frame = heapq.heappop(self._out)
            self.inner.send(kind, frame, now_us)
        ready = self.inner.poll(now_us)
        while self._in and self._in[0][0] <= now_us:
            ready.append(heapq.heappop(self._in)[2])
        return ready

    @property
    def holding(self) -> bool:
        """Whether packets are waiting."""
        return bool(self._out or self._in)


def _dialect_ids() -> frozenset[int]:
    from flock_mav.protocol.dialect import mavlink

    return frozenset(m.id for m in mavlink.mavlink_map.values() if m.msgname.startswith("FLOCK_"))


DIALECT_IDS = _dialect_ids()
"""Message ids of our own dialect (FLOCK_*): what no stock autopilot sends."""


def frame_msg_id(frame: bytes) -> int:
    """The message id of one MAVLink 1 or 2 frame."""
    if frame[0] == codec.STX_V2:
        return frame[7] | frame[8] << 8 | frame[9] << 16
    return frame[5]


class DialectOff(Wrapper):
    """A stock autopilot's companion link: frames of our dialect (FLOCK_*) never go out; every other
    frame of a datagram does."""

    def __init__(self, inner: Link) -> None:
        super().__init__(inner)
        self.dropped = 0

    def send(self, kind: int, frame: bytes, now_us: int) -> None:
        kept = []
        start = 0
        while True:
            s, total = codec.next_candidate(frame, start)
            if s < 0:
                break
            one = frame[s : s + total]
            if frame_msg_id(one) in DIALECT_IDS:
                self.dropped += 1
            else:
                kept.append(one)
            start = s + total
        if kept:
            self.inner.send(kind, b"".join(kept), now_us)

    def open_for(self, kind: int) -> bool:
        return kind != SNAPSHOT_PART and self.inner.open_for(kind)
