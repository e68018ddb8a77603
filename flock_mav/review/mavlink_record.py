"""MAVLink logs (tlog scans) -> run record: trajectories by vehicle, link health, our dialect's events.

What needs no dialect works on any tool's tlog (ArduPilot, PX4, MAVProxy; one vehicle or several):
each vehicle's trajectory from GLOBAL_POSITION_INT (or LOCAL_POSITION_NED), its velocity, and the
link's health. Positions go to one tangent plane (flock_mav.protocol.geodesy) in the thesis frame
(x east, y north): at the mission's origin when a mission is known, else at the first vehicle's
home or first fix. Vehicle ids are vehicle indexes (sysid - 1; the world tlog's component id tells
vehicles beyond 254 apart). Times are the log's record clock in seconds from the run's first record:
the simulator stamps every tlog with its own clock, so these are sim seconds.

With our dialect: the world tlog's FLOCK_EVENTs give crashes, collisions, activations (Looks),
answers and move ends; the agents' FLOCK_AGENT_BELIEF / FLOCK_AGENT_SUSPECTED (companion links)
give what each agent believed, in its own LOCAL_NED, mapped here to vehicles from ground truth.
"""

from __future__ import annotations

import math
import re
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from flock_mav.errors import PeerError
from flock_mav.protocol.geodesy import GeoPoint, TangentPlane
from flock_mav.protocol.identity import AGENT_COMPID, GCS_SYSID, truth_index
from flock_mav.protocol.modes import CopterMode
from flock_mav.protocol.units import e7_to_deg
from flock_mav.review.link_security import signed_mask
from flock_mav.review.record import Activation, Collision, Corruption, Crash, LinkLog, RunRecord, SourceNote, Track
from flock_mav.review.timeline import timelines_from_scans
from flock_mav.review.tlog import TlogScan, own_dialect

NO_INDEX = 65535
"""FLOCK_EVENT's "no vehicle / no obstacle"."""
MATCH_M = 0.5
"""A believed point within this of a vehicle's true position (at the Look) is that vehicle."""
_VEHICLE_FILE = re.compile(r"vehicle(\d+)-")
"""The simulator's link tlogs are named vehicleNNN-LINK.tlog."""


def note_of(s: TlogScan, t0_us: int) -> SourceNote:
    """How reading the scan went, with the time its last valid record has."""
    end = float((s.t_us.max() - t0_us) / 1e6) if s.records else None
    detail = s.detail
    if s.skipped_bytes:
        runs = ", ".join(f"{ln} at byte {off}" for off, ln in s.skipped_runs[:5])
        more = f" and {len(s.skipped_runs) - 5} more" if len(s.skipped_runs) > 5 else ""
        detail += f"; {s.skipped_bytes} bytes that are not MAVLink skipped ({runs}{more})"
    if s.status == "cut short" and end is not None:
        detail += f"; reviewed up to t = {end:.3f} s"
    return SourceNote(s.path, "tlog", s.status, detail, s.records, s.skipped_bytes, len(s.skipped_runs), end,
                      s.stop_offset)


def is_truth(s: TlogScan) -> bool:
    """True for the simulator's world tlog (it alone writes FLOCK_EVENT)."""
    return s.has("FLOCK_EVENT")


def vehicle_ids(s: TlogScan, msgs: np.ndarray) -> np.ndarray:
    """Vehicle index of each message of scan `s` (world tlog: from sysid and compid; else sysid - 1,
    or the index in a simulator link tlog's file name)."""
    if is_truth(s):
        return np.array([truth_index(int(a), int(b)) for a, b in zip(msgs["sysid"], msgs["compid"], strict=True)],
                        dtype=np.int64)
    m = _VEHICLE_FILE.search(Path(s.path).name)
    if m is not None:
        return np.full(len(msgs), int(m.group(1)), dtype=np.int64)
    return msgs["sysid"].astype(np.int64) - 1


def _reference(scans: list[TlogScan]) -> GeoPoint | None:
    """The first vehicle's home (GPS_GLOBAL_ORIGIN, HOME_POSITION) or else its first position fix."""
    for name, lat_f, lon_f in (("GPS_GLOBAL_ORIGIN", "latitude", "longitude"), ("HOME_POSITION", "latitude",
                               "longitude"), ("GLOBAL_POSITION_INT", "lat", "lon")):
        best: tuple[int, int, float, float] | None = None
        for s in scans:
            if not s.has(name):
                continue
            g = s.decode(name)
            g = g[((g[lat_f] != 0) | (g[lon_f] != 0)) & (g["sysid"] != GCS_SYSID)]
            if len(g) == 0:
                continue
            first = g[np.lexsort((g["t_us"], g["sysid"]))][0]
            cand = (int(first["sysid"]), int(first["t_us"]), float(e7_to_deg(first[lat_f])),
                    float(e7_to_deg(first[lon_f])))
            if best is None or cand[:2] < best[:2]:
                best = cand
        if best is not None:
            return GeoPoint(best[2], best[3], 0.0)
    return None


