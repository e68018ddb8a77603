"""The onboard agent's logic, sans-IO: decoded MAVLink messages in, messages to send out.

One activation per complete neighbour snapshot (FLOCK_SNAPSHOT parts), once the vehicle is armed,
in GUIDED and at mission altitude (sensor perception); or, with telemetry perception, one per Look
(the simulator's FLOCK_LOOK, or the agent's own clock) over the neighbour table fed from the swarm
channel (neighbours.py), with the agent's own position from its vehicle's LOCAL_POSITION_NED.
Then: convert the snapshot from the vehicle's LOCAL_NED to the thesis frame (same origin: the
vehicle's home), run the algorithm's `step`, send the destination as a SET_POSITION_TARGET_LOCAL_NED
and publish what the agent believed (FLOCK_AGENT_BELIEF, FLOCK_AGENT_SUSPECTED). Time comes in as
arguments; nothing here reads a clock or a socket.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from flock_mav.agent.neighbours import DEFAULT_SILENCE_S, NeighbourTable
from flock_mav.algorithms.base import Algorithm, Report, Snapshot
from flock_mav.geometry import canonical_order
from flock_mav.memory_corruption import corrupt_memory
from flock_mav.obstacles import ConvexPolygon, Disc, Obstacle
from flock_mav.protocol.frames import ned_to_thesis, thesis_to_ned
from flock_mav.protocol.geodesy import GeoPoint, TangentPlane
from flock_mav.protocol.identity import AGENT_COMPID, AUTOPILOT_COMPID
from flock_mav.protocol.modes import CopterMode
from flock_mav.protocol.peek import ids_of
from flock_mav.protocol.snapshot import Assembler, WireSnapshot
from flock_mav.schedule.rate_bound import AGENT_CLOCK_HZ, LookRateMonitor

MAV_MODE_FLAG_SAFETY_ARMED = 128
MAV_FRAME_LOCAL_NED = 1
POSITION_ONLY_TYPE_MASK = 0x0DF8
"""SET_POSITION_TARGET type_mask: use x, y, z; ignore velocity, acceleration, yaw and yaw rate."""
MAV_STATE_STANDBY = 3
MAV_STATE_ACTIVE = 4
MAV_TYPE_ONBOARD_CONTROLLER = 18
MAV_AUTOPILOT_INVALID = 8
SUSPECTED_PER_PART = 20
BELIEF_IS_LEADER, BELIEF_HAS_RANK, BELIEF_HAS_LEADER, BELIEF_HAS_TARGET = 1, 2, 4, 8
MEMORY_CORRUPTION = 1
HEARTBEAT_PERIOD_MS = 1000
TELEMETRY_HEARTBEAT_PERIOD_MS = 200
"""With telemetry perception our HEARTBEAT also reaches the other agents (the swarm channel relays it),
and own-clock agents start Looking when every neighbour's says ACTIVE: five a second keeps their
starts within a few tenths of a second of each other, even when copies are lost."""
PERCEPTIONS = ("sensor", "telemetry")
LOOK_TRIGGERS = ("scheduler", "own-clock")
MAV_CMD_SET_MESSAGE_INTERVAL = 511
MAV_CMD_REQUEST_MESSAGE = 512
STREAM_OFF = -1.0
"""SET_MESSAGE_INTERVAL's interval that turns a stream off."""
STREAM_DEFAULT = 0.0
"""SET_MESSAGE_INTERVAL's interval that puts a stream back at the autopilot's default rate."""
OWN_POSITION_HZ = AGENT_CLOCK_HZ
"""With telemetry perception the agent asks its vehicle for LOCAL_POSITION_NED at this rate: its own
position at a Look, and its clock (the vehicle's time_boot_ms), are then at most 50 ms old."""
COMPANION_READS = ("HEARTBEAT", "LOCAL_POSITION_NED", "HOME_POSITION", "GPS_GLOBAL_ORIGIN", "SYSTEM_TIME",
                   "FLOCK_SNAPSHOT", "FLOCK_LOOK", "FLOCK_AGENT_FAULT")
"""What `receive` reads from the vehicle (with telemetry perception GLOBAL_POSITION_INT too): the
shell decodes only these (flock_mav/protocol/peek.py)."""
TELEMETRY_READS = ("GLOBAL_POSITION_INT",)
SWARM_READS = ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED", "HEARTBEAT")
"""What `receive_swarm` reads from the swarm channel."""
AUTOPILOT_STREAMS = ("SYS_STATUS", "GPS_RAW_INT", "EXTENDED_SYS_STATE", "GLOBAL_POSITION_INT",
                     "POSITION_TARGET_LOCAL_NED", "ATTITUDE", "VFR_HUD", "MISSION_CURRENT")
