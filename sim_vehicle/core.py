"""The simulator without I/O: world, autopilots, telemetry, perception and schedule on one clock.

The shell (sim.py) feeds it decoded messages and the wall clock, and gives it one `Port` per
(vehicle, link) to send through; the core decides everything else. Tests drive it directly.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from flock_mav.protocol import codec
from flock_mav.protocol.dialect import mavlink
from flock_mav.protocol.geodesy import TangentPlane
from flock_mav.protocol.identity import AGENT_COMPID, sysid
from flock_mav.protocol.modes import CopterMode
from flock_mav.protocol.snapshot import SNAPSHOT, split
from sim_vehicle import perception, setpoints
from sim_vehicle.autopilot import Autopilot
from sim_vehicle.config import SimConfig
from sim_vehicle.control import H_POSITION, V_ALTITUDE
from sim_vehicle.inbound import LIGHT_LOCAL_NED as _LIGHT_LOCAL
from sim_vehicle.lifecycle import Event
from sim_vehicle.params import ParamStore
from sim_vehicle.physics import PhysicsBackend
from sim_vehicle.scheduler import CycleTracker, make_schedule
from sim_vehicle.state import FleetState, Phase
from sim_vehicle.telemetry import LINK_COMPANION, StreamRates, TelemetryBuilder, TelemetrySender
from sim_vehicle.world import World

TELEMETRY = 0
"""Periodic telemetry: a port may bundle it until flush()."""
REPLY = 1
SNAPSHOT_PART = 2
AGENT_PRESENCE_S = 3.0
"""An agent counts as present for this long (wall seconds) after its last HEARTBEAT."""
NO_INDEX = 65535
MIN_BATCH = 8
"""Shorter runs of setpoints go one by one: below this the numpy pass costs more than it saves."""
LOOK = codec.spec("FLOCK_LOOK")


class Port(Protocol):
    """Where the core sends one vehicle's messages on one link."""

    def send(self, kind: int, spec: codec.MessageSpec, payload: bytes) -> None:
        """Send one message (an untruncated payload of `spec`)."""

    def send_all(self, kind: int, spec: codec.MessageSpec, payloads: Sequence[bytes]) -> None:
        """Send several messages at once (they may share datagrams)."""

    def accepts(self, kind: int) -> bool:
        """Whether a message of `kind` would be handed to the network now (a peer, no gate)."""

    def flush(self) -> None:
        """Hand over any bundled telemetry now."""


@dataclass(frozen=True)
class TruthEvent:
    """A ground-truth event (FLOCK_EVENT): kind is a FLOCK_EVENT_* value."""

    t_us: int
    kind: int
    vehicle: int
    other: int = NO_INDEX
    obstacle: int = NO_INDEX
    impulse: float = 0.0
    value: float = 0.0
    snapshot_id: int = 0
    at_local: tuple[float, float, float] | None = None
    """Position to record (LOCAL_NED); None: the vehicle's own position when it happened."""


