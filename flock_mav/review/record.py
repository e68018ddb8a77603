"""The run record: one run, whatever wrote it (engine trace or MAVLink logs), as review needs it.

All positions are in one shared frame: the thesis frame (x east, y north, metres) with the
engine's global origin, or for MAVLink logs a tangent plane at a reference point. Robots are keyed
by id: the engine's robot index, or for MAVLink logs the vehicle index sysid - 1. Times are in
`time_unit`: seconds for logs ("s"), the engine's dimensionless time for traces ("engine").
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from flock_mav.obstacles import Obstacle


@dataclass
class Track:
    """One robot's ground-truth trajectory: samples at increasing times, linear in between."""

    robot: int
    t: np.ndarray
    xy_m: np.ndarray
    velocity_mps: np.ndarray | None = None
    """(m, 2) velocity (x east, y north) where the log gives it (metres per time unit)."""


@dataclass(frozen=True)
class Activation:
    """One activation (Look, Compute, Move) with what the robot believed, mapped to ids.

    Fields a source does not have are None. `t_report` is when the belief took effect (engine:
    the Compute; agents: the snapshot time of the step). An id is None when a believed point was
    not where any robot was.
    """

    robot: int
    index: int
    t_look: float
    t_report: float
    t_move: float | None = None
    start: tuple[float, float] | None = None
    end: tuple[float, float] | None = None
    """Where the Move really ended (the engine), when known."""
    destination: tuple[float, float] | None = None
    rank_sequence: tuple[int | None, ...] | None = None
    rank: int | None = None
    leader: int | None = None
    suspected: tuple[int | None, ...] | None = None
    target: tuple[float, float] | None = None
    seen: int | None = None
    values: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Crash:
    """A crash fault: the robot stops for good at `position` (None if unknown)."""

    t: float
    robot: int
    position: tuple[float, float] | None = None


@dataclass(frozen=True)
class Collision:
    """A collision reported by the source itself (engine summary, simulator event)."""

    t: float
    robot: int
    other: int | None = None
    obstacle: int | None = None
    distance_m: float | None = None
    impulse: float | None = None


@dataclass(frozen=True)
class Corruption:
    """A memory-corruption window (thesis 6.1): [start_t, end_t) for `robots` (all when empty), case 1-4."""

    start_t: float
    end_t: float
    robots: tuple[int, ...]
    case: int


@dataclass(frozen=True)
class LinkLog:
    """One MAVLink link's frames (a tlog), for link health: arrays aligned frame by frame."""

    path: str
    t_s: np.ndarray
    sysid: np.ndarray
    compid: np.ndarray
    msgid: np.ndarray
    seq: np.ndarray
    names: dict[int, str]
    signed: np.ndarray | None = None
    """Per frame: MAVLink 2 signed (None: not known)."""


@dataclass(frozen=True)
class SourceNote:
    """How reading one file went: whether it is complete, where and why it stops, what was skipped."""

    path: str
    kind: str
    """"engine trace", "tlog"."""
    status: str
    """"complete", "cut short" (a killed run, a full disk), "ends in garbage"."""
    detail: str
    records: int
    skipped_bytes: int = 0
    skipped_runs: int = 0
    end_t: float | None = None
    stop_offset: int | None = None


