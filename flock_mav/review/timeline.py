"""Per-vehicle timelines from MAVLink logs: flight mode, armed, altitude, battery, STATUSTEXT, by system id.

Read from any autopilot's telemetry (no dialect of ours needed): HEARTBEAT (mode and armed state, its
mode names from pymavlink's tables for the vehicle type, as mavflightmodes prints them), the altitude
above home from GLOBAL_POSITION_INT (else LOCAL_POSITION_NED), the battery from SYS_STATUS (else
BATTERY_STATUS, its lowest battery id) and every STATUSTEXT. For each vehicle the log with most of its autopilot's
heartbeats is read (a vehicle's messages appear on several links of one run; this keeps one copy).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from flock_mav.protocol.identity import GCS_SYSID
from flock_mav.review.tlog import TlogScan

ARMED_FLAG = 128
"""MAV_MODE_FLAG_SAFETY_ARMED in HEARTBEAT.base_mode."""
NOT_VEHICLES = (6, 18, 26, 27)
"""HEARTBEAT types that are no vehicle: GCS, onboard controller, gimbal, ADS-B."""
AUTOPILOT_INVALID = 8
AUTOPILOT_ARDUPILOT = 3
AUTOPILOT_PX4 = 12
LANDING_MODES = ("LAND", "QLAND", "AUTOLAND", "LOITERALTQLAND")
"""Modes that bring a vehicle down (ArduCopter, ArduPlane / QuadPlane)."""
SEVERITY = ("EMERGENCY", "ALERT", "CRITICAL", "ERROR", "WARNING", "NOTICE", "INFO", "DEBUG")
"""MAV_SEVERITY names by number."""


@dataclass
class VehicleTimeline:
    """One vehicle's state over time (record times, seconds)."""

    vehicle: int
    sysid: int
    vehicle_type: int | None = None
    modes: list[tuple[float, str]] = field(default_factory=list)
    """(t, mode) at every change of mode, the first heartbeat included."""
    armed: list[tuple[float, bool]] = field(default_factory=list)
    """(t, armed) at every change."""
    end_t: float = 0.0
    """The vehicle's last heartbeat."""
    altitude_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    altitude_m: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """Height above home (metres, up)."""
    battery_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    battery_pct: np.ndarray = field(default_factory=lambda: np.zeros(0))
    battery_v: np.ndarray = field(default_factory=lambda: np.zeros(0))
    texts: list[tuple[float, int, str]] = field(default_factory=list)
    """(t, severity, text) of every STATUSTEXT."""

    def mode_spans(self) -> list[tuple[str, float, float]]:
        """(mode, from, to) for each stretch in one mode, as mavflightmodes lists them."""
        out = []
        for k, (t, name) in enumerate(self.modes):
            end = self.modes[k + 1][0] if k + 1 < len(self.modes) else self.end_t
            out.append((name, t, end))
        return out

    def first_armed(self) -> float | None:
        """When the vehicle was first armed (its takeoff begins)."""
        return next((t for t, a in self.armed if a), None)

    def landing(self, after_t: float = -np.inf) -> float | None:
        """When it first entered a landing mode after `after_t`."""
        return next((t for t, m in self.modes if m in LANDING_MODES and t >= after_t), None)


def mode_text(autopilot: int, vehicle_type: int, base_mode: int, custom_mode: int) -> str:
    """A HEARTBEAT's flight mode by name (ArduPilot's names per vehicle type, PX4's main/sub modes)."""
    from pymavlink import mavutil

    if autopilot == AUTOPILOT_ARDUPILOT:
        table = mavutil.mode_mapping_bynumber(vehicle_type) or {}
        return str(table.get(custom_mode, f"MODE({custom_mode})"))
    if autopilot == AUTOPILOT_PX4:
        return str(mavutil.interpret_px4_mode(base_mode, custom_mode))
    return f"MODE({custom_mode})" if base_mode & 1 else f"BASE({base_mode & ~ARMED_FLAG})"


def _changes(t: np.ndarray, values: list) -> list:
    out: list = []
    for ti, v in zip(t.tolist(), values, strict=True):
        if not out or out[-1][1] != v:
            out.append((float(ti), v))
    return out


