"""The neighbour table of telemetry perception, sans-IO: fixes in, anonymous snapshots out.

Fed with the other vehicles' position fixes as they are heard on the swarm channel (common-dialect
GLOBAL_POSITION_INT; LOCAL_POSITION_NED when every vehicle's LOCAL_NED shares one origin), it keeps
the latest fix of every system id and, at a Look, gives the points in the agent's own thesis frame
(x east, y north, origin its home), identities dropped and sorted by position. Time is the agent's
clock, passed in as `now_s`; nothing here reads a clock or a socket.

"No news" is not "no motion" (docs/thesis-notes.md, Algorithm 1 with telemetry): a Look that begins
at t asks for news of every neighbour, a fix received at or after t + the radio's latency bound (so
taken after t), and is complete when every neighbour has news or is *silent*, unheard for
`silence_s`. A silent neighbour keeps its last fix, motionless (the crash model: a crashed vehicle
goes link-silent where it stopped), unless `keep_silent` is off (algorithms without failure
detection forget it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flock_mav.geometry import canonical_order
from flock_mav.protocol.frames import ned_to_thesis
from flock_mav.protocol.geodesy import GeoPoint, TangentPlane

DEFAULT_SILENCE_S = 1.0
"""A neighbour unheard for this long is silent (ten broadcast periods at 10 Hz)."""


@dataclass
class Fix:
    """The latest fix of one system: where it said it was, when (its own clock) and when we heard it."""

    sysid: int
    time_boot_ms: int
    """The sender's time_boot_ms of the fix."""
    received_s: float
    """When the fix arrived, on the agent's clock."""
    lat_deg: float = math.nan
    lon_deg: float = math.nan
    alt_m: float = math.nan
    local_ne: tuple[float, float] | None = None
    """North, east in the shared LOCAL_NED origin (LOCAL_POSITION_NED), when that is the source."""
    relative_alt_m: float = math.nan
    """Height above the sender's home (GLOBAL_POSITION_INT.relative_alt), NaN when not known."""


@dataclass(frozen=True)
class TableLook:
    """What one Look saw: the points (thesis frame, own included, sorted) and the fixes' ages."""

    points: np.ndarray
    own: np.ndarray
    ages_s: np.ndarray
    """Per neighbour used: seconds since its fix arrived (agent's clock)."""
    fix_lags_ms: np.ndarray
    """Per neighbour used: our vehicle's time minus the fix's time_boot_ms (meaningful on a shared clock)."""
    silent: int
    """Neighbours in the snapshot that were silent (kept at their last fix)."""