"""Messages an autopilot streams by default (ArduPilot's SRx_ groups, the simulator's telemetry.py):
those the agent does not read it turns off on its link (SET_MESSAGE_INTERVAL -1) once it hears the
vehicle, as companion computers do; a frame still arriving is passed over undecoded."""
START_WAIT_S = 30.0
"""own-clock: the longest an agent waits for its neighbours to reach mission altitude before Looking."""
OWN_CLOCK_STEP_S = 1.0 / OWN_POSITION_HZ
"""How far the agent's clock may lag its vehicle's: it reads time from that stream."""


@dataclass(frozen=True)
class Outgoing:
    """A message for the shell to send: MAVLink message name and its fields."""

    name: str
    fields: dict[str, Any]


@dataclass
class AgentStats:
    """Counters the agent reports in its status lines and on exit."""

    activations: int = 0
    setpoints: int = 0
    snapshots_completed: int = 0
    snapshots_ignored: int = 0
    corruptions: int = 0
    step_errors: int = 0
    link_losses: int = 0
    answers_repeated: int = 0
    """Answers sent again because the simulator resent their snapshot (the first was lost or late)."""
    look_rate_violations: int = 0
    """Look intervals outside the [T_min, T_max] the agent's k was derived from (look_interval_s)."""

    def as_dict(self, assembler: Assembler) -> dict[str, int]:
        return {**self.__dict__, "snapshots_dropped": assembler.dropped, "parts_malformed": assembler.malformed}


@dataclass(frozen=True)
class AgentConfig:
    """What the agent needs besides its algorithm: the flight altitude and the leader path (lat, lon)."""

    altitude_m: float
    path_latlon: tuple[tuple[float, float], ...] = ()
    altitude_tolerance_m: float = 1.0
    link_timeout_s: float = 3.0
    sysid: int | None = None
    perception: str = "sensor"
    look: str = "scheduler"
    """telemetry: Look at the simulator's FLOCK_LOOK (scheduler) or every 1/look_rate_hz of vehicle time."""
    look_rate_hz: float = 0.0
    look_jitter: float = 0.0
    """own-clock: each period is 1/look_rate_hz times (1 + jitter * u), u uniform in [-1, 1]."""
    silence_s: float = DEFAULT_SILENCE_S
    latency_s: float = 0.0
    """The swarm channel's latency bound: a fix received latency_s + OWN_CLOCK_STEP_S after a Look
    began was taken after it (docs/thesis-notes.md, Algorithm 1 with telemetry)."""
    keep_silent: bool = True
    range_m: float = math.inf
    seed: int = 0
    shared_origin: GeoPoint | None = None
    """The common origin of every vehicle's LOCAL_NED, if there is one: then neighbours'
    LOCAL_POSITION_NED on the swarm channel are fixes too."""
    look_interval_s: tuple[float, float] | None = None
    """[T_min, T_max] of this agent's Look intervals that its k (Algorithm 1's threshold) was derived
    from (free-running agents, docs/thesis-notes.md): each new Look is checked, a violation logged."""
    look_tolerance_s: float = 0.0
    """Slack of that check: the Look times' own granularity (the simulator's frame)."""
    obstacles_latlon: tuple[dict[str, Any], ...] = ()
    """telemetry: the obstacle map (a real companion's known map), each {"type": "disc", "lat_deg",
    "lon_deg", "radius_m"} or {"type": "polygon", "vertices_latlon": [[lat, lon], ...]}; at a Look the
    nearest point of each within range_m is in the snapshot, as the simulator's sensor gives it."""


@dataclass
class TelemetryStats:
    """What telemetry perception saw at its Looks (the agent's log)."""

    looks: int = 0
    looks_waited: int = 0
    """Looks held back because a neighbour had no news yet."""
    wait_s_max: float = 0.0
    fixes_used: int = 0
    fix_age_s_sum: float = 0.0
    fix_age_s_max: float = 0.0
    """Seconds from a fix's arrival to the Look that used it (agent's clock), over fixes not silent."""
    fix_lag_ms_max: float = 0.0
    """Vehicle time at the Look minus the fix's time_boot_ms, over fixes not silent (a shared clock)."""
    silent_seen: int = 0
    """Neighbour entries seen silent at Looks (kept at their last fix)."""

    def as_dict(self, table: NeighbourTable) -> dict[str, Any]:
        mean = self.fix_age_s_sum / self.fixes_used if self.fixes_used else 0.0
        return {"looks": self.looks, "looks_waited": self.looks_waited, "wait_s_max": round(self.wait_s_max, 3),
                "fixes_used": self.fixes_used, "fix_age_s_mean": round(mean, 4),
                "fix_age_s_max": round(self.fix_age_s_max, 3), "fix_lag_ms_max": self.fix_lag_ms_max,
                "silent_seen": self.silent_seen, "fixes_in": table.fixes_in, "fixes_stale": table.fixes_stale,
                "neighbours": len(table.fixes)}