def _east_north(plane: TangentPlane, lat_e7: np.ndarray, lon_e7: np.ndarray) -> np.ndarray:
    north, east, _ = plane.to_local(e7_to_deg(np.asarray(lat_e7, dtype=np.float64)),
                                    e7_to_deg(np.asarray(lon_e7, dtype=np.float64)))
    return np.stack([np.atleast_1d(east), np.atleast_1d(north)], axis=1)


def homes(scans: list[TlogScan], plane: TangentPlane | None) -> dict[int, np.ndarray]:
    """Each vehicle's home (its LOCAL_NED origin) in the plane, x east, y north (from GPS_GLOBAL_ORIGIN)."""
    out: dict[int, np.ndarray] = {}
    if plane is None:
        return out
    for s in sorted(scans, key=lambda s: not is_truth(s)):
        if not s.has("GPS_GLOBAL_ORIGIN"):
            continue
        g = s.decode("GPS_GLOBAL_ORIGIN")
        ids = vehicle_ids(s, g)
        for i in np.unique(ids):
            if int(i) in out:
                continue
            row = g[ids == i][-1]
            out[int(i)] = _east_north(plane, row["latitude"], row["longitude"])[0]
    return out


def tracks_from_scans(scans: list[TlogScan], t0_us: int, plane: TangentPlane | None,
                      home: dict[int, np.ndarray]) -> tuple[dict[int, Track], list[str]]:
    """Trajectories by vehicle id: from the world tlog when there is one, else from the scan with
    most position messages per vehicle. Returns the tracks and remarks on how they were obtained."""
    remarks: list[str] = []
    tracks: dict[int, Track] = {}
    rank: dict[int, tuple[bool, int]] = {}
    for s in scans:
        truth = is_truth(s)
        for name in ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED"):
            if not s.has(name) or (name == "GLOBAL_POSITION_INT" and plane is None):
                continue
            allm = s.decode(name)
            allm = allm[allm["sysid"] != GCS_SYSID]
            if name == "GLOBAL_POSITION_INT":
                allm = allm[(allm["lat"] != 0) | (allm["lon"] != 0)]
            ids = vehicle_ids(s, allm)
            for vid in np.unique(ids):
                m = allm[ids == vid]
                if not truth:
                    comps, counts = np.unique(m["compid"], return_counts=True)
                    m = m[m["compid"] == comps[int(np.argmax(counts))]]
                vid = int(vid)
                key = (truth, len(m) + (1 if name == "GLOBAL_POSITION_INT" else 0))
                if vid in rank and rank[vid] >= key:
                    continue
                m = m[np.argsort(m["t_us"], kind="stable")]
                t = (m["t_us"] - t0_us) / 1e6
                if name == "GLOBAL_POSITION_INT":
                    assert plane is not None
                    xy = _east_north(plane, m["lat"], m["lon"])
                    vel = np.stack([m["vy"], m["vx"]], axis=1).astype(np.float64) / 100.0
                else:
                    xy = np.stack([m["y"], m["x"]], axis=1).astype(np.float64)
                    vel = np.stack([m["vy"], m["vx"]], axis=1).astype(np.float64)
                    if vid in home:
                        xy = xy + home[vid]
                    else:
                        remarks.append(f"vehicle {vid}: positions from LOCAL_POSITION_NED, relative to its own "
                                       "origin (no GPS_GLOBAL_ORIGIN in the log)")
                tracks[vid] = Track(vid, t.astype(np.float64), xy, vel)
                rank[vid] = key
    return tracks, remarks


def link_of(s: TlogScan, t0_us: int) -> LinkLog:
    """The scan's frames as one link's log (for link health)."""
    return LinkLog(s.path, (s.t_us - t0_us) / 1e6, s.sysid, s.compid, s.msgid, s.seq, s.names(),
                   signed_mask(s.data, s.payload_at, s.version))