def _vehicle_heartbeats(s: TlogScan) -> np.ndarray:
    hb = s.decode("HEARTBEAT")
    keep = (~np.isin(hb["type"], NOT_VEHICLES)) & (hb["autopilot"] != AUTOPILOT_INVALID) & (hb["sysid"] != GCS_SYSID)
    return hb[keep]


def timelines_from_scans(scans: list[TlogScan], t0_us: int,
                         vehicle_ids: Callable[[TlogScan, np.ndarray], np.ndarray]) -> dict[int, VehicleTimeline]:
    """Every vehicle's timeline (by vehicle id) from the scans of one run; `vehicle_ids` maps a scan's
    messages to vehicle ids (mavlink_record's rule)."""
    best: dict[int, tuple[int, TlogScan]] = {}
    for s in scans:
        if not s.has("HEARTBEAT"):
            continue
        hb = _vehicle_heartbeats(s)
        if len(hb) == 0:
            continue
        ids = vehicle_ids(s, hb)
        for vid in np.unique(ids):
            n = int((ids == vid).sum())
            if int(vid) not in best or n > best[int(vid)][0]:
                best[int(vid)] = (n, s)
    out: dict[int, VehicleTimeline] = {}
    for vid, (_, s) in sorted(best.items()):
        hb = _vehicle_heartbeats(s)
        hb = hb[vehicle_ids(s, hb) == vid]
        comps, counts = np.unique(hb["compid"], return_counts=True)
        hb = hb[hb["compid"] == comps[int(np.argmax(counts))]]
        sysid = int(hb["sysid"][0])
        t = (hb["t_us"] - t0_us) / 1e6
        names = [mode_text(int(a), int(ty), int(b), int(c)) for a, ty, b, c in
                 zip(hb["autopilot"], hb["type"], hb["base_mode"], hb["custom_mode"], strict=True)]
        tl = VehicleTimeline(vid, sysid, int(hb["type"][-1]), _changes(t, names),
                             _changes(t, [bool(b & ARMED_FLAG) for b in hb["base_mode"].tolist()]), float(t.max()))

        others = [s, *(o for o in scans if o is not s)]

        def mine(name: str, vid: int = vid, sysid: int = sysid, others: list[TlogScan] = others) -> np.ndarray | None:
            """The vehicle's `name` messages from its chosen log, else from the first other log that has them."""
            for o in others:
                if not o.has(name):
                    continue
                m = o.decode(name, sysid)
                m = m[vehicle_ids(o, m) == vid]
                if name != "STATUSTEXT" and len(m):
                    comps, counts = np.unique(m["compid"], return_counts=True)
                    m = m[m["compid"] == comps[int(np.argmax(counts))]]
                if len(m):
                    return m
            return None

        if (g := mine("GLOBAL_POSITION_INT")) is not None:
            tl.altitude_t, tl.altitude_m = (g["t_us"] - t0_us) / 1e6, g["relative_alt"].astype(np.float64) / 1000.0
        elif (g := mine("LOCAL_POSITION_NED")) is not None:
            tl.altitude_t, tl.altitude_m = (g["t_us"] - t0_us) / 1e6, -g["z"].astype(np.float64)
        if (b := mine("SYS_STATUS")) is not None and (b["battery_remaining"] >= 0).any():
            b = b[b["battery_remaining"] >= 0]
            tl.battery_t = (b["t_us"] - t0_us) / 1e6
            tl.battery_pct = b["battery_remaining"].astype(np.float64)
            tl.battery_v = np.where(b["voltage_battery"] == 65535, np.nan, b["voltage_battery"] / 1000.0)
        elif (b := mine("BATTERY_STATUS")) is not None and (b["battery_remaining"] >= 0).any():
            b = b[b["battery_remaining"] >= 0]
            b = b[b["id"] == b["id"].min()]  # one battery: the first, as SYS_STATUS reports it
            tl.battery_t = (b["t_us"] - t0_us) / 1e6
            tl.battery_pct = b["battery_remaining"].astype(np.float64)
            cells = b["voltages"].astype(np.float64)
            tl.battery_v = np.where(cells == 65535, 0.0, cells).sum(axis=1) / 1000.0
        if (st := mine("STATUSTEXT")) is not None:
            tl.texts = [(float((r["t_us"] - t0_us) / 1e6), int(r["severity"]),
                         bytes(r["text"]).split(b"\0", 1)[0].decode("utf-8", "replace")) for r in st]
        out[vid] = tl
    return out