@dataclass
class _Corruption:
    case: int
    start_ms: int
    end_ms: int
    rng: np.random.Generator
    applied_at_start: bool = False


@dataclass
class AgentCore:
    """State of one onboard agent: the vehicle as seen on its link, and the algorithm's memory."""

    algorithm: Algorithm
    params: Any
    config: AgentConfig
    stats: AgentStats = field(default_factory=AgentStats)

    def __post_init__(self) -> None:
        c = self.config
        if c.perception not in PERCEPTIONS:
            raise ValueError(f"perception must be one of {PERCEPTIONS}, got {c.perception!r}")
        if c.look not in LOOK_TRIGGERS:
            raise ValueError(f"look must be one of {LOOK_TRIGGERS}, got {c.look!r}")
        if c.perception == "telemetry" and c.look == "own-clock" and not c.look_rate_hz > 0:
            raise ValueError("own-clock Looks need look_rate_hz > 0")
        self.telemetry = c.perception == "telemetry"
        self.table = NeighbourTable(c.sysid, c.silence_s, c.keep_silent, c.range_m, c.shared_origin)
        self.tstats = TelemetryStats()
        self.own_ne: np.ndarray | None = None
        self._own_ms = -1
        self._clock_start_ms = 0
        """Vehicle time when the agent first heard it: the swarm is listened to from then on."""
        self._pending: tuple[int, int] | None = None
        """The Look waiting for fresh fixes: (look id, its time_boot_ms)."""
        self._pending_since_s = 0.0
        self._next_look_ms: int | None = None
        self._ready_since_ms: int | None = None
        self._own_looks = 0
        self._rng = np.random.default_rng(c.seed)
        self._interval_asked = False
        self._streams_changed = False
        self.assembler = Assembler()
        self.memory: Any = None if self.algorithm.oblivious else self.algorithm.initial_memory(self.params)
        self.sysid: int | None = self.config.sysid
        self.armed = False
        self.mode: int | None = None
        self.altitude_m: float | None = None
        self.home: GeoPoint | None = None
        self.path_xy = np.zeros((0, 2))
        self.obstacles: list[Obstacle] = []
        """The obstacle map in the thesis frame (telemetry), placed once the home is known."""
        self.sim_time_ms = 0
        self.last_heard_s: float | None = None
        self.link_up = False
        self.corruptions: list[_Corruption] = []
        self.last_report: Report | None = None
        self.last_destination: np.ndarray | None = None
        self._last_own = np.zeros(2)
        self._announced_flying = False
        self._heartbeat_ms = 0
        self._answered_id: int | None = None
        self._ignored_id: int | None = None
        self._answer: list[Outgoing] = []
        """The last snapshot answered and its answer (setpoint and beliefs), repeated if it is resent."""
        self.notes: list[dict[str, Any]] = []  # things worth a line in the agent's log (faults received)
        self.rate_monitor = (None if c.look_interval_s is None
                             else LookRateMonitor(*c.look_interval_s, tolerance_s=c.look_tolerance_s))

    def belief_summary(self) -> dict[str, Any]:
        """What the last activation believed, for status lines: leader or not, how many suspected."""
        r = self.last_report
        if r is None:
            return {"is_leader": None, "suspected": None}
        is_leader = None
        if r.leader is not None:
            is_leader = bool(np.abs(np.asarray(r.leader, dtype=np.float64) - self._last_own).max() <= 1e-6)
        suspected = None if r.suspected is None else len(np.asarray(r.suspected).reshape(-1, 2))
        return {"is_leader": is_leader, "suspected": suspected}

    # -- inputs ---------------------------------------------------------------------------------
    @property
    def flying(self) -> bool:
        """Armed, in GUIDED and within tolerance of the mission altitude: ready to flock."""
        return (
            self.armed
            and self.mode == CopterMode.GUIDED
            and self.altitude_m is not None
            and abs(self.altitude_m - self.config.altitude_m) <= self.config.altitude_tolerance_m
        )

    def receive(self, msg: Any, now_s: float) -> list[Outgoing]:
        """Feed one decoded message from the vehicle's companion link."""
        kind = msg.get_type()
        src_sys, src_comp = msg.get_srcSystem(), msg.get_srcComponent()
        if kind == "BAD_DATA":
            return []
        if self.sysid is None and kind == "HEARTBEAT" and src_comp == AUTOPILOT_COMPID:
            self.sysid = src_sys
            self.table.own_sysid = src_sys
        if src_sys != self.sysid or src_comp != AUTOPILOT_COMPID:
            return []
        self.last_heard_s = now_s
        out: list[Outgoing] = []
        if not self.link_up:
            self.link_up = True
            out.extend(self._streams_off())  # again after a link loss: a rebooted autopilot forgot
        if kind == "HEARTBEAT":
            self.armed = bool(msg.base_mode & MAV_MODE_FLAG_SAFETY_ARMED)
            self.mode = int(msg.custom_mode)
        elif kind == "LOCAL_POSITION_NED":
            self.altitude_m = -float(msg.z)
            if self.telemetry and int(msg.time_boot_ms) >= self._own_ms:
                if self._own_ms < 0:
                    self._clock_start_ms = int(msg.time_boot_ms)
                self._own_ms = int(msg.time_boot_ms)
                self.own_ne = np.array([float(msg.x), float(msg.y)])
                self.sim_time_ms = max(self.sim_time_ms, int(msg.time_boot_ms))
        elif kind == "GLOBAL_POSITION_INT" and self.telemetry:
            self.sim_time_ms = max(self.sim_time_ms, int(msg.time_boot_ms))
        elif kind == "FLOCK_LOOK" and self.telemetry and self.config.look == "scheduler":
            self.sim_time_ms = max(self.sim_time_ms, int(msg.time_boot_ms))
            look_id = int(msg.look_id)
            if look_id == self._answered_id:
                if self.flying and self.link_up:  # resent: our answer was lost; the same answer again
                    self.stats.answers_repeated += 1
                    out.extend(self._answer)
            elif self._pending is None or self._pending[0] != look_id:
                self._pending = (look_id, int(msg.time_boot_ms))
                self._pending_since_s = self.clock_s
        elif kind in ("GPS_GLOBAL_ORIGIN", "HOME_POSITION"):
            if self.home is None:
                self._set_home(msg.latitude / 1e7, msg.longitude / 1e7, msg.altitude / 1000.0)
        elif kind == "SYSTEM_TIME":
            self.sim_time_ms = max(self.sim_time_ms, int(msg.time_boot_ms))
        elif kind == "FLOCK_SNAPSHOT":
            self.sim_time_ms = max(self.sim_time_ms, int(msg.time_boot_ms))
            if int(msg.snapshot_id) == self._answered_id:
                # resent because our answer did not arrive: the same answer again, not a new activation
                # (and none while we hold: not flying, or the link was lost)
                if int(msg.part_index) == 0 and self.flying and self.link_up:
                    self.stats.answers_repeated += 1
                    out.extend(self._answer)
            else:
                snap = self.assembler.add(msg)
                if snap is not None:
                    if snap.snapshot_id != self._ignored_id:  # a resent copy of one we ignored counts once
                        self.stats.snapshots_completed += 1
                    out.extend(self._activate(snap))
        elif kind == "FLOCK_AGENT_FAULT":
            self._add_fault(msg)
        if kind != "FLOCK_SNAPSHOT":
            self._corrupt_if_due(at_window_start=True)
        if self.telemetry:
            out.extend(self._ask_own_position())
            out.extend(self._look_if_due())
        period_ms = TELEMETRY_HEARTBEAT_PERIOD_MS if self.telemetry else HEARTBEAT_PERIOD_MS
        if self._ready() != self._announced_flying or self.sim_time_ms - self._heartbeat_ms >= period_ms:
            # at once when we become (in)active, and at 1 Hz of the vehicle's clock, which may run
            # faster than ours: a link that stops hearing us stops streaming to us
            out.extend(self.heartbeat())
        return out

    @property
    def clock_s(self) -> float:
        """The agent's clock: its vehicle's time (time_boot_ms), seconds."""
        return self.sim_time_ms / 1000.0

    def receive_swarm(self, msg: Any) -> list[Outgoing]:
        """Feed one decoded message from the swarm channel (telemetry perception): a neighbour's fix.

        Nothing is taken before the vehicle has told the agent its time: a fix stamped with a clock
        that has not started would read as old, and its sender as silent, at the first Look."""
        if self._own_ms < 0:
            return []
        kind = msg.get_type()
        if kind == "GLOBAL_POSITION_INT":
            self.table.add_global(msg.get_srcSystem(), int(msg.time_boot_ms), msg.lat / 1e7, msg.lon / 1e7,
                                  msg.alt / 1000.0, self.clock_s, msg.relative_alt / 1000.0)
        elif kind == "LOCAL_POSITION_NED":
            self.table.add_local(msg.get_srcSystem(), int(msg.time_boot_ms), float(msg.x), float(msg.y), self.clock_s)
        elif kind == "HEARTBEAT" and msg.get_srcComponent() == AGENT_COMPID:
            self.table.add_agent_heartbeat(msg.get_srcSystem(), int(msg.system_status) == MAV_STATE_ACTIVE)
        return self._look_if_due() if self.telemetry else []

    def reads(self) -> tuple[str, ...]:
        """The messages `receive` reads from the vehicle's link: every other one may go undecoded."""
        return COMPANION_READS + (TELEMETRY_READS if self.telemetry else ())

    def _streams_off(self) -> list[Outgoing]:
        """SET_MESSAGE_INTERVAL -1 (off) for each autopilot stream the agent does not read."""
        if self.sysid is None:
            return []
        reads = self.reads()
        self._streams_changed = True
        return [self._command(MAV_CMD_SET_MESSAGE_INTERVAL, float(msg_id(name)), STREAM_OFF)
                for name in AUTOPILOT_STREAMS if name not in reads]

    def streams_restored(self) -> list[Outgoing]:
        """At exit: every stream rate the agent changed back at its default (interval 0), so that whoever
        else shares the link (a ground station behind a router on the companion) gets them again."""
        if self.sysid is None or not self._streams_changed:
            return []
        names = [name for name in AUTOPILOT_STREAMS if name not in self.reads()]
        names += ["LOCAL_POSITION_NED"] if self._interval_asked else []
        return [self._command(MAV_CMD_SET_MESSAGE_INTERVAL, float(msg_id(name)), STREAM_DEFAULT) for name in names]

    def _ask_own_position(self) -> list[Outgoing]:
        """Once: LOCAL_POSITION_NED at OWN_POSITION_HZ, and HOME_POSITION now (it streams at 0.2 Hz)."""
        if self._interval_asked or self.sysid is None:
            return []
        self._interval_asked = True
        return [self._command(MAV_CMD_SET_MESSAGE_INTERVAL, 32.0, 1e6 / OWN_POSITION_HZ),  # 32: LOCAL_POSITION_NED
                self._command(MAV_CMD_REQUEST_MESSAGE, 242.0)]  # 242: HOME_POSITION

    def _command(self, command: int, param1: float, param2: float = 0.0) -> Outgoing:
        return Outgoing("COMMAND_LONG", {
            "target_system": self.sysid, "target_component": AUTOPILOT_COMPID, "command": command,
            "confirmation": 0, "param1": param1, "param2": param2, "param3": 0.0, "param4": 0.0, "param5": 0.0,
            "param6": 0.0, "param7": 0.0})

    def _look_if_due(self) -> list[Outgoing]:
        """Telemetry perception: start a Look on the agent's own clock when due, and run the pending
        Look once every neighbour has news or is silent (neighbours.py)."""
        now = self.clock_s
        ready = self._ready() and self.link_up
        if self.config.look == "own-clock":
            if not ready:
                self._next_look_ms = None
            elif self._pending is None:
                if self._next_look_ms is None:
                    if not self._everyone_started():
                        return []
                    self._next_look_ms = self.sim_time_ms + self._look_period_ms()
                    self.notes.append({"event": "looks_begin", "neighbours": len(self.table.fixes),
                                       "agents_active": sorted(s for s, a in self.table.agents_active.items() if a),
                                       "ready_since_ms": self._ready_since_ms})
                elif self.sim_time_ms >= self._next_look_ms:
                    self._own_looks += 1
                    self._pending = (self._own_looks, self.sim_time_ms)
                    self._pending_since_s = now
        # in whole milliseconds of the vehicle's clock, so that a fix exactly at the bound counts
        wait_ms = round((self.config.latency_s + OWN_CLOCK_STEP_S) * 1000)
        news_after = (round(self._pending_since_s * 1000) + wait_ms) / 1000
        if self._pending is None or not ready or not self.table.complete(now, news_after):
            return []
        look_id, look_ms = self._pending
        self._pending = None
        waited = now - self._pending_since_s
        if waited > 0:
            self.tstats.looks_waited += 1
            self.tstats.wait_s_max = max(self.tstats.wait_s_max, waited)
        if self.config.look == "own-clock":
            self._next_look_ms = self.sim_time_ms + self._look_period_ms()
        own = ned_to_thesis(self.own_ne)
        seen = self.table.look(own, now, self.sim_time_ms)
        st = self.tstats
        st.looks += 1
        live = seen.ages_s < self.table.silence_s
        st.fixes_used += int(live.sum())
        st.fix_age_s_sum += float(seen.ages_s[live].sum())
        if live.any():
            st.fix_age_s_max = max(st.fix_age_s_max, float(seen.ages_s[live].max()))
            st.fix_lag_ms_max = max(st.fix_lag_ms_max, float(seen.fix_lags_ms[live].max()))
        st.silent_seen += seen.silent
        snapshot = Snapshot(seen.points, seen.own, self._obstacle_points(seen.own), self.path_xy)
        self.notes.append({"event": "look", "look_id": look_id, "waited_s": round(waited, 3),
                           "neighbours": len(seen.ages_s), "silent": seen.silent,
                           "age_s_max": round(float(seen.ages_s[live].max()), 3) if live.any() else None,
                           "lag_ms_max": float(seen.fix_lags_ms[live].max()) if live.any() else None})
        return self._step(snapshot, look_id, look_ms)

    def _everyone_started(self) -> bool:
        """own-clock: Looks begin once every neighbour heard is at mission altitude with its agent ACTIVE,
        or START_WAIT_S of vehicle time after this agent was ready (a swarm channel that carries no
        agent HEARTBEAT): all robots start together, as Algorithm 1 assumes (docs/thesis-notes.md,
        own-clock Looks)."""
        if self._ready_since_ms is None:
            self._ready_since_ms = self.sim_time_ms
        if self.sim_time_ms - self._ready_since_ms >= START_WAIT_S * 1000:
            return True
        c = self.config
        if self.sim_time_ms - self._clock_start_ms < c.silence_s * 1000:
            return False  # not listened long enough to have heard every neighbour that is not silent
        return not self.table.not_started(c.altitude_m, c.altitude_tolerance_m, self.clock_s)

    def _obstacle_points(self, own: np.ndarray) -> np.ndarray:
        """The nearest point of each mapped obstacle within range_m of `own` (thesis frame)."""
        pts = [q for q in (o.nearest_point(own) for o in self.obstacles)
               if math.hypot(*(q - own)) <= self.config.range_m]
        return np.asarray(pts, dtype=np.float64).reshape(-1, 2)

    def _look_period_ms(self) -> int:
        c = self.config
        factor = 1.0 + c.look_jitter * float(self._rng.uniform(-1.0, 1.0))
        return max(1, round(1000.0 / c.look_rate_hz * factor))

    def tick(self, now_s: float) -> list[Outgoing]:
        """Called by the shell about once a second: our HEARTBEAT, and link supervision."""
        if self.link_up and self.last_heard_s is not None and now_s - self.last_heard_s > self.config.link_timeout_s:
            self.link_up = False
            self.stats.link_losses += 1
            self.armed = False  # hold: no setpoint until the vehicle is heard flying again
        return self.heartbeat()

    def heartbeat(self) -> list[Outgoing]:
        """Our HEARTBEAT: ACTIVE while flocking, STANDBY otherwise. Before the vehicle is heard,
        it is also what makes the vehicle's link start streaming to us."""
        active = self._ready() and self.link_up
        self._announced_flying = self._ready()
        self._heartbeat_ms = self.sim_time_ms
        status = MAV_STATE_ACTIVE if active else MAV_STATE_STANDBY
        return [Outgoing("HEARTBEAT", {"type": MAV_TYPE_ONBOARD_CONTROLLER, "autopilot": MAV_AUTOPILOT_INVALID,
                                       "base_mode": 0, "custom_mode": 0, "system_status": status,
                                       "mavlink_version": 3})]

    def _ready(self) -> bool:
        """Flying, and with telemetry perception also able to Look (its home and own position known):
        what our HEARTBEAT announces as ACTIVE, which other agents wait for before their first Look."""
        if not self.telemetry:
            return self.flying
        return self.flying and self.sysid is not None and self.own_ne is not None and self.home is not None

    def _set_home(self, lat: float, lon: float, alt: float) -> None:
        self.home = GeoPoint(lat, lon, alt)
        self.table.set_home(self.home)
        self.obstacles = [place_obstacle(o, TangentPlane(self.home)) for o in self.config.obstacles_latlon]
        if self.config.path_latlon:
            plane = TangentPlane(self.home)
            lat_a = np.array([p[0] for p in self.config.path_latlon])
            lon_a = np.array([p[1] for p in self.config.path_latlon])
            north, east, _ = plane.to_local(lat_a, lon_a)
            self.path_xy = ned_to_thesis(np.stack([np.atleast_1d(north), np.atleast_1d(east)], axis=-1))

    def _add_fault(self, msg: Any) -> None:
        accepted = int(msg.kind) == MEMORY_CORRUPTION and 1 <= int(msg.variant) <= 4
        if accepted:
            self.corruptions.append(_Corruption(int(msg.variant), int(msg.start_ms), int(msg.end_ms),
                                                np.random.default_rng(int(msg.seed))))
        self.notes.append({"event": "fault", "kind": int(msg.kind), "case": int(msg.variant),
                           "start_ms": int(msg.start_ms), "end_ms": int(msg.end_ms), "accepted": accepted})

    def _corrupt_if_due(self, at_window_start: bool = False) -> None:
        """Corrupt the memory while the agent waits, inside a fault window (thesis 6.1)."""
        for c in self.corruptions:
            if not c.start_ms <= self.sim_time_ms <= c.end_ms:
                continue
            if at_window_start:
                if c.applied_at_start:
                    continue
                c.applied_at_start = True
            self.memory = corrupt_memory(self.memory, c.case, c.rng)
            self.stats.corruptions += 1

    # -- the activation -------------------------------------------------------------------------
    def to_snapshot(self, snap: WireSnapshot) -> Snapshot:
        """The wire snapshot in the thesis frame, own position included, in position-only order."""
        own = ned_to_thesis(snap.own_ned)
        robots = ned_to_thesis(snap.robots_ned).reshape(-1, 2)
        points = np.vstack([robots, own[None, :]])
        points = points[canonical_order(points)]
        obstacles = ned_to_thesis(snap.obstacles_ned).reshape(-1, 2)
        return Snapshot(points, own, obstacles, self.path_xy)

    def _activate(self, snap: WireSnapshot) -> list[Outgoing]:
        if not self.flying or self.sysid is None or (self.config.path_latlon and self.home is None):
            if snap.snapshot_id != self._ignored_id:
                self.stats.snapshots_ignored += 1
                self._ignored_id = snap.snapshot_id
            self.assembler.reopen()  # a resent copy may find us ready
            return []
        return self._step(self.to_snapshot(snap), snap.snapshot_id, snap.time_boot_ms)

    def _step(self, snapshot: Snapshot, snapshot_id: int, time_boot_ms: int) -> list[Outgoing]:
        """One activation on `snapshot` (thesis frame): the step, the setpoint and the beliefs."""
        try:
            result = self.algorithm.step(snapshot, self.memory, self.params)
            dest = np.asarray(result.destination, dtype=np.float64)
            if dest.shape != (2,) or not (math.isfinite(dest[0]) and math.isfinite(dest[1])):
                raise ValueError(f"non-finite destination {dest!r}")
            _check_report(result.report)
        except Exception:  # an algorithm fault must not take the vehicle's agent down; hold instead
            self.stats.step_errors += 1
            return []
        self.memory = result.memory
        self.stats.activations += 1
        if self.rate_monitor is not None and (v := self.rate_monitor.look(time_boot_ms / 1000)) is not None:
            self.stats.look_rate_violations += 1
            self.notes.append({"event": "look_rate", "warning": v.describe(), **self.rate_monitor.counters()})
        self.last_report = result.report
        self._last_own = snapshot.own
        self.last_destination = dest
        east, north = dest.tolist()  # thesis x east, y north (frames.thesis_to_ned, without an array)
        out = [Outgoing("SET_POSITION_TARGET_LOCAL_NED", {
            "time_boot_ms": time_boot_ms, "target_system": self.sysid, "target_component": AUTOPILOT_COMPID,
            "coordinate_frame": MAV_FRAME_LOCAL_NED, "type_mask": POSITION_ONLY_TYPE_MASK,
            "x": north, "y": east, "z": -self.config.altitude_m,
            "vx": 0.0, "vy": 0.0, "vz": 0.0, "afx": 0.0, "afy": 0.0, "afz": 0.0, "yaw": 0.0, "yaw_rate": 0.0})]
        self.stats.setpoints += 1
        out.extend(self._beliefs(snapshot_id, time_boot_ms, snapshot, (north, east), result.report))
        self._answered_id, self._answer = snapshot_id, out
        self._corrupt_if_due()
        return out

    def _beliefs(self, snapshot_id: int, time_boot_ms: int, snapshot: Snapshot, dest_ne: tuple[float, float],
                 report: Report | None) -> list[Outgoing]:
        """FLOCK_AGENT_BELIEF (and FLOCK_AGENT_SUSPECTED parts) of one activation; points in NED."""
        nan = float("nan")
        flags = 0
        rank, count = 0, 0
        leader_ne = (nan, nan)
        target_ne = (nan, nan)
        suspected = np.zeros((0, 2))
        if report is not None:
            if report.rank_sequence is not None and len(report.rank_sequence):
                seq = np.asarray(report.rank_sequence).reshape(-1, 2)
                count = len(seq)
                d = np.abs(seq - snapshot.own).max(axis=1)
                if d.min() <= 1e-6:
                    rank = int(d.argmin())
                    flags |= BELIEF_HAS_RANK
                    if rank == 0:
                        flags |= BELIEF_IS_LEADER
            if report.leader is not None:
                e, n = np.asarray(report.leader, dtype=np.float64).tolist()
                leader_ne = (n, e)
                flags |= BELIEF_HAS_LEADER
            if report.target is not None:
                e, n = np.asarray(report.target, dtype=np.float64).tolist()
                target_ne = (n, e)
                flags |= BELIEF_HAS_TARGET
            if report.suspected is not None:
                suspected = np.asarray(report.suspected, dtype=np.float64).reshape(-1, 2)
        dn, de = dest_ne
        out = [Outgoing("FLOCK_AGENT_BELIEF", {
            "memory_digest": memory_digest(self.memory), "time_boot_ms": time_boot_ms,
            "snapshot_id": snapshot_id, "activation_count": self.stats.activations,
            "leader_x": leader_ne[0], "leader_y": leader_ne[1], "target_x": target_ne[0], "target_y": target_ne[1],
            "destination_x": dn, "destination_y": de, "rank": rank, "robot_count": count,
            "suspected_count": len(suspected), "flags": flags})]
        if not len(suspected):
            return out
        ned = thesis_to_ned(suspected).reshape(-1, 2)
        parts = max(1, math.ceil(len(ned) / SUSPECTED_PER_PART))
        for i in range(parts):
            chunk = ned[i * SUSPECTED_PER_PART:(i + 1) * SUSPECTED_PER_PART]
            xs = [float(v) for v in chunk[:, 0]] + [0.0] * (SUSPECTED_PER_PART - len(chunk))
            ys = [float(v) for v in chunk[:, 1]] + [0.0] * (SUSPECTED_PER_PART - len(chunk))
            out.append(Outgoing("FLOCK_AGENT_SUSPECTED", {"snapshot_id": snapshot_id, "x": xs, "y": ys,
                                                          "part_index": i, "part_count": parts,
                                                          "count": len(chunk)}))
        return out