@dataclass
class _Events:
    crashes: list[Crash] = field(default_factory=list)
    collisions: list[Collision] = field(default_factory=list)
    looks: dict[tuple[int, int], float] = field(default_factory=dict)
    answers: dict[tuple[int, int], tuple[float, tuple[float, float] | None]] = field(default_factory=dict)
    corruptions: list[Corruption] = field(default_factory=list)
    stragglers: int = 0
    """Activations not answered in time while their vehicle flew in GUIDED (its agent at work)."""
    stragglers_stopped: int = 0
    """Those whose vehicle was no longer in GUIDED (landing: its agent had stopped), not counted above."""


def _ned_xy(home: dict[int, np.ndarray], vid: int, north: float, east: float) -> tuple[float, float] | None:
    if not (math.isfinite(north) and math.isfinite(east)):
        return None
    h = home.get(vid, np.zeros(2))
    return float(h[0] + east), float(h[1] + north)


HEARTBEAT_LAG_US = 1_000_000
"""The world tlog's heartbeats are 1 Hz: a vehicle's mode at t is the one its heartbeat shows within 1 s."""


class _Modes:
    """Each vehicle's mode over time by a world tlog's heartbeats (decoded on first use)."""

    def __init__(self, s: TlogScan) -> None:
        self.scan = s
        self._hb: tuple[np.ndarray, np.ndarray] | None = None

    def in_guided(self, vehicle: int, t_us: int) -> bool:
        """Whether `vehicle` was in GUIDED at t_us (True when no heartbeat says otherwise)."""
        if self._hb is None:
            hb = self.scan.decode("HEARTBEAT") if self.scan.has("HEARTBEAT") else np.zeros(0)
            self._hb = (hb, vehicle_ids(self.scan, hb) if len(hb) else np.zeros(0, dtype=np.int64))
        hb, ids = self._hb
        if not len(hb):
            return True
        mine = hb[(ids == vehicle) & (hb["t_us"] <= t_us + HEARTBEAT_LAG_US)]
        return not len(mine) or int(mine["custom_mode"][-1]) == CopterMode.GUIDED


def _events(scans: list[TlogScan], t0_us: int, epoch_us: int, home: dict[int, np.ndarray]) -> _Events:
    mav = own_dialect()
    out = _Events()
    if mav is None:
        return out
    for s in scans:
        if s.has("FLOCK_EVENT"):
            modes = _Modes(s)
            ev = s.decode("FLOCK_EVENT")
            for e in ev:
                t = (int(e["t_us"]) - t0_us) / 1e6
                vid, kind = int(e["vehicle"]), int(e["kind"])
                at = _ned_xy(home, vid, float(e["x"]), float(e["y"]))
                if kind == mav.FLOCK_EVENT_CRASH:
                    out.crashes.append(Crash(t, vid, at))
                elif kind == mav.FLOCK_EVENT_COLLISION:
                    other = None if int(e["other"]) == NO_INDEX else int(e["other"])
                    obst = None if int(e["obstacle"]) == NO_INDEX else int(e["obstacle"])
                    out.collisions.append(Collision(t, vid, other, obst, impulse=float(e["impulse"])))
                elif kind == mav.FLOCK_EVENT_ACTIVATION:
                    out.looks[(vid, int(e["snapshot_id"]))] = t
                elif kind == mav.FLOCK_EVENT_ANSWER:
                    out.answers[(vid, int(e["snapshot_id"]))] = (t, at)
                elif kind == mav.FLOCK_EVENT_STRAGGLER:
                    if modes.in_guided(vid, int(e["t_us"])):
                        out.stragglers += 1
                    else:
                        out.stragglers_stopped += 1
        if s.has("FLOCK_AGENT_FAULT"):
            for f in s.decode("FLOCK_AGENT_FAULT"):
                if int(f["kind"]) == mav.FLOCK_AGENT_FAULT_MEMORY_CORRUPTION:
                    start = (epoch_us + 1000 * int(f["start_ms"]) - t0_us) / 1e6
                    end = (epoch_us + 1000 * int(f["end_ms"]) - t0_us) / 1e6
                    out.corruptions.append(Corruption(start, end, (int(f["target_system"]) - 1,), int(f["variant"])))
    first: dict[int, Crash] = {}
    for c in sorted(out.crashes, key=lambda c: c.t):
        first.setdefault(c.robot, c)
    out.crashes = sorted(first.values(), key=lambda c: c.t)
    out.corruptions = sorted(set(out.corruptions), key=lambda c: (c.start_t, c.robots))
    return out


