"""ArduCopter's personality: commands, modes, setpoints, parameters and housekeeping, for a fleet.

Inbound MAVLink messages are dispatched by type (`_HANDLERS`) and commands by id (`_COMMANDS`);
life-cycle changes go through lifecycle.TRANSITIONS. Replies are returned, never sent from here:
the simulator's shell carries them. The per-frame `update` detects events (takeoff done,
touchdown, timeouts) for the whole fleet with numpy.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from flock_mav.protocol import codec, units
from flock_mav.protocol.dialect import mavlink
from flock_mav.protocol.geodesy import TangentPlane
from flock_mav.protocol.identity import AUTOPILOT_COMPID
from flock_mav.protocol.link_security import StoredKey
from flock_mav.protocol.modes import CopterMode, mode_name
from sim_vehicle import fence, lifecycle, setpoints
from sim_vehicle import mission_service as ms
from sim_vehicle.auto_mission import AutoMission
from sim_vehicle.control import (
    H_ACCEL,
    H_BRAKE,
    H_IDLE,
    H_POSITION,
    H_VELOCITY,
    V_ALTITUDE,
    V_FALL,
    V_GROUND,
    V_LAND,
    all_of,
    any_of,
    lean_limited_accel,
    stopping_point,
)
from sim_vehicle.lifecycle import Event
from sim_vehicle.params import INDEX, TABLE, ParamStore
from sim_vehicle.state import AIRBORNE, GUIDED, FleetState, Phase
from sim_vehicle.state import FALLING as P_FALLING
from sim_vehicle.state import FLYING as P_FLYING
from sim_vehicle.state import GROUND_ARMED as P_GROUND_ARMED
from sim_vehicle.state import LANDING as P_LANDING
from sim_vehicle.state import TAKEOFF as P_TAKEOFF
from sim_vehicle.telemetry import (
    MAX_INTERVAL_US,
    ON_REQUEST,
    STREAM_OF_ID,
    STREAMS,
    StreamRates,
    TelemetryBuilder,
    data_stream_streams,
)

R = mavlink
ACCEPTED = R.MAV_RESULT_ACCEPTED
DENIED = R.MAV_RESULT_DENIED
FAILED = R.MAV_RESULT_FAILED
UNSUPPORTED = R.MAV_RESULT_UNSUPPORTED
FORCE_DISARM_MAGIC = 21196
TAKEOFF_DONE_M = 0.1
RTL_HOME_RADIUS_M = 1.0
FTP_NAK = 129
FTP_ERROR_FILE_NOT_FOUND = 10
STATUSTEXT_REPEAT_US = 1_000_000
_LOCAL_FIELDS = codec.spec("SET_POSITION_TARGET_LOCAL_NED").wire_fields
_LOCAL_XYZ_VXYZ_YAW = tuple(_LOCAL_FIELDS.index(k) for k in ("x", "y", "z", "vx", "vy", "vz", "yaw"))
_LOCAL_MASK, _LOCAL_FRAME, _LOCAL_TS, _LOCAL_TC = (
    _LOCAL_FIELDS.index(k) for k in ("type_mask", "coordinate_frame", "target_system", "target_component"))
"""Columns of SET_POSITION_TARGET_LOCAL_NED's wire fields (plain_local_setpoints reads them in bulk)."""
AUTO = int(CopterMode.AUTO)
_AIRBORNE = np.zeros(len(Phase), dtype=bool)
_AIRBORNE[[int(p) for p in AIRBORNE]] = True
"""Whether each phase (index) is airborne: a lookup, cheaper each frame than np.isin."""


@dataclass(frozen=True)
class Reply:
    """A message to send: on the link the request came from, or on every link (`everywhere`)."""

    spec: codec.MessageSpec
    payload: bytes
    everywhere: bool = False


@dataclass(frozen=True)
class SetpointAnswer:
    """A setpoint the vehicle accepted: its position target in LOCAL_NED, if it had one."""

    position_local: tuple[float, float, float] | None


@dataclass
class Handled:
    """What handling one inbound message produced."""

    replies: list[Reply] = field(default_factory=list)
    setpoint: SetpointAnswer | None = None
    error: Exception | None = None
    """An exception a handler raised after its replies were settled (to be logged by the caller)."""


def reply(name: str, everywhere: bool = False, **fields: Any) -> Reply:
    """A Reply of message `name` from field values."""
    spec = codec.spec(name)
    return Reply(spec, codec.payload(spec, fields), everywhere)


@dataclass(frozen=True)
class _Cmd:
    """A COMMAND_LONG or COMMAND_INT, normalised."""

    command: int
    p: tuple[float, float, float, float, float, float, float]
    frame: int
    is_int: bool
    source: tuple[int, int]