class NeighbourTable:
    """Latest fix per system id, converted to the owner's frame at each Look."""

    def __init__(self, own_sysid: int | None = None, silence_s: float = DEFAULT_SILENCE_S,
                 keep_silent: bool = True, range_m: float = math.inf,
                 shared_origin: GeoPoint | None = None) -> None:
        if not (math.isfinite(silence_s) and silence_s > 0):
            raise ValueError(f"silence_s must be a finite number > 0, got {silence_s!r}")
        self.own_sysid = own_sysid
        self.silence_s = silence_s
        self.keep_silent = keep_silent
        self.range_m = range_m
        self.shared_origin = shared_origin
        """The common origin of every vehicle's LOCAL_NED, if known (then LOCAL_POSITION_NED fixes are used)."""
        self.fixes: dict[int, Fix] = {}
        self.agents_active: dict[int, bool] = {}
        """Per system id, whether its onboard agent's latest HEARTBEAT heard here said MAV_STATE_ACTIVE."""
        self.home: GeoPoint | None = None
        self._plane: TangentPlane | None = None
        self._shared_offset_ne = np.zeros(2)
        self.fixes_in = 0
        self.fixes_stale = 0
        """Fixes that were not newer than the one held (duplicates, reordering)."""

    def set_home(self, home: GeoPoint) -> None:
        """The owner's home: the origin of its thesis frame."""
        self.home = home
        self._plane = TangentPlane(home)
        if self.shared_origin is not None:
            n, e, _ = TangentPlane(self.shared_origin).to_local(home.lat_deg, home.lon_deg)
            self._shared_offset_ne = np.array([n, e])

    # -- inputs ---------------------------------------------------------------------------------
    def _accept(self, sysid: int, time_boot_ms: int, now_s: float) -> Fix | None:
        if sysid == self.own_sysid:
            return None
        self.fixes_in += 1
        old = self.fixes.get(sysid)
        if old is not None and time_boot_ms <= old.time_boot_ms:
            self.fixes_stale += 1
            return None
        fix = Fix(sysid, time_boot_ms, now_s)
        self.fixes[sysid] = fix
        return fix

    def add_global(self, sysid: int, time_boot_ms: int, lat_deg: float, lon_deg: float, alt_m: float,
                   now_s: float, relative_alt_m: float = math.nan) -> bool:
        """A GLOBAL_POSITION_INT fix (degrees, metres AMSL, height above its home) heard at now_s; False if
        not newer than the held one."""
        fix = self._accept(sysid, time_boot_ms, now_s)
        if fix is None:
            return False
        fix.lat_deg, fix.lon_deg, fix.alt_m, fix.relative_alt_m = lat_deg, lon_deg, alt_m, relative_alt_m
        return True

    def add_agent_heartbeat(self, sysid: int, active: bool) -> None:
        """A neighbour's onboard agent's HEARTBEAT (the swarm channel carries them when it forwards
        every component, as a router does)."""
        if sysid != self.own_sysid:
            self.agents_active[sysid] = active

    def not_started(self, altitude_m: float, tolerance_m: float, now_s: float) -> list[int]:
        """System ids heard (not silent) that have not started flocking: not within tolerance of
        `altitude_m` above their home, or with no ACTIVE HEARTBEAT of their agent heard."""
        low = set(self.below(altitude_m, tolerance_m, now_s))
        low |= {s for s, f in self.fixes.items() if not self.silent(f, now_s) and not self.agents_active.get(s)}
        return sorted(low)

    def below(self, altitude_m: float, tolerance_m: float, now_s: float) -> list[int]:
        """System ids heard (not silent) whose latest fix is not within tolerance of `altitude_m` above
        their home: vehicles still taking off (unknown heights do not count)."""
        return [s for s, f in self.fixes.items() if not self.silent(f, now_s)
                and abs(f.relative_alt_m - altitude_m) > tolerance_m]

    def add_local(self, sysid: int, time_boot_ms: int, north_m: float, east_m: float, now_s: float) -> bool:
        """A LOCAL_POSITION_NED fix about the shared origin; ignored (False) when no shared origin is known."""
        if self.shared_origin is None:
            return False
        fix = self._accept(sysid, time_boot_ms, now_s)
        if fix is None:
            return False
        fix.local_ne = (north_m, east_m)
        return True

    # -- news ---------------------------------------------------------------------------------
    def silent(self, fix: Fix, now_s: float) -> bool:
        """Whether nothing has been heard from `fix`'s system for silence_s."""
        return now_s - fix.received_s >= self.silence_s

    def waiting_for(self, now_s: float, news_after_s: float) -> list[int]:
        """System ids with no fix received at or after `news_after_s` that are not silent yet: a Look
        now would see them where they were (no news), which Algorithm 1 cannot tell from no motion."""
        return [s for s, f in self.fixes.items() if f.received_s < news_after_s and not self.silent(f, now_s)]

    def complete(self, now_s: float, news_after_s: float) -> bool:
        """Whether every neighbour has a fix received at or after `news_after_s`, or is silent."""
        return not self.waiting_for(now_s, news_after_s)

    def wait_left_s(self, now_s: float, news_after_s: float) -> float:
        """How long a Look waits at the latest (until every neighbour without news is silent), 0 if complete."""
        waits = [f.received_s + self.silence_s - now_s for s, f in self.fixes.items()
                 if s in self.waiting_for(now_s, news_after_s)]
        return max(0.0, max(waits, default=0.0))

    # -- the Look -------------------------------------------------------------------------------
    def look(self, own_xy: np.ndarray, now_s: float, own_time_ms: int = 0) -> TableLook:
        """The snapshot now: every neighbour's latest fix in the thesis frame plus `own_xy`, sorted by
        position. Needs the home (set_home) for global fixes."""
        own = np.asarray(own_xy, dtype=np.float64).reshape(2)
        if not self.keep_silent:
            for s in [s for s, f in self.fixes.items() if self.silent(f, now_s)]:
                del self.fixes[s]
        fixes = list(self.fixes.values())
        ne = self._north_east(fixes)
        xy = ned_to_thesis(ne).reshape(-1, 2)
        keep = np.isfinite(xy).all(axis=1)
        if math.isfinite(self.range_m):
            keep &= ((xy - own) ** 2).sum(axis=1) <= self.range_m * self.range_m
        used = [f for f, k in zip(fixes, keep.tolist(), strict=True) if k]
        points = np.vstack([xy[keep], own[None, :]])
        points = points[canonical_order(points)]
        ages = np.array([now_s - f.received_s for f in used], dtype=np.float64)
        lags = np.array([own_time_ms - f.time_boot_ms for f in used], dtype=np.float64)
        silent = sum(1 for f in used if self.silent(f, now_s))
        return TableLook(points, own, ages, lags, silent)

    def _north_east(self, fixes: list[Fix]) -> np.ndarray:
        """(m, 2) north, east of each fix about the owner's home (NaN where it cannot be placed yet)."""
        out = np.full((len(fixes), 2), np.nan)
        glob = [k for k, f in enumerate(fixes) if f.local_ne is None]
        if glob and self._plane is not None:
            lat = np.array([fixes[k].lat_deg for k in glob])
            lon = np.array([fixes[k].lon_deg for k in glob])
            north, east, _ = self._plane.to_local(lat, lon)
            out[glob, 0], out[glob, 1] = north, east
        loc = [k for k, f in enumerate(fixes) if f.local_ne is not None]
        if loc and self.home is not None:
            out[loc] = np.array([fixes[k].local_ne for k in loc]) - self._shared_offset_ne
        return out