def msg_id(name: str) -> int:
    """The message id of `name` in our dialect."""
    (mid,) = ids_of((name,))
    return mid


def place_obstacle(spec: dict[str, Any], plane: TangentPlane) -> Obstacle:
    """A mapped obstacle (lat/lon) in the thesis frame about `plane`'s origin."""
    def xy(lat: float, lon: float) -> tuple[float, float]:
        north, east, _ = plane.to_local(lat, lon)
        x, y = ned_to_thesis(np.array([north, east]))
        return float(x), float(y)

    if spec.get("type") == "disc":
        return Disc(xy(float(spec["lat_deg"]), float(spec["lon_deg"])), float(spec["radius_m"]))
    if spec.get("type") == "polygon":
        return ConvexPolygon(tuple(xy(float(la), float(lo)) for la, lo in spec["vertices_latlon"]))
    raise ValueError(f"obstacle type must be disc or polygon: {spec!r}")


def memory_digest(memory: Any) -> int:
    """A 64-bit digest of an algorithm memory (0 for none), so logs can show when memories differ."""
    if memory is None:
        return 0
    parts: list[bytes] = []
    _feed(parts, memory)
    # one call over the parts joined: the digest of a stream does not depend on how it was fed
    return int.from_bytes(hashlib.blake2b(b"".join(parts), digest_size=8).digest(), "little")