class Autopilot:
    """The autopilot of every vehicle of the fleet (state lives in FleetState arrays)."""

    def __init__(
        self,
        fleet: FleetState,
        params: ParamStore,
        rates: StreamRates,
        builder: TelemetryBuilder,
        plane: TangentPlane,
        sysids: np.ndarray,
    ) -> None:
        self.fleet = fleet
        self.params = params
        self.rates = rates
        self.builder = builder
        self.plane = plane
        self.sysids = sysids
        self.now_us = 0
        self._texts: dict[tuple[int, str], int] = {}
        self._limits_version = -1
        self.auto = AutoMission(fleet.n)
        builder.mission = self.auto
        for i in range(fleet.n):
            self.auto.missions[i].set_home(self._home_item(i))
        self._mission_link = [0] * fleet.n
        self._uploads: set[int] = set()
        """Vehicles with a mission upload in progress (their requests are resent by `update`)."""
        """The link each vehicle's latest mission upload came on (where its resends go)."""
        self.outbox: list[tuple[int, int | None, Reply]] = []
        """(vehicle, link or None for every link, reply) produced outside `handle` (by `update`)."""
        self.key_stores: list[Any] = []
        """Each vehicle's signing key storage (links.KeyStore), attached by the shell; none: SETUP_SIGNING
        is refused."""
        self.refresh_limits()

    def _home_item(self, i: int) -> ms.MissionItem:
        """Mission item 0: home, as ArduPilot reports it (absolute altitude)."""
        b = self.builder
        return ms.MissionItem(0, R.MAV_FRAME_GLOBAL, ms.NAV_WAYPOINT, x=int(b.home_pos_lat_e7[i]),
                              y=int(b.home_pos_lon_e7[i]), z=float(b.home_alt_m[i]))

    def drain(self) -> list[tuple[int, int | None, Reply]]:
        """Take the replies `update` (and AUTO) produced: (vehicle, link or None = every link, reply)."""
        for i, name, fields in self.auto.reports:
            self.outbox.append((i, None, reply(name, everywhere=True, **fields)))
        self.auto.reports.clear()
        out, self.outbox = self.outbox, []
        return out

    # ---- limits from parameters -------------------------------------------------------------
    def refresh_limits(self) -> None:
        """Re-read the parameters the controller uses (after any PARAM_SET)."""
        if self._limits_version == self.params.version:
            return
        p, f = self.params, self.fleet
        f.speed_max_m_s[:] = p.column("WPNAV_SPEED") / 100.0
        f.accel_max_m_s2[:] = p.column("WPNAV_ACCEL") / 100.0
        f.speed_up_m_s[:] = p.column("WPNAV_SPEED_UP") / 100.0
        f.speed_down_m_s[:] = p.column("WPNAV_SPEED_DN") / 100.0
        f.land_speed_m_s[:] = p.column("LAND_SPEED") / 100.0
        f.lean_accel_m_s2[:] = [lean_limited_accel(math.radians(a / 100.0)) for a in p.column("ANGLE_MAX")]
        self._disarm_delay_us = (p.column("DISARM_DELAY") * 1e6).astype(np.int64)
        self._guided_timeout_us = (p.column("GUID_TIMEOUT") * 1e6).astype(np.int64)
        f.fence_enabled[:] = p.column("FENCE_ENABLE") != 0
        self._limits_version = p.version

    # ---- life cycle (table driven) ---------------------------------------------------------
    def fire(self, i: int, event: Event) -> bool:
        """Apply `event` to vehicle i if lifecycle.TRANSITIONS allows it; True when it did."""
        phase = Phase(int(self.fleet.phase[i]))
        nxt = lifecycle.next_phase(phase, event)
        if nxt is None:
            return False
        self.fleet.phase[i] = int(nxt)
        self._ENTER[nxt](self, i)
        return True

    def _enter_ground_disarmed(self, i: int) -> None:
        f = self.fleet
        f.armed[i] = False
        f.h_mode[i], f.v_mode[i] = H_IDLE, V_GROUND
        f.alt_m[i], f.climb_m_s[i] = 0.0, 0.0

    def _enter_ground_armed(self, i: int) -> None:
        f = self.fleet
        f.armed[i] = True
        f.h_mode[i], f.v_mode[i] = H_IDLE, V_GROUND
        f.landed_since_us[i] = self.now_us

    def _enter_takeoff(self, i: int) -> None:
        f = self.fleet
        self._hold_here(i, brake=False)
        f.v_mode[i] = V_ALTITUDE
        f.target_alt_m[i] = f.takeoff_alt_m[i]

    def _enter_flying(self, i: int) -> None:
        f = self.fleet
        f.v_mode[i] = V_ALTITUDE
        if f.h_mode[i] == H_IDLE:
            self._hold_here(i, brake=False)

    def _enter_landing(self, i: int) -> None:
        f = self.fleet
        self._hold_here(i, brake=False)
        f.v_mode[i] = V_LAND

    def _enter_falling(self, i: int) -> None:
        f = self.fleet
        f.armed[i] = False
        f.h_mode[i], f.v_mode[i] = H_ACCEL, V_FALL
        f.target_acc_ne[i] = 0.0

    def _enter_crashed(self, i: int) -> None:
        f = self.fleet
        f.crashed[i] = True
        f.h_mode[i] = H_ACCEL
        f.target_acc_ne[i] = 0.0
        f.climb_m_s[i] = 0.0
        f.vel_ne[i] = 0.0

    _ENTER: dict[Phase, Callable[[Autopilot, int], None]] = {
        Phase.GROUND_DISARMED: _enter_ground_disarmed,
        Phase.GROUND_ARMED: _enter_ground_armed,
        Phase.TAKEOFF: _enter_takeoff,
        Phase.FLYING: _enter_flying,
        Phase.LANDING: _enter_landing,
        Phase.FALLING: _enter_falling,
        Phase.CRASHED: _enter_crashed,
    }

    def _hold_here(self, i: int, brake: bool) -> None:
        """Hold position: at the stopping point (LOITER, GUIDED) or after braking hard (BRAKE)."""
        f = self.fleet
        f.target_vel_ne[i] = 0.0
        f.target_acc_ne[i] = 0.0
        f.target_type_mask[i] = setpoints.POSITION_ONLY
        if brake:
            f.h_mode[i] = H_BRAKE
            f.target_ne[i] = f.pos_ne[i]
        else:
            f.h_mode[i] = H_POSITION
            a = f.accel_max_m_s2[i : i + 1]
            f.target_ne[i] = stopping_point(f.pos_ne[i : i + 1], f.vel_ne[i : i + 1], a)[0]

    # ---- modes ------------------------------------------------------------------------------
    def set_mode(self, i: int, number: int) -> tuple[int, str]:
        """Switch vehicle i to ArduCopter mode `number`: (MAV_RESULT, reason)."""
        f = self.fleet
        try:
            mode = CopterMode(number)
        except ValueError:
            return FAILED, f"Mode change failed: unknown mode {number}"
        spec = lifecycle.MODES.get(mode)
        if spec is None:
            return FAILED, f"Mode change to {mode.name} failed: not supported here"
        if f.mode[i] == mode:
            return ACCEPTED, ""
        if spec.entry == lifecycle.AUTO:
            why = self.auto.refusal(self, i)
            if why:
                return FAILED, why
        f.mode[i] = int(mode)
        f.rtl_stage[i] = 0
        phase = Phase(int(f.phase[i]))
        if phase == P_GROUND_ARMED and spec.entry in (lifecycle.LAND, lifecycle.RTL):
            self.fire(i, Event.LAND)
        elif phase in (P_TAKEOFF, P_FLYING, P_LANDING):
            if spec.entry == lifecycle.LAND:
                self.fire(i, Event.LAND)
            elif spec.entry == lifecycle.RTL:
                self.start_rtl(i)
            else:
                self.fire(i, Event.HOLD)
                self._hold_here(i, brake=spec.entry == lifecycle.BRAKE)
                f.v_mode[i] = V_ALTITUDE
                f.target_alt_m[i] = float(f.alt_m[i])
        if spec.entry == lifecycle.AUTO:
            self.auto.start(self, i)
        return ACCEPTED, ""

    def start_rtl(self, i: int) -> None:
        """Begin RTL's climb to RTL_ALT (then the flight home and the landing, in `update`)."""
        f = self.fleet
        self.fire(i, Event.HOLD)
        self._hold_here(i, brake=False)
        f.v_mode[i] = V_ALTITUDE
        f.target_alt_m[i] = max(float(f.alt_m[i]), self.params.get(i, "RTL_ALT") / 100.0)
        f.rtl_stage[i] = 1

    # ---- per-frame housekeeping -------------------------------------------------------------
    def update(self, now_us: int) -> None:
        """Detect the fleet's events at now_us: takeoff done, touchdown, timeouts, RTL stages."""
        self.now_us = now_us
        self.refresh_limits()
        f = self.fleet
        phase = f.phase
        flying = phase == P_FLYING
        if not all_of(flying):
            for i in np.flatnonzero((phase == P_TAKEOFF) & (f.alt_m >= f.takeoff_alt_m - TAKEOFF_DONE_M)):
                self.fire(int(i), Event.REACHED_ALTITUDE)
            down = (phase == P_LANDING) | (phase == P_FALLING)
            for i in np.flatnonzero(down & (f.alt_m <= 0.0) & (f.climb_m_s <= 0.0)):
                self.fire(int(i), Event.TOUCHDOWN)
            delay = self._disarm_delay_us
            idle = (phase == P_GROUND_ARMED) & (delay > 0) & (now_us - f.landed_since_us >= delay)
            for i in np.flatnonzero(idle):
                self.fire(int(i), Event.DISARM_DELAY)
        guided_down = flying & (f.target_alt_m <= 0.0)
        if any_of(guided_down):
            for i in np.flatnonzero(guided_down & (f.alt_m <= 0.0) & (f.climb_m_s <= 0.0)):
                self.fire(int(i), Event.TOUCHDOWN)
        h = f.h_mode
        if not all_of(h == H_POSITION):
            stale = (
                flying
                & ((h == H_VELOCITY) | (h == H_ACCEL))
                & (f.mode == GUIDED)
                & (now_us - f.last_setpoint_us > self._guided_timeout_us)
            )
            for i in np.flatnonzero(stale):
                self._hold_here(int(i), brake=True)
                f.v_mode[i], f.target_alt_m[i] = V_ALTITUDE, f.alt_m[i]
            braking = h == H_BRAKE
            if any_of(braking):
                braked = braking & (np.hypot(f.vel_ne[:, 0], f.vel_ne[:, 1]) < 0.2)
                f.target_ne[braked] = f.pos_ne[braked]
                h[braked] = H_POSITION
        if any_of(f.rtl_stage):
            self._rtl(now_us)
        self._check_fence()
        auto = f.mode == AUTO
        if any_of(auto):
            in_auto = auto & ~f.crashed
            if any_of(in_auto):
                self.auto.update(self, now_us, in_auto)
        for i in list(self._uploads):
            m = self.auto.missions[i]
            self._mission_out(i, self._mission_link[i], m.tick(now_us), self.outbox)
            if not m.uploading:
                self._uploads.discard(i)

    def _check_fence(self) -> None:
        """Find new breaches of the fence and act on them (FENCE_ACTION)."""
        f = self.fleet
        if not any_of(f.fence_enabled) and not any_of(f.fence_breach):
            return
        p = self.params
        flying = _AIRBORNE[f.phase] & f.fence_enabled
        bits = fence.breaches(f.pos_ne - f.home_pos_ne, f.alt_m, p.column("FENCE_RADIUS"),
                              p.column("FENCE_ALT_MAX"), flying)
        fresh = bits & ~f.fence_breach
        f.fence_breach[:] = bits
        if not any_of(fresh):
            return
        for i in np.flatnonzero(fresh).tolist():
            for r in self.text(i, R.MAV_SEVERITY_CRITICAL, fence.describe(int(bits[i]))):
                self.outbox.append((i, None, r))
            action = int(p.get(i, "FENCE_ACTION"))
            if f.mode[i] in (int(CopterMode.RTL), int(CopterMode.LAND)) or f.phase[i] == P_FALLING:
                continue
            if action == fence.ACTION_RTL_OR_LAND:
                self.set_mode(i, int(CopterMode.RTL))
            elif action == fence.ACTION_LAND:
                self.set_mode(i, int(CopterMode.LAND))

    def _rtl(self, now_us: int) -> None:
        f = self.fleet
        climbing = (f.rtl_stage == 1) & (f.alt_m >= f.target_alt_m - 0.5)
        for i in np.flatnonzero(climbing):
            f.rtl_stage[i] = 2
            f.h_mode[i] = H_POSITION
            f.target_ne[i] = f.home_pos_ne[i]
        d = np.hypot(*(f.pos_ne - f.home_pos_ne).T)
        speed = np.hypot(f.vel_ne[:, 0], f.vel_ne[:, 1])
        for i in np.flatnonzero((f.rtl_stage == 2) & (d < RTL_HOME_RADIUS_M) & (speed < 0.5)):
            f.rtl_stage[i] = 3
            self.fire(int(i), Event.LAND)

    # ---- inbound messages ---------------------------------------------------------------------
    def handle(self, i: int, msg: Any, link: int, now_us: int) -> Handled:
        """React to one message that arrived for vehicle i on `link` (never raises on bad input)."""
        self.now_us = now_us
        handler = _HANDLERS.get(msg.get_type())
        out = Handled()
        if handler is not None and not self.fleet.crashed.item(i):
            handler(self, i, msg, link, out)
            self.refresh_limits()
        return out

    def _for_me(self, i: int, target_system: int, target_component: int | None = None) -> bool:
        if target_system not in (0, self.sysids.item(i)):
            return False
        return target_component is None or target_component in (0, AUTOPILOT_COMPID)

    def text(self, i: int, severity: int, text: str, key: str | None = None) -> list[Reply]:
        """A STATUSTEXT for every link, at most once per second per (vehicle, key)."""
        if key is not None:
            last = self._texts.get((i, key))
            if last is not None and self.now_us - last < STATUSTEXT_REPEAT_US:
                return []
            self._texts[(i, key)] = self.now_us
        return [reply("STATUSTEXT", everywhere=True, severity=severity, text=text[:50])]

    def _on_setup_signing(self, i: int, m: Any, link: int, out: Handled) -> None:
        """SETUP_SIGNING as ArduPilot takes it (GCS_Signing.cpp): never while armed; the key is stored, then
        used on every link at once; all zeros with timestamp 0 turn signing off. Taken here only from the
        ground station (SYSID_MYGCS) and, once the vehicle signs, only on a signed link (so the frame was
        verified with the current key: an unsigned ground link cannot re-key the vehicle)."""
        if not self._for_me(i, m.target_system, m.target_component):
            return

        def say(text: str, severity: int = R.MAV_SEVERITY_WARNING) -> None:
            out.replies.extend(self.text(i, severity, text))

        store = self.key_stores[i] if i < len(self.key_stores) else None
        if store is None:
            say("ERROR: Signing not supported on this link")
        elif m.get_srcSystem() != int(self.params.get(i, "SYSID_MYGCS")):
            say("ERROR: Signing setup only from the GCS")
        elif store.signing() and not store.link_signed(link):
            say("ERROR: Signing setup needs a signed link")
        elif self.fleet.armed[i]:
            say("ERROR: Won't setup signing when armed")
        else:
            key = StoredKey(bytes(m.secret_key), int(m.initial_timestamp))
            try:
                stored = store.setup(key)
            except OSError:
                say("ERROR: Failed to save signing key")
                return
            what = "Signing disabled" if key.disables else "Signing key set"
            say(what if stored else what + " (not saved: no storage)",
                R.MAV_SEVERITY_INFO if stored else R.MAV_SEVERITY_WARNING)

    # commands
    def _on_command_long(self, i: int, m: Any, link: int, out: Handled) -> None:
        if not self._for_me(i, m.target_system, m.target_component):
            return
        p = (m.param1, m.param2, m.param3, m.param4, m.param5, m.param6, m.param7)
        self._command(i, _Cmd(m.command, p, -1, False, _source(m)), link, out)

    def _on_command_int(self, i: int, m: Any, link: int, out: Handled) -> None:
        if not self._for_me(i, m.target_system, m.target_component):
            return
        p = (m.param1, m.param2, m.param3, m.param4, float(m.x), float(m.y), m.z)
        self._command(i, _Cmd(m.command, p, m.frame, True, _source(m)), link, out)

    def _command(self, i: int, c: _Cmd, link: int, out: Handled) -> None:
        fn = _COMMANDS.get(c.command)
        if fn is None:
            result, why = UNSUPPORTED, ""
        else:
            try:
                result, why = fn(self, i, c, link, out)
            except Exception as exc:  # a handler's bug still gets its one COMMAND_ACK; the shell logs it
                result, why = FAILED, ""
                out.error = exc
        ack = reply(
            "COMMAND_ACK",
            command=c.command,
            result=result,
            target_system=c.source[0],
            target_component=c.source[1],
        )
        out.replies.insert(0, ack)
        if why:
            out.replies.extend(self.text(i, R.MAV_SEVERITY_WARNING, why, key=why))

    def _cmd_arm_disarm(self, i: int, c: _Cmd, link: int, out: Handled) -> tuple[int, str]:
        f = self.fleet
        phase = Phase(int(f.phase[i]))
        if c.p[0] == 1.0:
            if f.armed[i]:
                return ACCEPTED, ""
            mode = CopterMode(int(f.mode[i]))
            if not lifecycle.MODES[mode].armable:
                return FAILED, f"Arm: Mode not armable ({mode.name})"
            return (ACCEPTED, "") if self.fire(i, Event.ARM) else (FAILED, "Arm: not possible now")
        if c.p[0] == 0.0:
            if not f.armed[i]:
                return ACCEPTED, ""
            if phase == P_GROUND_ARMED:
                self.fire(i, Event.DISARM)
                return ACCEPTED, ""
            if c.p[1] == FORCE_DISARM_MAGIC and self.fire(i, Event.FORCE_DISARM):
                return ACCEPTED, "Disarmed in flight (forced)"
            return FAILED, "Disarm: vehicle is flying"
        return DENIED, ""

    def _cmd_do_set_mode(self, i: int, c: _Cmd, link: int, out: Handled) -> tuple[int, str]:
        base, custom = c.p[0], c.p[1]
        if not (math.isfinite(base) and math.isfinite(custom)) or custom != int(custom):
            return DENIED, ""
        if not int(base) & R.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return UNSUPPORTED, ""
        return self.set_mode(i, int(custom))

    def _cmd_takeoff(self, i: int, c: _Cmd, link: int, out: Handled) -> tuple[int, str]:
        f = self.fleet
        alt = c.p[6]
        if f.mode[i] != GUIDED:
            return FAILED, f"Takeoff: not in GUIDED ({mode_name(int(f.mode[i]))})"
        if not f.armed[i]:
            return FAILED, "Takeoff: not armed"
        if f.phase[i] != P_GROUND_ARMED:
            return FAILED, "Takeoff: already flying"
        fenced = self.params.get(i, "FENCE_ENABLE")
        ceiling = self.params.get(i, "FENCE_ALT_MAX") if fenced else TABLE[INDEX["FENCE_ALT_MAX"]].high
        if not (math.isfinite(alt) and 0.5 <= alt <= ceiling):
            return FAILED, f"Takeoff: altitude must be within [0.5, {ceiling:.0f}] m"
        f.takeoff_alt_m[i] = alt
        return (ACCEPTED, "") if self.fire(i, Event.TAKEOFF) else (FAILED, "")

    def _cmd_land(self, i: int, c: _Cmd, link: int, out: Handled) -> tuple[int, str]:
        return self.set_mode(i, int(CopterMode.LAND))

    def _cmd_rtl(self, i: int, c: _Cmd, link: int, out: Handled) -> tuple[int, str]:
        return self.set_mode(i, int(CopterMode.RTL))

    def _cmd_reposition(self, i: int, c: _Cmd, link: int, out: Handled) -> tuple[int, str]:
        f = self.fleet
        if not c.is_int:
            return UNSUPPORTED, ""
        change_mode = math.isfinite(c.p[1]) and int(c.p[1]) & R.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE
        if f.mode[i] != GUIDED and not change_mode:
            return DENIED, ""
        if f.phase[i] not in (P_FLYING, P_TAKEOFF):
            return FAILED, "Reposition: not flying"
        lat, lon = units.e7_to_deg(c.p[4]), units.e7_to_deg(c.p[5])
        alt = setpoints.altitude_above_home(c.p[6], c.frame, float(self.builder.home_alt_m[i]), float(f.alt_m[i]))
        if alt is None or not (-90 <= lat <= 90 and -180 <= lon <= 180):
            return DENIED, "Reposition: bad location"
        local = (*self._local_ne(i, lat, lon), -alt)
        if not self._inside_fence(i, local):
            return DENIED, "Reposition: outside fence"
        if f.mode[i] != GUIDED:
            self.set_mode(i, int(CopterMode.GUIDED))
        if f.phase[i] == P_TAKEOFF:
            self.fire(i, Event.HOLD)
        yaw = math.radians(c.p[3]) if math.isfinite(c.p[3]) else None
        mask = setpoints.POSITION_ONLY if yaw is None else setpoints.POSITION_AND_YAW
        self._apply_target(i, local, None, None, yaw, mask)
        return ACCEPTED, ""

    def _cmd_change_speed(self, i: int, c: _Cmd, link: int, out: Handled) -> tuple[int, str]:
        speed = c.p[1]
        if not (math.isfinite(speed) and speed > 0):
            return (ACCEPTED, "") if speed == -1 else (DENIED, "")
        self.fleet.speed_max_m_s[i] = min(speed, 20.0)
        return ACCEPTED, ""

    def _cmd_condition_yaw(self, i: int, c: _Cmd, link: int, out: Handled) -> tuple[int, str]:
        f = self.fleet
        angle, relative, direction = c.p[0], c.p[3], c.p[2]
        if not (math.isfinite(angle) and math.isfinite(relative) and math.isfinite(direction)):
            return DENIED, ""
        if f.phase[i] != P_FLYING:
            return FAILED, ""
        target = math.radians(angle)
        if relative:
            target = float(f.yaw_rad[i]) + (-target if direction < 0 else target)
        f.target_yaw_rad[i] = (target + math.pi) % (2 * math.pi) - math.pi
        return ACCEPTED, ""

    def _cmd_request_message(self, i: int, c: _Cmd, link: int, out: Handled) -> tuple[int, str]:
        msg_id = c.p[0]
        name = _streamable_name(msg_id)
        if name is None:
            return UNSUPPORTED, ""
        out.replies.append(self.one(name, i))
        return ACCEPTED, ""

    def _cmd_set_message_interval(self, i: int, c: _Cmd, link: int, out: Handled) -> tuple[int, str]:
        msg_id, interval = c.p[0], c.p[1]
        if not (math.isfinite(msg_id) and math.isfinite(interval)) or int(msg_id) not in STREAM_OF_ID:
            return DENIED, ""
        interval_us = int(interval)  # whole microseconds, as ArduPilot's int32 cast
        if interval_us < -1:
            return DENIED, ""  # only -1 (off) and 0 (default) mean something below 1
        self.rates.set(link, STREAM_OF_ID[int(msg_id)], i, min(interval_us, MAX_INTERVAL_US), self.now_us)
        return ACCEPTED, ""

    def _cmd_get_message_interval(self, i: int, c: _Cmd, link: int, out: Handled) -> tuple[int, str]:
        msg_id = c.p[0]
        if not math.isfinite(msg_id) or int(msg_id) not in STREAM_OF_ID:
            return DENIED, ""
        iv = int(self.rates.interval_us[link, STREAM_OF_ID[int(msg_id)], i])
        out.replies.append(reply("MESSAGE_INTERVAL", message_id=int(msg_id), interval_us=iv if iv > 0 else -1))
        return ACCEPTED, ""

    def _cmd_get_home(self, i: int, c: _Cmd, link: int, out: Handled) -> tuple[int, str]:
        out.replies.append(self.one("HOME_POSITION", i))
        return ACCEPTED, ""

    def _cmd_capabilities(self, i: int, c: _Cmd, link: int, out: Handled) -> tuple[int, str]:
        out.replies.append(self.one("AUTOPILOT_VERSION", i))
        return ACCEPTED, ""

    def one(self, name: str, i: int) -> Reply:
        """Message `name` of vehicle i now, as a Reply."""
        spec = codec.spec(name)
        rec = self.builder.build(name, np.array([i]), self.now_us)
        return Reply(spec, rec.tobytes())

    # mode message
    def _on_set_mode(self, i: int, m: Any, link: int, out: Handled) -> None:
        if not self._for_me(i, m.target_system):
            return
        if not m.base_mode & R.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            result, why = UNSUPPORTED, ""
        else:
            result, why = self.set_mode(i, int(m.custom_mode))
        src = _source(m)
        out.replies.append(
            reply(
                "COMMAND_ACK",
                command=R.MAVLINK_MSG_ID_SET_MODE,
                result=result,
                target_system=src[0],
                target_component=src[1],
            )
        )
        if why:
            out.replies.extend(self.text(i, R.MAV_SEVERITY_WARNING, why, key=why))

    # setpoints
    def _guided_refusal(self, i: int) -> str:
        f = self.fleet
        if f.mode.item(i) != GUIDED:
            return f"Setpoint ignored: not in GUIDED ({mode_name(int(f.mode[i]))})"
        if not f.armed.item(i):
            return "Setpoint ignored: not armed"
        if f.phase.item(i) not in (P_FLYING, P_TAKEOFF):
            return "Setpoint ignored: not flying (take off first)"
        return ""

    def _setpoint_refused(self, i: int, m: Any, out: Handled) -> bool:
        """True (with a STATUSTEXT saying why, when it is for us) unless vehicle i takes this setpoint."""
        if not self._for_me(i, m.target_system, m.target_component):
            return True
        why = self._guided_refusal(i)
        if why:
            out.replies.extend(self.text(i, R.MAV_SEVERITY_WARNING, why, key="setpoint"))
            return True
        return False

    def _on_position_target_local(self, i: int, m: Any, link: int, out: Handled) -> None:
        if self._setpoint_refused(i, m, out):
            return
        f = self.fleet
        pos, home = f.pos_ne, f.home_ne  # Python floats by .item: no numpy scalars on this path
        here = (pos.item(i, 0) - home.item(i, 0), pos.item(i, 1) - home.item(i, 1), -f.alt_m.item(i))
        t = setpoints.from_local_ned(m, here, f.yaw_rad.item(i))
        self._setpoint(i, t, out)

    def _on_position_target_global(self, i: int, m: Any, link: int, out: Handled) -> None:
        if self._setpoint_refused(i, m, out):
            return
        f = self.fleet
        t = setpoints.from_global_int(
            m, lambda lat, lon: self._local_ne(i, lat, lon), float(self.builder.home_alt_m[i]), float(f.alt_m[i])
        )
        self._setpoint(i, t, out)

    def _local_ne(self, i: int, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        """Vehicle i's LOCAL_NED (north, east) of a latitude and longitude."""
        north, east, _ = self.plane.to_local(lat_deg, lon_deg)
        return north - float(self.fleet.home_ne[i, 0]), east - float(self.fleet.home_ne[i, 1])

    def _setpoint(self, i: int, t: setpoints.Target | setpoints.Refusal, out: Handled) -> None:
        if isinstance(t, setpoints.Refusal):
            if t.stop:
                self._stop(i, out, t.reason)
            else:
                out.replies.extend(self.text(i, R.MAV_SEVERITY_WARNING, t.reason, key=t.reason))
            return
        if t.pos is not None and not self._inside_fence(i, t.pos):
            out.replies.extend(self.text(i, R.MAV_SEVERITY_WARNING, "Setpoint ignored: outside fence", key="fence"))
            return
        if self.fleet.phase.item(i) == P_TAKEOFF:
            self.fire(i, Event.HOLD)  # a target ends the takeoff, as in ArduCopter's GUIDED
        self._apply_target(i, t.pos, t.vel, t.acc, t.yaw_rad, t.type_mask)
        p = t.pos
        out.setpoint = SetpointAnswer((float(p[0]), float(p[1]), float(p[2])) if p is not None else None)

    def _inside_fence(self, i: int, local: tuple[float, float, float]) -> bool:
        if not self.fleet.fence_enabled[i]:  # FENCE_ENABLE, as refresh_limits copied it
            return True
        f = self.fleet
        north = f.home_pos_ne.item(i, 0) - f.home_ne.item(i, 0)
        east = f.home_pos_ne.item(i, 1) - f.home_ne.item(i, 1)
        return math.hypot(local[0] - north, local[1] - east) <= self.params.get(
            i, "FENCE_RADIUS") and -local[2] <= self.params.get(i, "FENCE_ALT_MAX")

    def _apply_target(self, i: int, pos: Any, vel: Any, acc: Any, yaw: float | None, mask: int) -> None:
        """Set vehicle i's GUIDED target (LOCAL_NED position / NED velocity / acceleration)."""
        f = self.fleet
        f.last_setpoint_us[i] = self.now_us
        f.target_type_mask[i] = mask
        f.target_vel_ne[i] = 0.0
        f.target_acc_ne[i] = 0.0
        f.v_mode[i] = V_ALTITUDE
        if pos is not None:
            f.h_mode[i] = H_POSITION
            f.target_ne[i, 0] = f.home_ne.item(i, 0) + pos[0]  # element by element: no temporary arrays
            f.target_ne[i, 1] = f.home_ne.item(i, 1) + pos[1]
            f.target_alt_m[i] = max(-pos[2], 0.0)
            if vel is not None:
                f.target_vel_ne[i] = (vel[0], vel[1])
        elif vel is not None:
            f.h_mode[i] = H_VELOCITY
            f.target_vel_ne[i] = (vel[0], vel[1])
            f.target_alt_m[i] = float(f.alt_m[i])
        elif acc is not None:
            f.h_mode[i] = H_ACCEL
            f.target_acc_ne[i] = (acc[0], acc[1])
            f.target_alt_m[i] = float(f.alt_m[i])
        if yaw is not None:
            f.target_yaw_rad[i] = (yaw + math.pi) % (2 * math.pi) - math.pi

    def plain_local_setpoints(self, vehicles: list[int], msgs: list[Any], now_us: int) -> list[Any]:
        """SET_POSITION_TARGET_LOCAL_NED messages (inbound's light ones) for distinct vehicles: the plain
        ones applied in one numpy pass, exactly as handle() applies each; the position each took, None
        for each left to handle() (anything that would refuse, stop, warn or end a takeoff).

        Plain: for this vehicle, GUIDED, armed, flying, a position (and velocity) target in LOCAL_NED or
        LOCAL_OFFSET_NED, finite, sane and inside the fence. handle() reads these with the same
        floating-point operations, so each taken target is bit for bit what handle() would set.
        """
        if self._limits_version != self.params.version:  # handle() reads the fence before refreshing
            return [None] * len(msgs)
        self.now_us = now_us
        f = self.fleet
        idx = np.array(vehicles, dtype=np.int64)
        width = len(msgs[0])  # every wire field (and the source ids) exact in a double: floats, small ints
        a = np.fromiter(itertools.chain.from_iterable(msgs), np.float64, len(msgs) * width).reshape(-1, width)
        x, y, z, vx, vy, vz, yaw = (a[:, k] for k in _LOCAL_XYZ_VXYZ_YAW)
        mask = a[:, _LOCAL_MASK].astype(np.int64)
        frame, ts, tc = a[:, _LOCAL_FRAME], a[:, _LOCAL_TS], a[:, _LOCAL_TC]
        use_vel = (mask & setpoints.VEL_BITS) == 0
        use_yaw = (mask & setpoints.YAW_BIT) == 0
        ok = ((ts == 0) | (ts == self.sysids[idx])) & ((tc == 0) | (tc == AUTOPILOT_COMPID))
        ok &= (f.mode[idx] == GUIDED) & f.armed[idx] & (f.phase[idx] == P_FLYING) & ~f.crashed[idx]
        ok &= (frame == R.MAV_FRAME_LOCAL_NED) | (frame == R.MAV_FRAME_LOCAL_OFFSET_NED)
        ok &= ((mask & (setpoints.POS_BITS | setpoints.FORCE_BIT)) == 0) & ((mask & setpoints.ACC_BITS) != 0)
        ok &= np.isfinite(x) & np.isfinite(y) & np.isfinite(z)
        ok &= ~use_vel | (np.isfinite(vx) & np.isfinite(vy) & np.isfinite(vz))
        ok &= ~use_yaw | np.isfinite(yaw)
        offset = frame == R.MAV_FRAME_LOCAL_OFFSET_NED
        if offset.any():  # here = (pos - home, -alt), added as setpoints.from_local_ned adds it
            x = np.where(offset, x + (f.pos_ne[idx, 0] - f.home_ne[idx, 0]), x)
            y = np.where(offset, y + (f.pos_ne[idx, 1] - f.home_ne[idx, 1]), y)
            z = np.where(offset, z + -f.alt_m[idx], z)
        lim = setpoints.SANE_POSITION_M
        ok &= (np.abs(x) <= lim) & (np.abs(y) <= lim) & (np.abs(z) <= lim)
        lim = setpoints.SANE_SPEED_M_S
        ok &= ~use_vel | ((np.abs(vx) <= lim) & (np.abs(vy) <= lim) & (np.abs(vz) <= lim))
        fenced = np.flatnonzero(ok & f.fence_enabled[idx])
        if len(fenced):  # math.hypot, as _inside_fence: np.hypot may round differently
            j = idx[fenced]
            north = (f.home_pos_ne[j, 0] - f.home_ne[j, 0]).tolist()
            east = (f.home_pos_ne[j, 1] - f.home_ne[j, 1]).tolist()
            radius = self.params.values[j, INDEX["FENCE_RADIUS"]].tolist()
            alt_max = self.params.values[j, INDEX["FENCE_ALT_MAX"]].tolist()
            xs, ys, zs = x[fenced].tolist(), y[fenced].tolist(), z[fenced].tolist()
            ok[fenced] = [
                math.hypot(xs[k] - north[k], ys[k] - east[k]) <= radius[k] and -zs[k] <= alt_max[k]
                for k in range(len(fenced))
            ]
        e = np.flatnonzero(ok)
        if not len(e):
            return [None] * len(msgs)
        j = idx[e]
        f.last_setpoint_us[j] = now_us
        f.target_type_mask[j] = mask[e]
        f.target_vel_ne[j] = 0.0
        f.target_acc_ne[j] = 0.0
        f.v_mode[j] = V_ALTITUDE
        f.h_mode[j] = H_POSITION
        f.target_ne[j, 0] = f.home_ne[j, 0] + x[e]
        f.target_ne[j, 1] = f.home_ne[j, 1] + y[e]
        up = -z[e]
        f.target_alt_m[j] = np.where(up < 0.0, 0.0, up)  # max(-z, 0.0): -0.0 stays -0.0, as with max()
        v = e[use_vel[e]]
        if len(v):
            f.target_vel_ne[idx[v], 0] = vx[v]
            f.target_vel_ne[idx[v], 1] = vy[v]
        w = e[use_yaw[e]]
        if len(w):
            f.target_yaw_rad[idx[w]] = [(t + math.pi) % (2 * math.pi) - math.pi for t in yaw[w].tolist()]
        taken: list[Any] = [None] * len(msgs)
        for k, px, py, pz in zip(e.tolist(), x[e].tolist(), y[e].tolist(), z[e].tolist(), strict=True):
            taken[k] = (px, py, pz)
        return taken

    def _stop(self, i: int, out: Handled, why: str) -> None:
        """ArduCopter's answer to an unusable setpoint: stop and hold."""
        self._hold_here(i, brake=False)
        self.fleet.v_mode[i] = V_ALTITUDE
        self.fleet.target_alt_m[i] = float(self.fleet.alt_m[i])
        self.fleet.last_setpoint_us[i] = self.now_us
        out.replies.extend(self.text(i, R.MAV_SEVERITY_WARNING, why, key="stop"))

    # parameters
    def _param_value(self, i: int, k: int) -> Reply:
        p = TABLE[k]
        value = ParamStore.wire_value(p.kind, float(self.params.values[i, k]))
        return reply(
            "PARAM_VALUE",
            param_id=p.name,
            param_value=value,
            param_type=p.kind,
            param_count=len(TABLE),
            param_index=k,
        )

    def _on_param_request_list(self, i: int, m: Any, link: int, out: Handled) -> None:
        if self._for_me(i, m.target_system, m.target_component):
            out.replies.extend(self._param_value(i, k) for k in range(len(TABLE)))

    def _on_param_request_read(self, i: int, m: Any, link: int, out: Handled) -> None:
        if not self._for_me(i, m.target_system, m.target_component):
            return
        k = m.param_index
        if k < 0:
            name = _param_name(m.param_id)
            k = next((j for j, p in enumerate(TABLE) if p.name == name), -1)
        if 0 <= k < len(TABLE):
            out.replies.append(self._param_value(i, k))

    def _on_param_set(self, i: int, m: Any, link: int, out: Handled) -> None:
        if not self._for_me(i, m.target_system, m.target_component):
            return
        name = _param_name(m.param_id)
        k = next((j for j, p in enumerate(TABLE) if p.name == name), -1)
        if k < 0:
            out.replies.extend(self.text(i, R.MAV_SEVERITY_WARNING, f"Unknown parameter {name}"[:50], key="param"))
            return
        _, why = self.params.set(i, name, float(m.param_value))
        if why:
            out.replies.extend(self.text(i, R.MAV_SEVERITY_WARNING, f"Param write denied: {why}"[:50], key="param"))
        out.replies.append(self._param_value(i, k))

    # streams
    def _on_request_data_stream(self, i: int, m: Any, link: int, out: Handled) -> None:
        if not self._for_me(i, m.target_system, m.target_component):
            return
        rate = m.req_message_rate
        for s in data_stream_streams(m.req_stream_id):
            if not m.start_stop:
                self.rates.set(link, s, i, -1, self.now_us)
            elif rate > 0:
                self.rates.set(link, s, i, round(1e6 / rate), self.now_us)

    # others
    def _on_ftp(self, i: int, m: Any, link: int, out: Handled) -> None:
        if not self._for_me(i, m.target_system, m.target_component):
            return
        req = bytes(m.payload)
        if len(req) < 12 or req[3] >= 128:
            return
        seq = (req[0] | req[1] << 8) + 1
        nak = bytearray(251)
        nak[0], nak[1], nak[2], nak[3], nak[4], nak[5] = (
            seq & 0xFF,
            (seq >> 8) & 0xFF,
            req[2],
            FTP_NAK,
            1,
            req[3],
        )
        nak[12] = FTP_ERROR_FILE_NOT_FOUND
        src = _source(m)
        out.replies.append(
            reply(
                "FILE_TRANSFER_PROTOCOL",
                target_network=0,
                target_system=src[0],
                target_component=src[1],
                payload=list(nak),
            )
        )

    # missions (sim_vehicle/mission_service.py keeps the protocol; this addresses and wires it)
    def _mission_out(self, i: int, link: int, outs: list[ms.Out], into: Any) -> None:
        """Address the mission service's messages and queue them (`into`: a Handled or the outbox)."""
        for o in outs:
            r = reply(o.name, target_system=o.to[0], target_component=o.to[1], **o.fields)
            if isinstance(into, Handled):
                into.replies.append(r)
            else:
                into.append((i, link, r))

    def _mission_msg(self, i: int, m: Any) -> bool:
        return self._for_me(i, m.target_system, m.target_component)

    def _on_mission_request_list(self, i: int, m: Any, link: int, out: Handled) -> None:
        if self._mission_msg(i, m):
            self._mission_out(i, link, self.auto.missions[i].on_request_list(m.mission_type, _source(m)), out)

    def _on_mission_count(self, i: int, m: Any, link: int, out: Handled) -> None:
        if not self._mission_msg(i, m):
            return
        mission = self.auto.missions[i]
        before = mission.version
        self._mission_link[i] = link
        self._mission_out(i, link, mission.on_count(m.count, m.mission_type, _source(m), self.now_us), out)
        if mission.uploading:
            self._uploads.add(i)
        self._mission_changed(i, before)

    def _on_mission_item(self, i: int, m: Any, link: int, out: Handled) -> None:
        if not self._mission_msg(i, m):
            return
        mission = self.auto.missions[i]
        before = mission.version
        outs = mission.on_item(ms.item_from_message(m), m.mission_type, _source(m), self.now_us)
        self._mission_out(i, link, outs, out)
        for o in outs:
            if o.name == "MISSION_ACK" and o.fields["type"] == R.MAV_MISSION_UNSUPPORTED:
                why = f"Mission: command {m.command} not supported"
                out.replies.extend(self.text(i, R.MAV_SEVERITY_WARNING, why, key="mission"))
        self._mission_changed(i, before)

    def _mission_changed(self, i: int, before: int) -> None:
        if self.auto.missions[i].version != before:
            self.auto.reset(i)
            if self.fleet.mode[i] == AUTO and self.fleet.phase[i] in (P_FLYING, P_TAKEOFF):
                self._hold_here(i, brake=False)  # the new mission flies from its first item

    def _on_mission_request(self, i: int, m: Any, link: int, out: Handled) -> None:
        if self._mission_msg(i, m):
            legacy = m.get_type() == "MISSION_REQUEST"
            mission = self.auto.missions[i]
            mission.set_home(self._home_item(i))
            self._mission_out(i, link, mission.on_request(m.seq, m.mission_type, _source(m), legacy), out)

    def _on_mission_clear_all(self, i: int, m: Any, link: int, out: Handled) -> None:
        if not self._mission_msg(i, m):
            return
        before = self.auto.missions[i].version
        self._mission_out(i, link, self.auto.missions[i].on_clear_all(m.mission_type, _source(m)), out)
        self._mission_changed(i, before)

    def _on_mission_set_current(self, i: int, m: Any, link: int, out: Handled) -> None:
        if self._mission_msg(i, m):
            self.auto.set_current(self, i, int(m.seq), self.fleet.mode[i] == AUTO)
            out.replies.append(reply("MISSION_CURRENT", **self.auto.current_fields(i)))

    def _on_mission_ack(self, i: int, m: Any, link: int, out: Handled) -> None:
        """The end of a download: nothing to do (downloads keep no state)."""

    def _cmd_set_mission_current(self, i: int, c: _Cmd, link: int, out: Handled) -> tuple[int, str]:
        seq = c.p[0]
        if not math.isfinite(seq) or not self.auto.set_current(self, i, int(seq), self.fleet.mode[i] == AUTO):
            return DENIED, ""
        return ACCEPTED, ""

    def _cmd_mission_start(self, i: int, c: _Cmd, link: int, out: Handled) -> tuple[int, str]:
        """MAV_CMD_MISSION_START: switch to AUTO (from item p1 when given, as ArduCopter)."""
        first = c.p[0]
        if math.isfinite(first) and first >= 1 and not self.auto.missions[i].valid_current(int(first)):
            return DENIED, ""
        result, why = self.set_mode(i, AUTO)
        if result == ACCEPTED and math.isfinite(first) and first >= 1:
            self.auto.set_current(self, i, int(first), True)
        return result, why

    # fence and home
    def _cmd_fence_enable(self, i: int, c: _Cmd, link: int, out: Handled) -> tuple[int, str]:
        """MAV_CMD_DO_FENCE_ENABLE: p1 0 off, 1 on (2, floor only, has no floor fence here)."""
        if c.p[0] not in (0.0, 1.0):
            return DENIED, "" if c.p[0] != 2.0 else "Fence: no floor fence here"
        self.params.set(i, "FENCE_ENABLE", c.p[0])
        self.refresh_limits()
        return ACCEPTED, ""

    def _cmd_set_home(self, i: int, c: _Cmd, link: int, out: Handled) -> tuple[int, str]:
        """MAV_CMD_DO_SET_HOME: p1 1 here, else the location in p5-p7 (the ground is flat: altitude kept)."""
        f = self.fleet
        if c.p[0] == 1.0:
            f.home_pos_ne[i] = f.pos_ne[i]
        else:
            lat, lon = c.p[4], c.p[5]
            if c.is_int:
                lat, lon = units.e7_to_deg(lat), units.e7_to_deg(lon)
            if not (math.isfinite(lat) and math.isfinite(lon) and -90 <= lat <= 90 and -180 <= lon <= 180):
                return DENIED, ""
            if lat == 0 and lon == 0:
                return DENIED, ""
            n, e, _ = self.plane.to_local(lat, lon)
            f.home_pos_ne[i] = (float(n), float(e))
        self.builder.home_moved(i)
        self.auto.missions[i].set_home(self._home_item(i))
        out.replies.append(self.one("HOME_POSITION", i))
        return ACCEPTED, ""

    def _on_timesync(self, i: int, m: Any, link: int, out: Handled) -> None:
        if m.tc1 == 0:
            out.replies.append(reply("TIMESYNC", tc1=self.now_us * 1000, ts1=m.ts1))


def _source(m: Any) -> tuple[int, int]:
    return m.get_srcSystem(), m.get_srcComponent()


def _param_name(raw: Any) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", errors="replace")
    return str(raw).split("\0", 1)[0].strip()


def _streamable_name(msg_id: float) -> str | None:
    if not math.isfinite(msg_id) or int(msg_id) != msg_id:
        return None
    k = STREAM_OF_ID.get(int(msg_id))
    if k is not None:
        return STREAMS[k].name
    for name in ON_REQUEST:
        if codec.spec(name).msg_id == int(msg_id):
            return name
    return None


_COMMANDS: dict[int, Callable[[Autopilot, int, _Cmd, int, Handled], tuple[int, str]]] = {
    R.MAV_CMD_COMPONENT_ARM_DISARM: Autopilot._cmd_arm_disarm,
    R.MAV_CMD_DO_SET_MODE: Autopilot._cmd_do_set_mode,
    R.MAV_CMD_NAV_TAKEOFF: Autopilot._cmd_takeoff,
    R.MAV_CMD_NAV_LAND: Autopilot._cmd_land,
    R.MAV_CMD_NAV_RETURN_TO_LAUNCH: Autopilot._cmd_rtl,
    R.MAV_CMD_DO_REPOSITION: Autopilot._cmd_reposition,
    R.MAV_CMD_DO_CHANGE_SPEED: Autopilot._cmd_change_speed,
    R.MAV_CMD_CONDITION_YAW: Autopilot._cmd_condition_yaw,
    R.MAV_CMD_REQUEST_MESSAGE: Autopilot._cmd_request_message,
    R.MAV_CMD_SET_MESSAGE_INTERVAL: Autopilot._cmd_set_message_interval,
    R.MAV_CMD_GET_MESSAGE_INTERVAL: Autopilot._cmd_get_message_interval,
    R.MAV_CMD_GET_HOME_POSITION: Autopilot._cmd_get_home,
    R.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: Autopilot._cmd_capabilities,
    R.MAV_CMD_DO_SET_MISSION_CURRENT: Autopilot._cmd_set_mission_current,
    R.MAV_CMD_MISSION_START: Autopilot._cmd_mission_start,
    R.MAV_CMD_DO_FENCE_ENABLE: Autopilot._cmd_fence_enable,
    R.MAV_CMD_DO_SET_HOME: Autopilot._cmd_set_home,
}

_HANDLERS: dict[str, Callable[[Autopilot, int, Any, int, Handled], None]] = {
    "COMMAND_LONG": Autopilot._on_command_long,
    "COMMAND_INT": Autopilot._on_command_int,
    "SET_MODE": Autopilot._on_set_mode,
    "SET_POSITION_TARGET_LOCAL_NED": Autopilot._on_position_target_local,
    "SET_POSITION_TARGET_GLOBAL_INT": Autopilot._on_position_target_global,
    "PARAM_REQUEST_LIST": Autopilot._on_param_request_list,
    "PARAM_REQUEST_READ": Autopilot._on_param_request_read,
    "PARAM_SET": Autopilot._on_param_set,
    "REQUEST_DATA_STREAM": Autopilot._on_request_data_stream,
    "FILE_TRANSFER_PROTOCOL": Autopilot._on_ftp,
    "MISSION_REQUEST_LIST": Autopilot._on_mission_request_list,
    "MISSION_COUNT": Autopilot._on_mission_count,
    "MISSION_ITEM_INT": Autopilot._on_mission_item,
    "MISSION_ITEM": Autopilot._on_mission_item,
    "MISSION_REQUEST_INT": Autopilot._on_mission_request,
    "MISSION_REQUEST": Autopilot._on_mission_request,
    "MISSION_CLEAR_ALL": Autopilot._on_mission_clear_all,
    "MISSION_SET_CURRENT": Autopilot._on_mission_set_current,
    "MISSION_ACK": Autopilot._on_mission_ack,
    "TIMESYNC": Autopilot._on_timesync,
    "SETUP_SIGNING": Autopilot._on_setup_signing,
}