class SimCore:
    """All vehicles of one world, advanced one control frame at a time."""

    def __init__(self, config: SimConfig, epoch_us: int, backend: PhysicsBackend | None = None) -> None:
        self.config = config
        n = config.count
        self.n = n
        seeds = np.random.SeedSequence(config.seed).spawn(5)  # spawn(5)'s first four are spawn(4)'s
        self.rng_world, self.rng_noise, self.rng_schedule, self.rng_faults, self.rng_radio = (
            np.random.default_rng(s) for s in seeds)
        self.sysids = np.array([sysid(i) for i in range(n)], dtype=np.int64)
        self.plane = TangentPlane(config.origin)
        self.epoch_us = epoch_us
        self.fleet = FleetState(n, config.start_positions())
        self.params = ParamStore(n, [int(s) for s in self.sysids])
        for name, value in config.params:
            for i in range(n):
                self.params.set(i, name, value)
        self.world = World(config, self.fleet, self.rng_world, backend)
        self.frame_us = self.world.frame_us
        self.rates = StreamRates(n, self.frame_us)
        self.builder = TelemetryBuilder(self.fleet, self.plane, self.sysids, epoch_us)
        self.telemetry = TelemetrySender(self.rates, self.builder, self.fleet)
        self.autopilot = Autopilot(self.fleet, self.params, self.rates, self.builder, self.plane, self.sysids)
        self.tracker = CycleTracker(n, config.schedule)
        self.schedule = make_schedule(n, config.schedule, self.rng_schedule)
        self.now_us = 0
        self.ports: list[list[Port]] = []
        self.events: list[TruthEvent] = []
        self.agent_seen_s = np.full(n, -np.inf)
        self.agent_active = np.zeros(n, dtype=bool)
        self.next_snapshot_id = np.ones(n, dtype=np.int64)
        self._sent_parts: list[list[bytes]] = [[] for _ in range(n)]
        """Each vehicle's last snapshot (or FLOCK_LOOK) as sent, kept for resending while it is unanswered."""
        self._look_spec = LOOK if config.perception.telemetry else SNAPSHOT
        self.radio: Any = None
        """The swarm radio (swarm_radio.SwarmRadio) with telemetry perception, attached by the shell."""
        self.bad_frames = 0
        self.messages_in = 0
        if config.start == "hover":
            self._start_hovering(config.start_altitude_m)

    def attach(self, ports: Sequence[Sequence[Port]]) -> None:
        """Give the core its ports: ports[i][LINK_GROUND], ports[i][LINK_COMPANION]."""
        self.ports = [list(p) for p in ports]

    def attach_radio(self, radio: Any) -> None:
        """Give the core the swarm radio it steps each frame (telemetry perception)."""
        self.radio = radio

    def _start_hovering(self, altitude_m: float) -> None:
        """Every vehicle starts armed, in GUIDED, holding altitude_m above its home."""
        f = self.fleet
        f.mode[:] = int(CopterMode.GUIDED)
        f.armed[:] = True
        f.phase[:] = int(Phase.FLYING)
        f.alt_m[:] = altitude_m
        f.target_alt_m[:] = altitude_m
        f.h_mode[:] = H_POSITION
        f.v_mode[:] = V_ALTITUDE
        f.target_ne[:] = f.pos_ne
        f.target_type_mask[:] = setpoints.POSITION_ONLY

    # ---- inbound -----------------------------------------------------------------------------
    def receive(self, i: int, link: int, msg: object, wall_s: float) -> None:
        """One decoded message for vehicle i on `link`; replies go out through the vehicle's port."""
        self.messages_in += 1
        f = self.fleet
        if f.crashed[i]:
            return
        kind = msg.get_type()  # type: ignore[attr-defined]
        if link == LINK_COMPANION and kind == "HEARTBEAT" and msg.get_srcComponent() == AGENT_COMPID:  # type: ignore[attr-defined]
            self.agent_seen_s[i] = wall_s
            self.agent_active[i] = msg.system_status == mavlink.MAV_STATE_ACTIVE  # type: ignore[attr-defined]
            if self.radio is not None:
                self.radio.relay_agent(i, msg)
            return
        handled = self.autopilot.handle(i, msg, link, self.now_us)
        for r in handled.replies:
            if r.everywhere:
                for port in self.ports[i]:
                    port.send(REPLY, r.spec, r.payload)
            else:
                self.ports[i][link].send(REPLY, r.spec, r.payload)
        if handled.error is not None:
            raise handled.error  # its replies are out; the shell logs and counts it
        if link == LINK_COMPANION and handled.setpoint is not None:
            self._answered(i, msg, handled.setpoint.position_local)

    def _answered(self, i: int, msg: object, position_local: tuple[float, float, float] | None) -> None:
        """A setpoint vehicle i took on its companion link: the answer to its open activation, if any."""
        f = self.fleet
        target = None
        if position_local is not None:
            target = f.home_ne[i] + np.array(position_local[:2])
        look_ms = getattr(msg, "time_boot_ms", None)
        sid = self.tracker.answer(i, target, self.now_us, None if look_ms is None else int(look_ms), f.pos_ne[i])
        if sid:
            x, y, z = position_local if position_local is not None else (np.nan, np.nan, np.nan)
            self._event(mavlink.FLOCK_EVENT_ANSWER, i, snapshot_id=sid, at=(x, y, z))

    def receive_many(self, items: Sequence[tuple[int, int, Any]], one: Callable[[int, int, Any], None]) -> None:
        """Decoded messages (vehicle, link, message) in arrival order, as receive() of each in turn: runs
        of inbound's light SET_POSITION_TARGET_LOCAL_NED for distinct vehicles go through one numpy pass
        (Autopilot.plain_local_setpoints), and every message that pass leaves, and every other, goes to
        `one` (the shell's receive() with its error handling) in its place in the order."""
        run: list[tuple[int, int, Any]] = []
        seen: set[int] = set()
        for item in items:
            light = type(item[2]) is _LIGHT_LOCAL
            if run and (not light or item[0] in seen):  # the run ends: another message, or a vehicle again
                self._receive_run(run, one)
                run, seen = [], set()
            if light:
                run.append(item)
                seen.add(item[0])
            else:
                one(*item)
        if run:
            self._receive_run(run, one)

    def _receive_run(self, run: list[tuple[int, int, Any]], one: Callable[[int, int, Any], None]) -> None:
        if len(run) < MIN_BATCH:
            for item in run:
                one(*item)
            return
        taken = self.autopilot.plain_local_setpoints([i for i, _, _ in run], [m for _, _, m in run], self.now_us)
        for (i, link, msg), pos in zip(run, taken, strict=True):
            if pos is None:
                one(i, link, msg)
                continue
            self.messages_in += 1
            if link == LINK_COMPANION:
                self._answered(i, msg, pos)

    def eligible(self, i: int, wall_s: float) -> bool:
        """Whether vehicle i may be activated now: not crashed, snapshots deliverable, and an ACTIVE
        agent if the schedule requires one."""
        if self.fleet.crashed[i]:
            return False
        if self.config.schedule.require_agent and not (
            self.agent_active[i] and wall_s - self.agent_seen_s[i] <= AGENT_PRESENCE_S
        ):
            return False
        return self.ports[i][LINK_COMPANION].accepts(SNAPSHOT_PART)

    # ---- faults ------------------------------------------------------------------------------
    def crash(self, i: int) -> bool:
        """Vehicle i crashes now: silent, deaf, frozen; still an obstacle and still seen. False if already."""
        if self.fleet.crashed[i]:
            return False
        self.autopilot.now_us = self.now_us
        self.autopilot.fire(i, Event.CRASH)
        self.world.freeze(i)
        if self.radio is not None:
            self.radio.crash(i)
        self.tracker.retire(i)
        self.schedule.retire(i)
        self._event(mavlink.FLOCK_EVENT_CRASH, i)
        return True

    # ---- one frame ---------------------------------------------------------------------------
    def step(self, wall_s: float, lockstep: bool = False) -> None:
        """Advance the world by one frame and send what is due."""
        self.autopilot.update(self.now_us)
        for i, link, r in self.autopilot.drain():
            for port in self.ports[i] if link is None else (self.ports[i][link],):
                port.send(REPLY, r.spec, r.payload)
        for c in self.world.step(self.now_us):
            self._event(
                mavlink.FLOCK_EVENT_COLLISION,
                c.vehicle,
                other=c.other if c.other >= 0 else NO_INDEX,
                obstacle=c.obstacle if c.obstacle >= 0 else NO_INDEX,
                impulse=c.impulse_ns,
                t_us=c.t_us,
            )
        self.now_us += self.frame_us
        for e in self.tracker.moves_done(self.now_us, self.fleet.pos_ne, self.fleet.vel_ne):
            self._event(mavlink.FLOCK_EVENT_MOVE_DONE, e.vehicle, snapshot_id=e.snapshot_id, value=e.value)
        if not lockstep:
            self.chase_answers(wall_s)
        self._activate(wall_s)
        self.telemetry.send(self.ports, self.now_us)
        if self.radio is not None:
            self.radio.step(self.now_us)

    def chase_answers(self, wall_s: float) -> None:
        """Send unanswered snapshots again, and record as stragglers those unanswered too long."""
        for e in self.tracker.expire(wall_s):
            self._event(mavlink.FLOCK_EVENT_STRAGGLER, e.vehicle, snapshot_id=e.snapshot_id, value=e.value)
            self._sent_parts[e.vehicle] = []
        for i in self.tracker.due_resends(wall_s):
            port = self.ports[i][LINK_COMPANION]
            if port.accepts(SNAPSHOT_PART):
                port.send_all(SNAPSHOT_PART, self._look_spec, self._sent_parts[i])
                self.tracker.resends += 1

    def _activate(self, wall_s: float) -> None:
        p = self.config.perception
        if p.telemetry and p.look == "own-clock":
            return  # each agent Looks on its own clock; the simulator activates nobody
        for i in self.schedule.due(self.now_us, lambda i: self.eligible(i, wall_s), self.tracker):
            self._look(i, wall_s)

    def _look(self, i: int, wall_s: float) -> None:
        f = self.fleet
        sid = int(self.next_snapshot_id[i])
        self.next_snapshot_id[i] += 1
        if self.config.perception.telemetry:
            parts = [codec.payload(LOOK, {"time_boot_ms": self.now_us // 1000, "look_id": sid})]
            self.ports[i][LINK_COMPANION].send_all(SNAPSHOT_PART, LOOK, parts)
            self._sent_parts[i] = parts
            self.schedule.activated(i, self.now_us)
            self.tracker.activate(i, sid, self.now_us, wall_s)
            self._event(mavlink.FLOCK_EVENT_ACTIVATION, i, snapshot_id=sid, value=0.0)
            return
        s = self.config.sensing
        snap = perception.sense(
            i,
            sid,
            self.now_us // 1000,
            f.pos_ne,
            f.alt_m,
            f.home_ne,
            self.config.obstacles,
            s.range_m,
            s.noise_m,
            self.rng_noise,
        )
        parts = codec.payloads(SNAPSHOT, split(snap))
        self.ports[i][LINK_COMPANION].send_all(SNAPSHOT_PART, SNAPSHOT, parts)
        self._sent_parts[i] = parts
        self.schedule.activated(i, self.now_us)
        self.tracker.activate(i, sid, self.now_us, wall_s)
        self._event(mavlink.FLOCK_EVENT_ACTIVATION, i, snapshot_id=sid, value=float(len(snap.robots_ned)))

    def _event(
        self,
        kind: int,
        i: int,
        t_us: int | None = None,
        at: tuple[float, float, float] | None = None,
        **kw: float | int,
    ) -> None:
        if at is None:
            local = self.fleet.local_ne(i)
            at = (float(local[0]), float(local[1]), -float(self.fleet.alt_m[i]))
        ev = TruthEvent(self.now_us if t_us is None else t_us, kind, i, at_local=at, **kw)  # type: ignore[arg-type]
        self.events.append(ev)
