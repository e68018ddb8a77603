"""Telemetry an ArduCopter streams: the stream table, per-link rates, and vectorized message builders.

Each stream has a default rate; SET_MESSAGE_INTERVAL and REQUEST_DATA_STREAM change it per link
(as ArduPilot does per channel). Vehicles at the same rate are due in the same frame, so one
numpy pass builds a message for all of them, and one more frames every message due in that frame
(TelemetrySender, codec.frame_rows): one datagram per link, no Python call per message.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from flock_mav.protocol import codec, units
from flock_mav.protocol.dialect import mavlink
from flock_mav.protocol.geodesy import TangentPlane
from flock_mav.protocol.modes import CopterMode
from sim_vehicle.control import GRAVITY_M_S2
from sim_vehicle.state import FleetState, Phase

LINK_GROUND = 0
LINK_COMPANION = 1
LINK_NAMES = ("ground", "companion")
SWARM_LINK_NAME = "swarm"
"""The swarm radio's link to a vehicle's agent (telemetry perception; sim_vehicle/swarm_radio.py)."""


def swarm_tlog_name(index: int) -> str:
    """The link tlog of vehicle `index`'s swarm link: swarm-vehicleNNN.tlog, not vehicleNNN-LINK.tlog,
    because its fixes come from the other vehicles (each with its sender's sysid), not from vehicle NNN."""
    return f"{SWARM_LINK_NAME}-vehicle{index:03d}.tlog"


@dataclass(frozen=True)
class Stream:
    """A periodic message: default rate (Hz, 0 = off) and its REQUEST_DATA_STREAM group (-1 none)."""

    name: str
    default_hz: float
    group: int = -1
    guided_only: bool = False


STREAMS: tuple[Stream, ...] = (
    Stream("HEARTBEAT", 1.0),
    Stream("SYS_STATUS", 1.0, mavlink.MAV_DATA_STREAM_EXTENDED_STATUS),
    Stream("GPS_RAW_INT", 1.0, mavlink.MAV_DATA_STREAM_EXTENDED_STATUS),
    Stream("EXTENDED_SYS_STATE", 1.0, mavlink.MAV_DATA_STREAM_EXTENDED_STATUS),
    Stream("GLOBAL_POSITION_INT", 4.0, mavlink.MAV_DATA_STREAM_POSITION),
    Stream("LOCAL_POSITION_NED", 4.0, mavlink.MAV_DATA_STREAM_POSITION),
    Stream("POSITION_TARGET_LOCAL_NED", 2.0, mavlink.MAV_DATA_STREAM_POSITION, guided_only=True),
    Stream("ATTITUDE", 4.0, mavlink.MAV_DATA_STREAM_EXTRA1),
    Stream("VFR_HUD", 0.0, mavlink.MAV_DATA_STREAM_EXTRA2),
    Stream("SYSTEM_TIME", 1.0, mavlink.MAV_DATA_STREAM_EXTRA3),
    Stream("HOME_POSITION", 0.2),
    Stream("GPS_GLOBAL_ORIGIN", 0.2),
    Stream("MISSION_CURRENT", 1.0, mavlink.MAV_DATA_STREAM_EXTENDED_STATUS),
)
STREAM_INDEX = {s.name: k for k, s in enumerate(STREAMS)}
STREAM_OF_ID = {codec.spec(s.name).msg_id: k for k, s in enumerate(STREAMS)}
ON_REQUEST = ("AUTOPILOT_VERSION",)
"""Messages sent only when asked for (REQUEST_MESSAGE)."""

SENSORS = (
    mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG
    | mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | mavlink.MAV_SYS_STATUS_SENSOR_GPS
    | mavlink.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    | mavlink.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
    | mavlink.MAV_SYS_STATUS_SENSOR_YAW_POSITION
    | mavlink.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
    | mavlink.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
    | mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | mavlink.MAV_SYS_STATUS_AHRS
    | mavlink.MAV_SYS_STATUS_GEOFENCE
    | mavlink.MAV_SYS_STATUS_SENSOR_BATTERY
    | mavlink.MAV_SYS_STATUS_PREARM_CHECK
)
"""SYS_STATUS sensor bits, all present and healthy (geofence included, or MAVProxy warns); the geofence
bit is enabled only with FENCE_ENABLE and unhealthy only in a breach."""

CAPABILITIES = (
    mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
    | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
)
FLIGHT_SW_VERSION = (4 << 24) | (5 << 16) | (0 << 8) | 255
"""Reported as ArduCopter 4.5.0 (official)."""

_BASE_MODE = (
    mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
    | mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
)
_LANDED_STATE = {
    Phase.GROUND_DISARMED: mavlink.MAV_LANDED_STATE_ON_GROUND,
    Phase.GROUND_ARMED: mavlink.MAV_LANDED_STATE_ON_GROUND,
    Phase.TAKEOFF: mavlink.MAV_LANDED_STATE_TAKEOFF,
    Phase.FLYING: mavlink.MAV_LANDED_STATE_IN_AIR,
    Phase.LANDING: mavlink.MAV_LANDED_STATE_LANDING,
    Phase.FALLING: mavlink.MAV_LANDED_STATE_IN_AIR,
    Phase.CRASHED: mavlink.MAV_LANDED_STATE_ON_GROUND,
}
_LANDED_LUT = np.array([_LANDED_STATE[Phase(p)] for p in range(len(Phase))], dtype=np.int64)


MAX_INTERVAL_US = 60_000_000
"""Longest stream interval: a longer one asked for is clamped to it (ArduPilot clamps at 60 s)."""


def interval_us(hz: float) -> int:
    """A stream interval in microseconds for a rate in Hz (-1: off)."""
    return -1 if hz <= 0 else max(1, round(1e6 / hz))


class StreamRates:
    """Interval and next due time of every (link, stream, vehicle); all vehicles start in phase."""

    def __init__(self, n: int, frame_us: int) -> None:
        defaults = np.array([interval_us(s.default_hz) for s in STREAMS], dtype=np.int64)
        self.default_us = defaults
        self.interval_us = np.broadcast_to(defaults[None, :, None], (2, len(STREAMS), n)).copy()
        self.next_due_us = np.zeros((2, len(STREAMS), n), dtype=np.int64)
        self.min_due_us = np.zeros((2, len(STREAMS)), dtype=np.int64)
        self._frame_us = frame_us
        self._none = np.zeros(0, dtype=np.int64)

    def set(self, link: int, stream: int, vehicle: int, interval: int, now_us: int) -> None:
        """Set one interval: -1 (any negative) off, 0 the default, else microseconds, clamped to
        [one frame, MAX_INTERVAL_US]."""
        if interval == 0:
            interval = int(self.default_us[stream])
        elif interval > 0:
            interval = min(max(interval, self._frame_us), MAX_INTERVAL_US)
        else:
            interval = -1
        self.interval_us[link, stream, vehicle] = interval
        self.next_due_us[link, stream, vehicle] = now_us
        self.min_due_us[link, stream] = min(int(self.min_due_us[link, stream]), now_us)

    def due_all(self, now_us: int) -> dict[int, tuple[np.ndarray, np.ndarray]]:
        """Vehicles whose streams are due now, every (link, stream) in one pass: stream -> (vehicles due on
        the ground link, on the companion link), for the streams due on either; their next due times are
        advanced (to now + interval when a late frame skipped past one)."""
        pending = self.min_due_us <= now_us
        if not pending.any():
            return {}
        links, streams = pending.nonzero()
        iv = self.interval_us[links, streams]  # (pending rows, n)
        nd = self.next_due_us[links, streams]
        live = iv > 0
        hit = live & (nd <= now_us)
        nxt = nd + iv
        nd = np.where(hit, np.where(nxt <= now_us, now_us + iv, nxt), nd)
        self.next_due_us[links, streams] = nd
        self.min_due_us[links, streams] = np.where(live, nd, np.iinfo(np.int64).max).min(axis=1)
        out: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        for row, (link, stream) in enumerate(zip(links.tolist(), streams.tolist(), strict=True)):
            idx = hit[row].nonzero()[0]
            pair = out.get(stream, (self._none, self._none))
            out[stream] = (idx, pair[1]) if link == LINK_GROUND else (pair[0], idx)
        return out


class TelemetryBuilder:
    """Builds telemetry records of any set of vehicles from the fleet state."""

    def __init__(self, fleet: FleetState, plane: TangentPlane, sysids: np.ndarray, epoch_us: int) -> None:
        self.fleet = fleet
        self.plane = plane
        self.sysids = sysids
        self.epoch_us = epoch_us
        hlat, hlon, halt = plane.to_global(fleet.home_ne[:, 0], fleet.home_ne[:, 1], np.zeros(fleet.n))
        self.home_lat_e7 = units.deg_to_e7(np.asarray(hlat))
        self.home_lon_e7 = units.deg_to_e7(np.asarray(hlon))
        self.home_alt_mm = units.m_to_mm(np.asarray(halt))
        self.home_alt_m = np.asarray(halt, dtype=np.float64)
        self.home_pos_lat_e7 = self.home_lat_e7.copy()
        self.home_pos_lon_e7 = self.home_lon_e7.copy()
        self.mission: object | None = None
        """The autopilot's AutoMission (for MISSION_CURRENT), attached by the autopilot."""

    def home_moved(self, i: int) -> None:
        """Re-read vehicle i's home position (HOME_POSITION) after DO_SET_HOME moved it."""
        lat, lon, _ = self.plane.to_global(self.fleet.home_pos_ne[i, 0], self.fleet.home_pos_ne[i, 1], 0.0)
        self.home_pos_lat_e7[i] = units.deg_to_e7(float(lat))
        self.home_pos_lon_e7[i] = units.deg_to_e7(float(lon))

    def build(self, name: str, idx: np.ndarray, now_us: int) -> np.ndarray:
        """Records of message `name` for vehicles `idx` at sim time now_us."""
        rec = np.zeros(len(idx), dtype=codec.spec(name).dtype)
        getattr(self, "_" + name.lower())(rec, idx, now_us)
        return rec

    def _globals(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        f = self.fleet
        lat, lon, alt = self.plane.to_global(f.pos_ne[idx, 0], f.pos_ne[idx, 1], -f.alt_m[idx])
        return np.asarray(lat), np.asarray(lon), np.asarray(alt)

    def _heartbeat(self, r: np.ndarray, idx: np.ndarray, now_us: int) -> None:
        f = self.fleet
        r["type"] = mavlink.MAV_TYPE_QUADROTOR
        r["autopilot"] = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
        guided = f.mode[idx] == int(CopterMode.GUIDED)
        armed = f.armed[idx]
        r["base_mode"] = (
            _BASE_MODE
            | np.where(guided, mavlink.MAV_MODE_FLAG_GUIDED_ENABLED, 0)
            | np.where(armed, mavlink.MAV_MODE_FLAG_SAFETY_ARMED, 0)
        )
        r["custom_mode"] = f.mode[idx]
        status = np.where(armed, mavlink.MAV_STATE_ACTIVE, mavlink.MAV_STATE_STANDBY)
        r["system_status"] = np.where(f.phase[idx] == Phase.FALLING, mavlink.MAV_STATE_CRITICAL, status)
        r["mavlink_version"] = 3

    def _sys_status(self, r: np.ndarray, idx: np.ndarray, now_us: int) -> None:
        f = self.fleet
        fence = mavlink.MAV_SYS_STATUS_GEOFENCE
        r["onboard_control_sensors_present"] = SENSORS
        r["onboard_control_sensors_enabled"] = np.where(f.fence_enabled[idx], SENSORS, SENSORS & ~fence)
        r["onboard_control_sensors_health"] = np.where(f.fence_breach[idx] != 0, SENSORS & ~fence, SENSORS)
        r["load"] = 150
        r["voltage_battery"] = 12600
        r["current_battery"] = -1
        r["battery_remaining"] = 100

    def _gps_raw_int(self, r: np.ndarray, idx: np.ndarray, now_us: int) -> None:
        f = self.fleet
        lat, lon, alt = self._globals(idx)
        r["time_usec"] = now_us
        r["lat"] = units.deg_to_e7(lat)
        r["lon"] = units.deg_to_e7(lon)
        r["alt"] = units.m_to_mm(alt)
        r["eph"] = 80
        r["epv"] = 120
        v = f.vel_ne[idx]
        r["vel"] = units.m_to_cm(np.hypot(v[:, 0], v[:, 1]))
        r["cog"] = units.rad_to_cdeg(np.arctan2(v[:, 1], v[:, 0]))
        r["fix_type"] = mavlink.GPS_FIX_TYPE_3D_FIX
        r["satellites_visible"] = 12
        r["alt_ellipsoid"] = r["alt"]
        r["h_acc"] = 300
        r["v_acc"] = 500
        r["vel_acc"] = 100

    def _extended_sys_state(self, r: np.ndarray, idx: np.ndarray, now_us: int) -> None:
        r["vtol_state"] = mavlink.MAV_VTOL_STATE_UNDEFINED
        r["landed_state"] = _LANDED_LUT[self.fleet.phase[idx]]

    def _global_position_int(self, r: np.ndarray, idx: np.ndarray, now_us: int) -> None:
        f = self.fleet
        lat, lon, alt = self._globals(idx)
        r["time_boot_ms"] = now_us // 1000
        r["lat"] = units.deg_to_e7(lat)
        r["lon"] = units.deg_to_e7(lon)
        r["alt"] = units.m_to_mm(alt)
        r["relative_alt"] = units.m_to_mm(f.alt_m[idx])
        r["vx"] = units.m_to_cm(f.vel_ne[idx, 0])
        r["vy"] = units.m_to_cm(f.vel_ne[idx, 1])
        r["vz"] = units.m_to_cm(-f.climb_m_s[idx])
        r["hdg"] = units.rad_to_cdeg(f.yaw_rad[idx])

    def _local_position_ned(self, r: np.ndarray, idx: np.ndarray, now_us: int) -> None:
        f = self.fleet
        local = f.local_ne(idx)
        r["time_boot_ms"] = now_us // 1000
        r["x"] = local[:, 0]
        r["y"] = local[:, 1]
        r["z"] = -f.alt_m[idx]
        r["vx"] = f.vel_ne[idx, 0]
        r["vy"] = f.vel_ne[idx, 1]
        r["vz"] = -f.climb_m_s[idx]

    def _position_target_local_ned(self, r: np.ndarray, idx: np.ndarray, now_us: int) -> None:
        f = self.fleet
        r["time_boot_ms"] = now_us // 1000
        r["coordinate_frame"] = mavlink.MAV_FRAME_LOCAL_NED
        r["type_mask"] = f.target_type_mask[idx]
        target = f.target_ne[idx] - f.home_ne[idx]
        r["x"] = target[:, 0]
        r["y"] = target[:, 1]
        r["z"] = -f.target_alt_m[idx]
        r["vx"] = f.target_vel_ne[idx, 0]
        r["vy"] = f.target_vel_ne[idx, 1]
        r["afx"] = f.target_acc_ne[idx, 0]
        r["afy"] = f.target_acc_ne[idx, 1]
        r["yaw"] = np.nan_to_num(f.target_yaw_rad[idx], nan=0.0)

    def _attitude(self, r: np.ndarray, idx: np.ndarray, now_us: int) -> None:
        f = self.fleet
        yaw = f.yaw_rad[idx]
        a = f.acc_cmd_ne[idx]
        forward = a[:, 0] * np.cos(yaw) + a[:, 1] * np.sin(yaw)
        right = -a[:, 0] * np.sin(yaw) + a[:, 1] * np.cos(yaw)
        r["time_boot_ms"] = now_us // 1000
        r["roll"] = np.arctan2(right, GRAVITY_M_S2)
        r["pitch"] = -np.arctan2(forward, GRAVITY_M_S2)
        r["yaw"] = yaw

    def _vfr_hud(self, r: np.ndarray, idx: np.ndarray, now_us: int) -> None:
        f = self.fleet
        v = f.vel_ne[idx]
        speed = np.hypot(v[:, 0], v[:, 1])
        r["airspeed"] = speed
        r["groundspeed"] = speed
        r["alt"] = self.home_alt_m[idx] + f.alt_m[idx]
        r["climb"] = f.climb_m_s[idx]
        r["heading"] = units.rad_to_cdeg(f.yaw_rad[idx]) // 100
        r["throttle"] = np.where(f.armed[idx], 50, 0)

    def _system_time(self, r: np.ndarray, idx: np.ndarray, now_us: int) -> None:
        r["time_unix_usec"] = self.epoch_us + now_us
        r["time_boot_ms"] = now_us // 1000

    def _home_position(self, r: np.ndarray, idx: np.ndarray, now_us: int) -> None:
        r["latitude"] = self.home_pos_lat_e7[idx]
        r["longitude"] = self.home_pos_lon_e7[idx]
        offset = self.fleet.home_pos_ne[idx] - self.fleet.home_ne[idx]
        r["x"] = offset[:, 0]
        r["y"] = offset[:, 1]
        r["altitude"] = self.home_alt_mm[idx]
        r["q"] = (1.0, 0.0, 0.0, 0.0)
        r["time_usec"] = now_us

    def _gps_global_origin(self, r: np.ndarray, idx: np.ndarray, now_us: int) -> None:
        r["latitude"] = self.home_lat_e7[idx]
        r["longitude"] = self.home_lon_e7[idx]
        r["altitude"] = self.home_alt_mm[idx]
        r["time_usec"] = now_us

    def _mission_current(self, r: np.ndarray, idx: np.ndarray, now_us: int) -> None:
        if self.mission is None:
            return
        for k, i in enumerate(idx.tolist()):
            for key, value in self.mission.current_fields(i).items():  # type: ignore[attr-defined]
                r[key][k] = value

    def _autopilot_version(self, r: np.ndarray, idx: np.ndarray, now_us: int) -> None:
        r["capabilities"] = CAPABILITIES
        r["flight_sw_version"] = FLIGHT_SW_VERSION
        r["vendor_id"] = 0x1209
        r["product_id"] = 0x5741
        r["uid"] = 0x464C4F434B000000 + self.sysids[idx]
        r["flight_custom_version"] = tuple(b"flockmav")


def data_stream_streams(group: int) -> list[int]:
    """Streams a REQUEST_DATA_STREAM group id covers (MAV_DATA_STREAM_ALL: every grouped one)."""
    if group == mavlink.MAV_DATA_STREAM_ALL:
        return [k for k, s in enumerate(STREAMS) if s.group >= 0]
    return [k for k, s in enumerate(STREAMS) if s.group == group]


class TelemetrySender:
    """Sends the telemetry due each frame: records built once per stream for every vehicle due, and on
    links whose ports can take whole datagrams (links.LinkPort) framed in bulk (codec.frame_rows) with
    one datagram per port, byte for byte what framing each message on its own gives.

    A link nobody listens to (links.LinkPort.telemetry_mode: no peer, no out, no tlog, no fault wrapper)
    encodes nothing; its sequence numbers still move on as if it had sent, so a peer that comes later
    sees what it always did.
    """

    def __init__(self, rates: StreamRates, builder: TelemetryBuilder, fleet: FleetState) -> None:
        self.rates = rates
        self.builder = builder
        self.fleet = fleet
        self.bulk = True
        """False: frame one message at a time even where the ports could take bulk datagrams (tests)."""
        self._checked: list[list[Any]] | None = None
        self._can_bulk = False
        self.skipped = 0
        """Frames not encoded because nobody listened to their link."""

    def _due(self, now_us: int) -> list[tuple[int, np.ndarray, np.ndarray, np.ndarray]]:
        """(stream, vehicles, rows of them due on the ground link, on the companion link) of each stream due."""
        if now_us < self.rates.min_due_us.min():
            return []  # most frames: nothing due on any link
        f = self.fleet
        live = ~f.crashed
        guided = f.mode == int(CopterMode.GUIDED)
        out = []
        for s, (due_g, due_c) in sorted(self.rates.due_all(now_us).items()):
            stream = STREAMS[s]
            if not len(due_g) and not len(due_c):
                continue
            same = len(due_g) == len(due_c) and (due_g == due_c).all()
            union = due_g if same else np.union1d(due_g, due_c)
            mask = live[union] & (guided[union] if stream.guided_only else True)
            union = union[mask]
            if not len(union):
                continue
            picks = []
            for due in (due_g, due_c):
                if len(due) == len(union) and (due == union).all():
                    picks.append(np.arange(len(union)))
                else:
                    pos = np.minimum(np.searchsorted(union, due), len(union) - 1)
                    picks.append(pos[union[pos] == due])
            out.append((s, union, picks[0], picks[1]))
        return out

    def send(self, ports: list[list[Any]], now_us: int) -> None:
        """Send (and flush) the telemetry due at now_us on every vehicle's two links."""
        due = self._due(now_us)
        if not due:
            return
        if self._checked is not ports:  # links.LinkPort can; the core's tests' recording ports cannot
            self._checked = ports
            self._can_bulk = all(hasattr(p, "telemetry_mode") for pair in ports for p in pair)
        if not (self.bulk and self._can_bulk):
            self._send_each(due, ports, now_us)
            return
        self._send_bulk(due, ports, now_us)

    def _send_each(self, due: list[tuple[int, np.ndarray, np.ndarray, np.ndarray]], ports: list[list[Any]],
                   now_us: int) -> None:
        """Any Port: one payload per message, then a flush of every port that got one."""
        from sim_vehicle.core import TELEMETRY  # the core imports this module
        touched: dict[int, None] = {}
        for s, union, pick_g, pick_c in due:
            name = STREAMS[s].name
            spec = codec.spec(name)
            payloads = codec.payloads(spec, self.builder.build(name, union, now_us))
            for link, pick in ((LINK_GROUND, pick_g), (LINK_COMPANION, pick_c)):
                vehicles = union[pick].tolist()
                for v, k in zip(vehicles, pick.tolist(), strict=True):
                    ports[v][link].send(TELEMETRY, spec, payloads[k])
                touched.update(dict.fromkeys(2 * v + link for v in vehicles))
        for key in touched:
            ports[key // 2][key % 2].flush()

    def _bind(self, ports: list[list[Any]]) -> None:
        """Take the ports' sequence numbers into one array and note their fixed ids (once per set of ports)."""
        flat = [p for pair in ports for p in pair]  # key 2 * vehicle + link
        self._ports = ports
        self._flat = flat
        self._seqs = np.array([p.channel.seq for p in flat], dtype=np.int64)
        self._sysid = np.array([p.channel.sysid for p in flat], dtype=np.int64)
        self._compid = np.array([p.channel.compid for p in flat], dtype=np.int64)
        for key, p in enumerate(flat):
            p.share_seq(self._seqs, key)

    def _send_bulk(self, due: list[tuple[int, np.ndarray, np.ndarray, np.ndarray]], ports: list[list[Any]],
                   now_us: int) -> None:
        if getattr(self, "_ports", None) is not ports:
            self._bind(ports)
        flat = self._flat
        keys = np.concatenate([np.concatenate((2 * union[pg], 2 * union[pc] + 1)) for _, union, pg, pc in due])
        counts = np.bincount(keys, minlength=len(flat))  # frames per port this frame
        touched = np.flatnonzero(counts)  # as np.unique(keys), without a sort
        mode = np.zeros(len(flat), dtype=np.int64)  # links.UNHEARD, PLAIN or SIGNED
        mode[touched] = [flat[k].telemetry_mode() for k in touched.tolist()]
        # the k-th frame of a port this frame has sequence number seq0 + k (its frames go in stream order)
        order = np.argsort(keys, kind="stable")
        sorted_keys = keys[order]
        occurrence = np.empty(len(keys), dtype=np.int64)
        occurrence[order] = np.arange(len(keys)) - np.searchsorted(sorted_keys, sorted_keys, side="left")
        seqs = self._seqs
        seq_all = (seqs[keys] + occurrence) & 0xFF
        seqs[touched] = (seqs[touched] + counts[touched]) & 0xFF
        keep = mode[keys] != 0
        if not keep.all():
            self.skipped += int(len(keys) - keep.sum())
            if not keep.any():
                return
        # every frame of this frame, all streams together: payload rows, padded to the widest
        specs = [codec.spec(STREAMS[s].name) for s, _, _, _ in due]
        width = max(spec.size for spec in specs)
        bodies = np.zeros((len(keys), width), dtype=np.uint8)
        msg_id = np.empty(len(keys), dtype=np.int64)
        crc_extra = np.empty(len(keys), dtype=np.int64)
        at = 0
        for spec, (_, union, pick_g, pick_c) in zip(specs, due, strict=True):
            picks = np.concatenate((pick_g, pick_c))
            end = at + len(picks)
            if keep[at:end].any():
                records = self.builder.build(spec.name, union, now_us)[picks]
                bodies[at:end, : spec.size] = records.view(np.uint8).reshape(len(picks), spec.size)
            msg_id[at:end] = spec.msg_id
            crc_extra[at:end] = spec.crc_extra
            at = end
        order = order[keep[order]]  # by port, each port's frames in stream order; unheard links dropped
        k = keys[order]
        signed = mode == 2
        rows, lengths = codec.frame_rows(bodies[order], msg_id[order], crc_extra[order], seq_all[order],
                                         self._sysid[k], self._compid[k], signed[k])
        flat_bytes = rows[np.arange(rows.shape[1])[None, :] < lengths[:, None]].tobytes()
        ends = np.cumsum(lengths)
        port_first = np.flatnonzero(np.concatenate(([True], k[1:] != k[:-1])))  # k is sorted: each port's first
        port_keys = k[port_first]
        port_last = np.append(port_first[1:], len(k)) - 1
        starts = (ends - lengths).tolist()
        ends_l = ends.tolist()
        signs = signed.tolist()
        for key, a, b in zip(port_keys.tolist(), port_first.tolist(), port_last.tolist(), strict=True):
            if signs[key]:
                flat[key].send_framed([flat_bytes[starts[j] : ends_l[j]] for j in range(a, b + 1)])
            else:
                flat[key].send_joined(flat_bytes[starts[a] : ends_l[b]], b - a + 1)
