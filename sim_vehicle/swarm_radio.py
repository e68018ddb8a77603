"""The swarm radio: every vehicle broadcasts its position to every other vehicle within range.

It also relays each vehicle's onboard agent's HEARTBEAT (component 191) as it arrives on the
companion link, as a router forwards every component's traffic: so an agent that Looks on its own
clock can tell a neighbour whose agent is flocking (MAV_STATE_ACTIVE) from one still starting.

Telemetry perception (sim_vehicle/README.md, Perception). Each live vehicle sends a common-dialect
GLOBAL_POSITION_INT from its own system id at `rate_hz` (each vehicle at its own phase, drawn from
the simulator's generator). A broadcast goes to every other vehicle within `range_m` of the sender
at that instant, each copy through the receiver's link: lost with probability `loss` (Lossy) and
`latency_ms` late (Delayed), then out of the receiver's swarm endpoint (UDP, to whatever connected
to it: the vehicle's onboard agent). Loss, latency and a crash are wrappers around these links
(faults.py), as on the other links; a crashed vehicle's transmitter and receiver are Silenced.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence

import numpy as np

from flock_mav.protocol import codec
from flock_mav.protocol.identity import AGENT_COMPID, AUTOPILOT_COMPID
from flock_mav.protocol.link_security import SWARM_LINK_ID, LinkSecurity, SysidPolicy
from sim_vehicle.config import Perception
from sim_vehicle.core import REPLY, TELEMETRY
from sim_vehicle.faults import Delayed, Lossy, Silenced
from sim_vehicle.links import SIGNER_CLOCK_EVERY, LinkPort, SinkEndpoint, UdpEndpoint
from sim_vehicle.state import FleetState
from sim_vehicle.telemetry import TelemetryBuilder

FIX = codec.spec("GLOBAL_POSITION_INT")
HEARTBEAT = codec.spec("HEARTBEAT")


class Broadcast:
    """The bottom of a transmitter's chain: hands each frame to the radio, which fans it out."""

    def __init__(self, sender: int, fan_out: Callable[[int, bytes, int], None]) -> None:
        self.sender = sender
        self._fan_out = fan_out
        self.sent = 0

    def send(self, kind: int, frame: bytes, now_us: int) -> None:
        self.sent += 1
        self._fan_out(self.sender, frame, now_us)

    def deliver(self, datagram: bytes, now_us: int) -> list[bytes]:
        return []

    def poll(self, now_us: int) -> list[bytes]:
        return []

    def open_for(self, kind: int) -> bool:
        return True


class SwarmRadio:
    """Transmitters and receivers of every vehicle, and the broadcast timers."""

    def __init__(self, perception: Perception, fleet: FleetState, sysids: np.ndarray, builder: TelemetryBuilder,
                 endpoints: Sequence[UdpEndpoint | SinkEndpoint], rng: np.random.Generator,
                 clock_us: Callable[[], int], signing_key: bytes | None = None) -> None:
        """signing_key: every transmitter signs what it broadcasts (link_security.py; one signature per
        broadcast, whatever the number of receivers)."""
        n = fleet.n
        self.p = perception
        self.fleet = fleet
        self.builder = builder
        self.clock_us = clock_us
        self.endpoints = list(endpoints)
        def signing() -> LinkSecurity | None:
            return None if signing_key is None else LinkSecurity(signing_key, SWARM_LINK_ID, SysidPolicy(), time.time,
                                                                 clock_every=SIGNER_CLOCK_EVERY)

        self.tx = [LinkPort(Broadcast(i, self._fan_out), codec.Channel(int(sysids[i]), AUTOPILOT_COMPID), clock_us,
                            signing()) for i in range(n)]
        self.agent_tx = [LinkPort(Broadcast(i, self._fan_out), codec.Channel(int(sysids[i]), AGENT_COMPID), clock_us,
                                  signing()) for i in range(n)]
        self.rx = [LinkPort(ep, codec.Channel(int(sysids[i]), AUTOPILOT_COMPID), clock_us)
                   for i, ep in enumerate(self.endpoints)]
        latency_us = round(perception.latency_ms * 1000)
        for port in self.rx:
            if latency_us > 0:
                port.wrap(lambda inner: Delayed(inner, latency_us))
            if perception.loss > 0:
                port.wrap(lambda inner: Lossy(inner, perception.loss, rng))
        self.period_us = max(1, round(1e6 / perception.rate_hz))
        self.next_us = (rng.uniform(0.0, 1.0, size=n) * self.period_us).astype(np.int64)
        self.broadcasts = 0
        self.copies = 0
        """Copies handed to receivers' links (before loss)."""

    def _fan_out(self, sender: int, frame: bytes, now_us: int) -> None:
        pos = self.fleet.pos_ne
        d2 = ((pos - pos[sender]) ** 2).sum(axis=1)
        r = self.p.range_m
        to = np.flatnonzero(d2 <= r * r) if math.isfinite(r) else np.arange(len(pos))
        for j in to.tolist():
            if j != sender:
                self.copies += 1
                self.rx[j].top.send(TELEMETRY, frame, now_us)

    def step(self, now_us: int) -> None:
        """Broadcast the fixes due by now_us, and release delayed copies now due."""
        due = np.flatnonzero(self.next_us <= now_us)
        if len(due):
            self.next_us[due] += self.period_us * np.maximum(1, (now_us - self.next_us[due]) // self.period_us + 1)
            live = due[~self.fleet.crashed[due]]
            if len(live):
                payloads = codec.payloads(FIX, self.builder.build("GLOBAL_POSITION_INT", live, now_us))
                for i, payload in zip(live.tolist(), payloads, strict=True):
                    self.broadcasts += 1
                    self.tx[i].send(TELEMETRY, FIX, payload)
                    self.tx[i].flush()
        for port in self.rx:
            port.poll()

    def relay_agent(self, i: int, msg: object) -> None:
        """Vehicle i's agent sent a HEARTBEAT on its companion link: the radio carries it to the others."""
        fields = {k: getattr(msg, k) for k in ("type", "autopilot", "base_mode", "custom_mode", "system_status",
                                                "mavlink_version")}
        self.agent_tx[i].send(REPLY, HEARTBEAT, codec.payload(HEARTBEAT, fields))

    def crash(self, i: int) -> None:
        """Vehicle i's radio dies with it: it neither sends nor hears."""
        self.tx[i].wrap(Silenced)
        self.agent_tx[i].wrap(Silenced)
        self.rx[i].wrap(Silenced)

    def ports_info(self) -> list[int]:
        """The UDP port of each vehicle's swarm endpoint."""
        return [ep.port for ep in self.endpoints]