def _feed(parts: list[bytes], value: Any) -> None:
    """Append the bytes that stand for `value` (arrays by shape and contents, dataclasses field by field)."""
    if isinstance(value, np.ndarray):
        parts.append(str(value.shape).encode())
        parts.append(value.tobytes())  # C order, as the contiguous copy's bytes
    elif hasattr(value, "__dataclass_fields__"):
        for name in value.__dataclass_fields__:
            parts.append(name.encode())
            _feed(parts, getattr(value, name))
    elif isinstance(value, tuple | list):
        for x in value:
            _feed(parts, x)
    else:
        parts.append(repr(value).encode())


def _check_report(report: Report | None) -> None:
    """Raise ValueError unless `report` has the shapes Report documents (points (2,), sequences of pairs):
    a plugin that breaks them is an algorithm fault (the activation holds), not the agent's end."""
    if report is None:
        return
    for name in ("leader", "target"):
        point = getattr(report, name)
        if point is not None and np.shape(point) != (2,):
            raise ValueError(f"report.{name} of shape {np.shape(point)}, not (2,)")
    for name in ("rank_sequence", "suspected"):
        points = getattr(report, name)
        if points is not None:
            np.asarray(points, dtype=np.float64).reshape(-1, 2)  # as _beliefs reads them; raises if it cannot