class _Matcher:
    """Maps points an agent believed (its LOCAL_NED) to vehicles, from ground truth at the Look."""

    def __init__(self, record: RunRecord, home: dict[int, np.ndarray], match_m: float) -> None:
        self.record = record
        self.home = home
        self.match_m = match_m
        self.unmatched = 0

    def ids(self, vid: int, t: float, north: np.ndarray, east: np.ndarray) -> list[int | None]:
        if len(north) == 0:
            return []
        truth = self.record.positions_at(np.array([t]))[0]
        h = self.home.get(vid, np.zeros(2))
        pts = np.stack([h[0] + east, h[1] + north], axis=1)
        d = np.hypot(truth[None, :, 0] - pts[:, None, 0], truth[None, :, 1] - pts[:, None, 1])
        d = np.where(np.isfinite(d), d, np.inf)
        out: list[int | None] = []
        for row in d:
            j = int(np.argmin(row)) if len(row) else -1
            if j >= 0 and row[j] <= self.match_m:
                out.append(self.record.robots[j])
            else:
                out.append(None)
                self.unmatched += 1
        return out


def _beliefs(scans: list[TlogScan], t0_us: int, epoch_us: int, record: RunRecord, home: dict[int, np.ndarray],
             ev: _Events, match_m: float) -> list[Activation]:
    mav = own_dialect()
    if mav is None:
        return []
    matcher = _Matcher(record, home, match_m)
    acts: list[Activation] = []
    seen: set[tuple[int, int]] = set()
    for s in scans:
        if not s.has("FLOCK_AGENT_BELIEF"):
            continue
        bel = s.decode("FLOCK_AGENT_BELIEF")
        bel = bel[bel["compid"] == AGENT_COMPID] if (bel["compid"] == AGENT_COMPID).any() else bel
        parts: dict[tuple[int, int], dict[int, np.ndarray]] = defaultdict(dict)
        counts: dict[tuple[int, int], int] = {}
        if s.has("FLOCK_AGENT_SUSPECTED"):
            sus = s.decode("FLOCK_AGENT_SUSPECTED")
            sus_ids = vehicle_ids(s, sus)
            for vid, p in zip(sus_ids, sus, strict=True):
                key = (int(vid), int(p["snapshot_id"]))
                c = int(p["count"])
                parts[key][int(p["part_index"])] = np.stack([p["x"][:c], p["y"][:c]], axis=1).astype(np.float64)
                counts[key] = int(p["part_count"])
        ids = vehicle_ids(s, bel)
        for vid, b in zip(ids, bel, strict=True):
            vid = int(vid)
            sid = int(b["snapshot_id"])
            if (vid, sid) in seen:
                continue  # an answer repeated for a resent snapshot: still one activation
            seen.add((vid, sid))
            t_look = ev.looks.get((vid, sid), (epoch_us + 1000 * int(b["time_boot_ms"]) - t0_us) / 1e6)
            t_rep = max(t_look, (int(b["t_us"]) - t0_us) / 1e6)
            flags = int(b["flags"])
            leader = None
            if flags & mav.FLOCK_AGENT_BELIEF_IS_LEADER:
                leader = vid
            elif flags & mav.FLOCK_AGENT_BELIEF_HAS_LEADER:
                leader = matcher.ids(vid, t_look, np.array([b["leader_x"]], dtype=np.float64),
                                     np.array([b["leader_y"]], dtype=np.float64))[0]
            suspected: tuple[int | None, ...] | None = None
            n_sus = int(b["suspected_count"])
            key = (vid, sid)
            if n_sus == 0:
                suspected = ()
            elif key in parts and len(parts[key]) == counts.get(key, -1):
                pts = np.concatenate([parts[key][i] for i in sorted(parts[key])])[:n_sus]
                suspected = tuple(matcher.ids(vid, t_look, pts[:, 0], pts[:, 1]))
            target = _ned_xy(home, vid, float(b["target_x"]), float(b["target_y"])) if (
                flags & mav.FLOCK_AGENT_BELIEF_HAS_TARGET) else None
            dest = _ned_xy(home, vid, float(b["destination_x"]), float(b["destination_y"]))
            answer = ev.answers.get(key)
            acts.append(Activation(
                robot=vid, index=int(b["activation_count"]), t_look=t_look, t_report=t_rep,
                t_move=answer[0] if answer else None, destination=dest,
                rank=int(b["rank"]) if flags & mav.FLOCK_AGENT_BELIEF_HAS_RANK else None,
                leader=leader, suspected=suspected, target=target,
                values={"snapshot_id": sid, "memory_digest": int(b["memory_digest"]),
                        "robot_count": int(b["robot_count"])},
            ))
    if matcher.unmatched:
        record.remarks.append(f"{matcher.unmatched} believed positions matched no vehicle within {match_m:g} m")
    return acts


