"""The world's ground-truth tlog: every vehicle's true state at a fixed rate, plus events.

Records are standard messages from each vehicle's system id (readable with stock pymavlink):
LOCAL_POSITION_NED (its own frame) and GLOBAL_POSITION_INT at `rate_hz`, HEARTBEAT at 1 Hz, and
HOME_POSITION + GPS_GLOBAL_ORIGIN at the start and every 10 s. Events are FLOCK_EVENT (dialect).
Beyond 254 vehicles the component id tells vehicles with the same system id apart
(flock_mav.protocol.identity.truth_index). Written with one write() per frame, so a killed
simulator leaves a tlog readable up to its last frame. Stamps never step back: a frame's events are
written before the state stamped at its end (pymavlink's tools take time from the stamps).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from flock_mav.protocol import codec
from flock_mav.protocol.identity import truth_compid
from flock_mav.protocol.tlog import TlogWriter
from sim_vehicle.core import SimCore, TruthEvent

HOME_EVERY_US = 10_000_000
HEARTBEAT_EVERY_US = 1_000_000
_EVENT = codec.spec("FLOCK_EVENT")


class TruthLog:
    """Writes the ground truth of `core` to `path`."""

    def __init__(self, path: Path, core: SimCore, rate_hz: float) -> None:
        self.core = core
        self.writer = TlogWriter(path)
        n = core.n
        self.channels = [codec.Channel(int(core.sysids[i]), truth_compid(i)) for i in range(n)]
        self.every_us = max(core.frame_us, round(1e6 / rate_hz))
        self._next_state = 0
        self._next_home = 0
        self._next_heartbeat = 0
        self._all = np.arange(n)
        self._last_stamp = 0
        """The latest stamp written: no record is stamped before it (world.tlog is monotonic)."""

    def _stamp(self) -> int:
        self._last_stamp = self.core.epoch_us + self.core.now_us
        return self._last_stamp

    def _write_all(self, name: str) -> None:
        spec = codec.spec(name)
        recs = self.core.builder.build(name, self._all, self.core.now_us)
        stamp = self._stamp()
        for ch, p in zip(self.channels, codec.payloads(spec, recs), strict=True):
            self.writer.add(stamp, ch.pack_payload(spec, p))

    def frame(self) -> None:
        """Record what is due after one frame of the core, then hand it all to the OS."""
        core = self.core
        now = core.now_us
        if core.events:  # first: they happened during the frame, before the state stamped at its end
            for ev in sorted(core.events, key=lambda e: e.t_us):
                self.event(ev)
        if now >= self._next_home:
            self._write_all("HOME_POSITION")
            self._write_all("GPS_GLOBAL_ORIGIN")
            self._next_home = now + HOME_EVERY_US
        if now >= self._next_heartbeat:
            self._write_all("HEARTBEAT")
            self._next_heartbeat = now + HEARTBEAT_EVERY_US
        if now >= self._next_state:
            self._write_all("LOCAL_POSITION_NED")
            self._write_all("GLOBAL_POSITION_INT")
            self._next_state += self.every_us
            if self._next_state <= now:
                self._next_state = now + self.every_us
        self.writer.flush()

    def event(self, ev: TruthEvent) -> None:
        """Record one event."""
        x, y, z = ev.at_local if ev.at_local is not None else (np.nan, np.nan, np.nan)
        fields = {
            "time_boot_ms": ev.t_us // 1000,
            "snapshot_id": ev.snapshot_id,
            "x": x,
            "y": y,
            "z": z,
            "impulse": ev.impulse,
            "value": ev.value,
            "vehicle": ev.vehicle,
            "other": ev.other,
            "obstacle": ev.obstacle,
            "kind": ev.kind,
        }
        ch = self.channels[ev.vehicle]
        # stamps never step back (pymavlink's tools read time from them); the event's own time is time_boot_ms
        stamp = max(self.core.epoch_us + ev.t_us, self._last_stamp)
        self.writer.add(stamp, ch.pack_payload(_EVENT, codec.payload(_EVENT, fields)))

    def close(self) -> None:
        """Write the last state and close."""
        self.writer.close()