@dataclass
class RunRecord:
    """Everything the metrics need about one run."""

    source: str
    paths: list[str]
    time_unit: str
    robots: list[int]
    tracks: dict[int, Track]
    start_t: float = 0.0
    end_t: float = 0.0
    speedup: float | None = None
    """Sim seconds per wall second the run asked for (its mission's), None if unknown."""
    labels: dict[int, str] = field(default_factory=dict)
    activations: list[Activation] = field(default_factory=list)
    """Activations as the robots reported them (what each believed)."""
    looks: list[tuple[float, int]] | None = None
    """(t, robot) of every Look as the world recorded it, when it did; else the activations tell."""
    unreported_looks: int = 0
    """Looks the world recorded that no robot's logged belief answers (same vehicle and snapshot id)."""
    crashes: list[Crash] = field(default_factory=list)
    collisions: list[Collision] = field(default_factory=list)
    corruptions: list[Corruption] = field(default_factory=list)
    obstacles: tuple[Obstacle, ...] = ()
    algorithm: str | None = None
    model: str | None = None
    k: int | None = None
    params: dict[str, Any] = field(default_factory=dict)
    path: tuple[tuple[float, float], ...] = ()
    mission_text: str | None = None
    summary: dict[str, Any] | None = None
    links: list[LinkLog] = field(default_factory=list)
    notes: list[SourceNote] = field(default_factory=list)
    reference: dict[str, float] | None = None
    """The tangent plane's origin (lat_deg, lon_deg) for MAVLink logs."""
    remarks: list[str] = field(default_factory=list)
    """What the reader had to assume, for the report."""
    perception: dict[str, Any] | None = None
    """The mission's [perception] (source, look, radio rate/latency/loss/range, silence_s), when known."""
    sim_epoch_s: float | None = None
    """The record time at which the simulator's clock (time_boot_ms, agents' sim_time_ms) read zero."""
    t0_us: int | None = None
    """The tlog stamp of record time zero."""
    handover_t: float | None = None
    """Record time of a mission's handover (mission time 0: every vehicle at altitude), when known."""
    agent_looks: list[Any] = field(default_factory=list)
    """Telemetry perception: every agent's `look` records (flock_mav.metrics.perception.LookRecord)."""
    agent_activations: dict[int, int] = field(default_factory=dict)
    agent_look_rate_violations: dict[int, int] = field(default_factory=dict)
    """Per observer: the Look intervals its agent found outside the bounds its k rests on (own-clock)."""
    """Telemetry perception: the activations each agent's last status record counts (by vehicle)."""
    swarm_fixes: dict[tuple[int, int], Any] = field(default_factory=dict)
    """(receiver, sender) vehicle -> sorted record times of the sender's fixes the receiver's radio delivered."""
    timelines: dict[int, Any] = field(default_factory=dict)
    """MAVLink logs: each vehicle's flight mode, armed state, altitude, battery and STATUSTEXT
    (flock_mav.review.timeline.VehicleTimeline), by vehicle id."""
    exact_breakpoints: bool = False
    """True when tracks hold every point where motion changes (engine): minima between samples are exact."""

    def label(self, robot: int) -> str:
        """How reports name a robot."""
        return self.labels.get(robot, f"robot {robot}")

    @property
    def crash_times(self) -> dict[int, float]:
        """robot -> time of its crash."""
        return {c.robot: c.t for c in self.crashes}

    def positions_at(self, times: np.ndarray) -> np.ndarray:
        """(T, n, 2) positions of `robots` (in that order) at `times`; NaN outside a robot's track.

        A sampled track's last position holds for two of its sample intervals past its end (logs
        of one run end a few records apart)."""
        times = np.asarray(times, dtype=np.float64)
        out = np.full((len(times), len(self.robots), 2), np.nan)
        for col, r in enumerate(self.robots):
            tr = self.tracks.get(r)
            if tr is None or len(tr.t) == 0:
                continue
            hold = 2.0 * float(np.median(np.diff(tr.t))) if len(tr.t) > 1 else 0.0
            for axis in (0, 1):
                out[:, col, axis] = np.interp(times, tr.t, tr.xy_m[:, axis], left=np.nan, right=np.nan)
            late = (times > tr.t[-1]) & (times <= tr.t[-1] + hold)
            out[late, col] = tr.xy_m[-1]
        return out

    def sample_times(self, max_samples: int) -> np.ndarray:
        """Sample instants for time series: every track breakpoint when there are at most
        `max_samples`, otherwise an even grid of `max_samples` over the run."""
        parts = [tr.t for tr in self.tracks.values() if len(tr.t)]
        if not parts:
            return np.zeros(0)
        ts = np.unique(np.concatenate(parts))
        ts = ts[(ts >= self.start_t) & (ts <= self.end_t)] if self.end_t > self.start_t else ts
        if len(ts) <= max_samples:
            return ts
        return np.linspace(float(ts[0]), float(ts[-1]), max_samples)