def _epoch_us(scans: list[TlogScan]) -> int | None:
    """The sim clock's zero as a record time stamp: stamp - time_boot_ms of ground-truth messages."""
    best = None
    for s in scans:
        if not is_truth(s):
            continue
        g = s.decode("FLOCK_EVENT") if s.has("FLOCK_EVENT") else None
        for arr in (g, s.decode("LOCAL_POSITION_NED") if s.has("LOCAL_POSITION_NED") else None):
            if arr is None or len(arr) == 0:
                continue
            e = int((arr["t_us"] - 1000 * arr["time_boot_ms"].astype(np.int64)).min())
            best = e if best is None else min(best, e)
    return best


def record_from_scans(scans: list[TlogScan], source: str = "tlog", origin: GeoPoint | None = None,
                      match_m: float = MATCH_M) -> RunRecord:
    """A run record from one or more tlogs of the same run (PeerError when none has a valid record).

    `origin` fixes the tangent plane (a mission's origin); by default the first vehicle's home.
    """
    live = [s for s in scans if s.records]
    if not live:
        names = ", ".join(s.path for s in scans)
        raise PeerError(f"no valid MAVLink record in {names}")
    t0 = int(min(int(s.t_us.min()) for s in live))
    t_end = float(max(int(s.t_us.max()) for s in live) - t0) / 1e6
    ref = origin or _reference(live)
    plane = TangentPlane(ref) if ref is not None else None
    home = homes(live, plane)
    tracks, remarks = tracks_from_scans(live, t0, plane, home)
    epoch = _epoch_us(live)
    ev = _events(live, t0, t0 if epoch is None else epoch, home)
    robots = sorted(set(tracks) | {c.robot for c in ev.crashes})
    for c in ev.crashes:  # a crashed vehicle stays where it stopped until the end
        tr = tracks.get(c.robot)
        if tr is not None and len(tr.t) and tr.t[-1] < t_end:
            keep = tr.t <= c.t
            last = tr.xy_m[keep][-1] if keep.any() else tr.xy_m[0]
            vel = None if tr.velocity_mps is None else np.vstack([tr.velocity_mps[keep], np.zeros((1, 2))])
            tracks[c.robot] = Track(c.robot, np.append(tr.t[keep], t_end), np.vstack([tr.xy_m[keep], last]), vel)
    record = RunRecord(
        source=source, paths=[s.path for s in scans], time_unit="s", robots=robots, tracks=tracks, start_t=0.0,
        end_t=t_end, labels={r: f"vehicle {r} (sysid {r + 1})" for r in robots}, crashes=ev.crashes,
        collisions=sorted(ev.collisions, key=lambda c: c.t), corruptions=ev.corruptions,
        links=[link_of(s, t0) for s in live if not is_truth(s)] or [link_of(s, t0) for s in live],
        notes=[note_of(s, t0) for s in scans],
    )
    record.t0_us = t0
    record.timelines = timelines_from_scans(live, t0, vehicle_ids)
    record.sim_epoch_s = None if epoch is None else (epoch - t0) / 1e6
    record.activations = _beliefs(live, t0, t0 if epoch is None else epoch, record, home, ev, match_m)
    if ev.looks:
        record.looks = sorted((t, v) for (v, _), t in ev.looks.items())
        reported = {(a.robot, a.values.get("snapshot_id")) for a in record.activations}
        record.unreported_looks = len(set(ev.looks) - reported)
    if not record.activations and ev.looks:
        record.activations = [Activation(robot=v, index=sid, t_look=t, t_report=t,
                                         t_move=ev.answers.get((v, sid), (None, None))[0],
                                         destination=ev.answers.get((v, sid), (None, None))[1])
                              for (v, sid), t in sorted(ev.looks.items(), key=lambda kv: kv[1])]
    else:
        record.activations.sort(key=lambda a: (a.t_look, a.robot))
    if ev.stragglers or ev.stragglers_stopped:
        record.remarks.append(f"{ev.stragglers} activations were not answered in time (stragglers)" + (
            f"; {ev.stragglers_stopped} more after their vehicle left GUIDED (landing: its agent had stopped) are "
            "not counted" if ev.stragglers_stopped else ""))
    if ref is not None:
        record.reference = {"lat_deg": ref.lat_deg, "lon_deg": ref.lon_deg}
    record.remarks.extend(sorted(set(remarks)))
    return record
