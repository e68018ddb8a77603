"""The Look-Compute-Move engine: runs a sans-IO algorithm exactly as the thesis's robot model says.

Robots are points in the plane. The scheduler decides when each robot Looks and when its Move
starts and ends; the engine builds the robot's anonymous snapshot in the robot's private frame,
calls the algorithm's pure `step`, converts the destination back and moves the robot (linearly in
time, possibly stopping early but by at least delta, Assumption 1). Crashed robots stop where they
are and stay visible. Every event can go to a JSON Lines trace with the true global positions.
"""

from __future__ import annotations

import gc
import heapq
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, is_dataclass
from typing import Any

import numpy as np

from flock_mav import algorithms
from flock_mav.algorithms.base import Report, Snapshot
from flock_mav.algorithms.ft.ranking import ambiguous_ties, tie_band_m
from flock_mav.errors import ParameterError
from flock_mav.geometry import EPS_M
from flock_mav.lcm.config import EngineConfig
from flock_mav.lcm.layouts import make_layout
from flock_mav.lcm.trace import TRACE_FORMAT, TRACE_VERSION, TraceSink
from flock_mav.memory_corruption import corrupt_memory
from flock_mav.obstacles import Obstacle
from flock_mav.schedule import LOOK, Adversary, RealizedK, ReplayScheduler, Scheduler, make_scheduler

WAIT, LOOKED, MOVING = 0, 1, 2
MATCH_TOL_M = 1e-6
"""A reported point within this of a seen robot is that robot (reports copy snapshot points)."""
COMPLEX_FRAME_N = 200
"""From this many robots on, a Look's frame change subtracts complex numbers: componentwise, the
same IEEE subtractions as `points - offset`, faster once the broadcast over (x, y) pairs costs more
than the two views (measured: equal at n = 100, 2.6 against 6.9 us at n = 1,000)."""
_NONE = np.zeros((0, 2))
_NONE.setflags(write=False)
_min = np.minimum.reduce  # what ndarray.min computes, without its Python layer


@dataclass
class RunResult:
    """What a run leaves: the events (if kept), the summary, and the final true positions."""

    config: EngineConfig
    summary: dict[str, Any]
    events: list[dict[str, Any]] = field(default_factory=list)
    positions: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    crashed: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))


class _World:
    """True global state of the robots. A robot Moving since t0 for `dur` from `base` at velocity
    `vel` is at base + vel * clip(t - t0, 0, dur); a resting robot has vel = 0. The arrays are
    updated row by row at each Move start and end, so a Look interpolates every robot at once;
    what is read one robot at a time (resting position, destination, moving) is kept in lists."""

    def __init__(self, start: np.ndarray) -> None:
        n = len(start)
        self.pos = start.astype(np.float64).copy()  # resting positions (start of the current Move)
        self.rest: list[tuple[float, float]] = [(x, y) for x, y in self.pos.tolist()]  # the same, as floats
        self.mv_to = list(self.rest)
        self.vel = np.zeros((n, 2))
        self.t0 = np.zeros((n, 2))
        self.dur = np.zeros((n, 2))
        """Each robot's Move start and duration, twice per row: shaped as `vel`, so the interpolation
        runs over whole arrays in one inner loop instead of broadcasting a column over pairs."""
        self.is_moving = [False] * n
        self.motion: list[tuple[float, float, float, float]] = [(0.0, 0.0, 0.0, 0.0)] * n
        """(t0, dur, vx, vy) of each robot, as floats: the rows of t0, dur and vel."""
        self.n_moving = 0
        self.track = False
        """True: also keep `moving` and `speed` as arrays (the separation check reads them)."""
        self.moving = np.zeros(n, dtype=bool)
        self.speed = np.zeros(n)
        self._buf = np.empty((n, 2))
        self._t0_rows, self._dur_rows = list(self.t0), list(self.dur)
        self._pos_rows, self._vel_rows = list(self.pos), list(self.vel)
        """One view per row, made once: two scalar writes cost less than a row assignment."""
        self._at_t = math.nan
        self._at: np.ndarray = self.pos
        self.version = 0
        """Bumped at every change of motion: positions at a time are cached until the next one."""

    def at(self, t: float) -> np.ndarray:
        """Positions of all robots at time t (robots mid-move interpolated). Read-only: the array
        is shared with later calls at the same t until the next change of motion."""
        if not self.n_moving:
            return self.pos
        if t == self._at_t:
            return self._at
        buf = self._buf
        np.subtract(t, self.t0, out=buf)
        np.maximum(buf, 0.0, out=buf)
        np.minimum(buf, self.dur, out=buf)  # the clip to [0, dur], as np.clip computes it
        out = self.vel * buf
        out += self.pos
        self._at_t, self._at = t, out
        return out

    def one_at(self, r: int, t: float) -> tuple[float, float]:
        """Robot r's position at t, as `at` computes it (the same IEEE operations, in floats)."""
        t0, dur, vx, vy = self.motion[r]
        px, py = self.rest[r]
        c = min(max(t - t0, 0.0), dur)
        return px + vx * c, py + vy * c

    def start_move(self, r: int, end: tuple[float, float], t0: float, t1: float) -> None:
        """Robot r leaves its resting position at t0 and arrives at `end` at t1."""
        self.mv_to[r] = end
        row = self._t0_rows[r]
        row[0] = row[1] = t0
        row = self._dur_rows[r]
        row[0] = row[1] = t1 - t0
        if t1 > t0:
            px, py = self.rest[r]
            vx, vy = (end[0] - px) / (t1 - t0), (end[1] - py) / (t1 - t0)
            row = self._vel_rows[r]
            row[0], row[1] = vx, vy
            self.motion[r] = (t0, t1 - t0, vx, vy)
        else:
            vx = vy = 0.0
            row = self._vel_rows[r]
            row[0] = row[1] = 0.0
            self.motion[r] = (t0, t1 - t0, 0.0, 0.0)
            row = self._pos_rows[r]
            row[0], row[1] = end
            self.rest[r] = end
        if not self.is_moving[r]:
            self.n_moving += 1
            self.is_moving[r] = True
        if self.track:
            self.moving[r] = True
            self.speed[r] = math.hypot(vx, vy)
        self._at_t = math.nan
        self.version += 1

    def stop(self, r: int, where: tuple[float, float]) -> None:
        """Robot r rests at `where` from now on (Move ended, or crashed mid-move). Its t0 and dur
        stay: with vel = 0 they no longer move it."""
        row = self._pos_rows[r]
        row[0], row[1] = where
        self.rest[r] = where
        row = self._vel_rows[r]
        row[0] = row[1] = 0.0
        t0, dur, _, _ = self.motion[r]
        self.motion[r] = (t0, dur, 0.0, 0.0)
        if self.is_moving[r]:
            self.n_moving -= 1
            self.is_moving[r] = False
        if self.track:
            self.moving[r] = False
            self.speed[r] = 0.0
        self._at_t = math.nan
        self.version += 1


def _threat_times(dist: np.ndarray, speed: np.ndarray, t: float, radius: float, moving: bool = False) -> np.ndarray:
    """Per pair `dist` apart at time t, their speeds summing to at most `speed` until either starts a
    new Move: a time before which the pair surely stays farther apart than `radius` (t if within).
    `moving`: every speed is positive (the pairs of a moving robot), so `dist` is overwritten."""
    if moving:
        wait = np.subtract(dist, radius, out=dist)
        np.divide(wait, speed, out=wait)
    else:  # speed 0: neither moves until one starts a Move, which recomputes the pair
        wait = np.divide(dist - radius, speed, out=np.full(len(dist), np.inf), where=speed > 0.0)
    np.maximum(wait, 0.0, out=wait)
    wait += t - 1e-9 * (1.0 + abs(t))
    return wait


class _Separation:
    """Closest approach between robots over continuous time (motions are linear between events).

    Every interval between two events is checked as if each moving robot were compared with every
    other robot (the pair nearest over the interval is noted), but only pairs that can come within
    the current threshold (the closest approach so far, or collision distance) are computed: each
    pair carries a threat time, before which it surely stays farther apart (their distance shrinks at
    most at the sum of their speeds, which a Move's end only lowers), recomputed when either robot
    starts a Move; an interval ending before the earliest threat time of a moving robot is skipped.
    """

    MARGIN = 1e-9
    """Threat distances are widened by this (relative and in m), far above the rounding of d."""
    FEW = 8
    """Up to this many pairs due, an interval is checked in floats rather than arrays."""

    def __init__(self, world: _World, enabled: bool, collision_m: float) -> None:
        self.world = world
        self.enabled = enabled
        self.collision_m = collision_m
        self.min_m = math.inf
        self.at_t = 0.0
        self.pair: tuple[int, int] = (-1, -1)
        self.collisions: list[dict[str, Any]] = []
        self._t = 0.0
        n = len(world.pos)
        self.active = enabled and n > 1
        if self.active:
            world.track = True
            self._static_check(world.pos, 0.0)
            self._safe = np.full((n, n), np.inf)  # threat time of each pair, symmetric, inf diagonal
            self._rowmin = np.full(n, np.inf)  # at most each row's minimum
            self._next = math.inf  # at most the earliest threat time of a pair with a moving robot

    def _radius(self) -> float:
        thr = max(self.min_m, self.collision_m)
        return thr * (1.0 + self.MARGIN) + self.MARGIN

    def _static_check(self, p: np.ndarray, t: float) -> None:
        d = np.sqrt(((p[:, None, :] - p[None, :, :]) ** 2).sum(axis=-1))
        np.fill_diagonal(d, np.inf)
        i, j = np.unravel_index(int(np.argmin(d)), d.shape)
        self._note(float(d[i, j]), t, int(i), int(j))

    def _note(self, d: float, t: float, i: int, j: int) -> None:
        if d < self.min_m:
            self.min_m, self.at_t, self.pair = d, t, (min(i, j), max(i, j))
        if d <= self.collision_m:
            last = self.collisions[-1] if self.collisions else None
            if not last or last["robots"] != [min(i, j), max(i, j)] or t - last["t"] > 1e-9:
                self.collisions.append({"t": t, "robots": [min(i, j), max(i, j)], "distance_m": d})

    def started(self, r: int, t: float) -> None:
        """Robot r started a Move at t (the world already holds it): its pairs' threat times."""
        if not self.active:
            return
        w = self.world
        p = w.at(t)
        rel = p - p[r]
        speed_r = w.speed[r]
        row = _threat_times(np.hypot(rel[:, 0], rel[:, 1]), w.speed + speed_r, t, self._radius(), speed_r > 0.0)
        row[r] = np.inf
        self._safe[r] = row
        self._safe[:, r] = row
        rowmin = self._rowmin
        np.minimum(rowmin, row, out=rowmin)
        first = float(_min(row))
        rowmin[r] = first
        self._next = min(self._next, first)

    def _check_few(self, ta: float, t: float, a: list[int], b: list[int], movers: np.ndarray) -> None:
        """`_check` for a few pairs, per pair in floats: the same IEEE operations as the arrays'."""
        w = self.world
        best: tuple[float, float, int, int] | None = None
        span = t - ta
        for i, j in zip(a, b, strict=True):
            pix, piy = w.one_at(i, ta)
            pjx, pjy = w.one_at(j, ta)
            _, _, vix, viy = w.motion[i]
            _, _, vjx, vjy = w.motion[j]
            rpx, rpy, rvx, rvy = pjx - pix, pjy - piy, vjx - vix, vjy - viy
            vv = rvx * rvx + rvy * rvy
            pv = rpx * rvx + rpy * rvy
            tau = min(max(-pv / vv if vv > 0 else 0.0, 0.0), span)
            cx, cy = rpx + rvx * tau, rpy + rvy * tau
            d = math.sqrt(cx * cx + cy * cy)
            if best is None or d < best[0]:
                best = (d, tau, i, j)
        assert best is not None
        d, tau, i, j = best
        self._note(d, ta + tau, i, j)
        radius = self._radius()
        safe = self._safe
        for i, j in zip(a, b, strict=True):
            pix, piy = w.one_at(i, t)
            pjx, pjy = w.one_at(j, t)
            rate = math.hypot(w.motion[i][2], w.motion[i][3]) + math.hypot(w.motion[j][2], w.motion[j][3])
            if rate > 0.0:
                due = max((math.hypot(pjx - pix, pjy - piy) - radius) / rate, 0.0) + (t - 1e-9 * (1.0 + abs(t)))
            else:
                due = math.inf
            safe[i, j] = due
            safe[j, i] = due
        touched = sorted(set(a) | set(b))
        self._rowmin[touched] = _min(safe.take(touched, axis=0), axis=1)
        self._next = float(_min(self._rowmin.take(movers)))

    def advance(self, t: float) -> None:
        """Check the interval since the last call, during which motions did not change."""
        if not self.active or t <= self._t:
            self._t = max(self._t, t)
            return
        if self._next <= t and self.world.n_moving:
            self._check(self._t, t)
        self._t = t

    def _check(self, ta: float, t: float) -> None:
        w = self.world
        movers = w.moving.nonzero()[0]  # np.flatnonzero, without its Python layers
        sub = self._safe.take(movers, axis=0)
        rows, b = (sub <= t).nonzero()  # row-major: the order of the check over all pairs
        if not len(rows):
            self._rowmin[movers] = _min(sub, axis=1)
            self._next = float(_min(self._rowmin.take(movers)))
            return
        if len(rows) <= self.FEW:
            self._check_few(ta, t, movers[rows].tolist(), b.tolist(), movers)
            return
        a = movers[rows]
        pa = w.at(ta)
        v = w.vel
        rel_p = pa[b] - pa[a]
        rel_v = v[b] - v[a]
        vv = (rel_v**2).sum(axis=-1)
        pv = (rel_p * rel_v).sum(axis=-1)
        tau = np.clip(np.where(vv > 0, -pv / np.where(vv > 0, vv, 1.0), 0.0), 0.0, t - ta)
        closest = rel_p + rel_v * tau[..., None]
        d = np.sqrt((closest**2).sum(axis=-1))
        i = int(np.argmin(d))
        self._note(float(d[i]), ta + float(tau[i]), int(a[i]), int(b[i]))
        # the pairs just computed: threat times from where they are at t, against the new threshold
        rel = w.at(t)
        rel = rel[b] - rel[a]
        new = _threat_times(np.hypot(rel[:, 0], rel[:, 1]), w.speed[a] + w.speed[b], t, self._radius())
        self._safe[a, b] = new
        self._safe[b, a] = new
        touched = np.unique(np.concatenate((a, b)))
        self._rowmin[touched] = _min(self._safe.take(touched, axis=0), axis=1)
        self._next = float(_min(self._rowmin.take(movers)))


def build_snapshot(
    positions: np.ndarray,
    observer: int,
    offset: np.ndarray,
    order: np.ndarray | None = None,
    sensing_range_m: float | None = None,
    obstacles: tuple[Obstacle, ...] = (),
    path: np.ndarray | None = None,
) -> tuple[Snapshot, np.ndarray]:
    """Observer's snapshot of global `positions` in its frame (global - offset), and which robot
    each snapshot point is. Points are in lexicographic (x, y) order, which depends on positions
    only; `order` may pass that sort precomputed. Only robots within `sensing_range_m` are seen."""
    if order is None:
        order = np.lexsort((positions[:, 1], positions[:, 0]))
    me = positions[observer]
    if sensing_range_m is not None:
        d2 = ((positions[order] - me) ** 2).sum(axis=1)
        order = order[d2 <= sensing_range_m**2]
    points = positions[order] - offset
    own = me - offset
    if obstacles:
        near = [o.nearest_point(me) for o in obstacles]
        if sensing_range_m is not None:
            near = [q for q in near if float(np.hypot(*(q - me))) <= sensing_range_m]
        obstacle_points = np.array(near, dtype=np.float64).reshape(-1, 2) - offset
    else:
        obstacle_points = _NONE
    frame_path = path - offset if path is not None and len(path) else _NONE
    return Snapshot(points, own, obstacle_points, frame_path), order


def _plain_config(cfg: EngineConfig) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key in ("algorithm", "n", "model", "k", "seed", "activations", "adversary", "layout", "spacing_m",
                "delta_m", "stop_probability", "frame_offset_m", "sensing_range_m"):
        out[key] = getattr(cfg, key)
    out["algorithm"] = cfg.algorithm if isinstance(cfg.algorithm, str) else cfg.algorithm.name
    p = cfg.params
    out["params"] = asdict(p) if is_dataclass(p) and not isinstance(p, type) else None
    out["crashes"] = [asdict(c) for c in cfg.crashes]
    out["corruptions"] = [asdict(c) for c in cfg.corruptions]
    out["path"] = [list(w) for w in cfg.path]
    out["obstacles"] = [{"type": type(o).__name__, **asdict(o)} for o in cfg.obstacles]
    out["replayed"] = cfg.schedule is not None
    return out


SummaryHook = Callable[[list[dict[str, Any]], EngineConfig], dict[str, Any]]


def run(cfg: EngineConfig, summary_hook: SummaryHook | None = None) -> RunResult:
    """Execute one run to `cfg.activations` Looks (or until no robot can act).

    `summary_hook(events, cfg)` adds the algorithm's own figures to the summary (under the
    algorithm's name) before the trace's summary line is written; it needs `keep_events`.
    """
    return _Run(cfg, summary_hook).execute()



def seeded_streams(seed: int) -> tuple[np.random.Generator, np.random.Generator, np.random.Generator,
                                        np.random.Generator]:
    """A run's four random streams, in this order: schedule, frames, layout, faults (one place for it:
    the schedule search draws the same start and frames)."""
    sched, frames, layout, faults = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(4))
    return sched, frames, layout, faults


def frame_offsets(rng_frames: np.random.Generator, n: int, spread_m: float) -> np.ndarray:
    """Each robot's frame origin, uniform within +-spread_m per axis (Definition: anonymous frames)."""
    return rng_frames.uniform(-spread_m, spread_m, size=(n, 2))


class _Run:
    def __init__(self, cfg: EngineConfig, summary_hook: SummaryHook | None = None) -> None:
        self.cfg = cfg
        self.summary_hook = summary_hook
        self.alg = algorithms.get(cfg.algorithm) if isinstance(cfg.algorithm, str) else cfg.algorithm
        self.params = cfg.params if cfg.params is not None else self.alg.Params()
        if not isinstance(self.params, self.alg.Params):
            raise ParameterError("params", f"must be {self.alg.Params.__name__} for {self.alg.name}")
        self.alg.check(self.params, cfg.n, len(cfg.crashes))
        rng_sched, rng_frames, rng_layout, self.rng_faults = seeded_streams(cfg.seed)
        n = cfg.n
        start = np.asarray(cfg.start, dtype=np.float64) if cfg.start is not None else make_layout(
            cfg.layout, n, cfg.spacing_m, rng_layout)
        scale = float(np.abs(start).max(initial=0.0)) + 2 * cfg.frame_offset_m
        ties = ambiguous_ties(start, scale)
        if ties:
            a, b = ties[0]
            raise ParameterError("start", f"robots {a} and {b} have y differing by EPS_M = {EPS_M} m within the "
                                 f"frame rounding ({tie_band_m(scale):.2g} m): whether they share a line would "
                                 "depend on the frame (docs/thesis-notes.md, ties at the EPS_M boundary)",
                                 start[[a, b]].tolist())
        self.world = _World(start)
        self.offsets = frame_offsets(rng_frames, n, cfg.frame_offset_m)
        self._offset_rows = list(self.offsets)  # one view per robot, made once
        self._offset_c = [complex(x, y) for x, y in self.offsets.tolist()] if n >= COMPLEX_FRAME_N else None
        """Frame offsets as complex numbers, from COMPLEX_FRAME_N robots on (see `_look`)."""
        self.scheduler: Scheduler
        if cfg.schedule is not None:
            self.scheduler = ReplayScheduler(cfg.schedule, cfg.model)
        else:
            adv = Adversary.parse(cfg.adversary, n)
            self.scheduler = make_scheduler(cfg.model, n, cfg.k, rng_sched, adv, cfg.stop_probability)
        self.sep = _Separation(self.world, cfg.separation, float(cfg.extra.get("collision_m", EPS_M)))
        self.sep_on = self.sep.active
        self.sink = TraceSink(cfg.trace, cfg.keep_events)
        self.tracing = self.sink.active
        self.phase = [WAIT] * n
        self.crashed = [False] * n
        self.activations = [0] * n
        self.memory: list[Any] = [None if self.alg.oblivious else self.alg.initial_memory(self.params)
                                  for _ in range(n)]
        self.snap: list[tuple[Snapshot, np.ndarray] | None] = [None] * n
        self.move_ends: list[tuple[float, int, int]] = []
        self.move_seq = [0] * n
        self.kt = RealizedK(n)
        self.total_looks = 0
        self.t = 0.0
        self.crash_at_t = sorted((c.at_time, c.robot) for c in cfg.crashes if c.at_time is not None)
        self.crash_at_a = {c.at_activation: [] for c in cfg.crashes if c.at_activation is not None}
        for c in cfg.crashes:
            if c.at_activation is not None:
                self.crash_at_a[c.at_activation].append(c.robot)
        self.crash_log: list[dict[str, Any]] = []
        self.corrupt_windows = [(f.start_t, f.gst_t, set(f.robots) or set(range(n)), f.case)
                                for f in cfg.corruptions]
        self.corrupt_starts = sorted((f.start_t, i) for i, f in enumerate(cfg.corruptions))
        self.counts = {"moves": 0, "early_stops": 0, "zero_moves": 0, "assumption1_violations": 0,
                       "corruptions": 0}
        self.path = np.asarray(cfg.path, dtype=np.float64).reshape(-1, 2)
        self.obstacles = cfg.obstacles
        self.sensing_range_m = cfg.sensing_range_m
        self.plain_snapshots = cfg.sensing_range_m is None and not cfg.obstacles and not len(self.path)
        """Every robot seen, no obstacle, no path: the Look builds its snapshot itself."""
        self.delta_m = cfg.delta_m
        self._sorted_version: tuple[int, float | None] = (-1, None)
        self._order = np.lexsort((start[:, 1], start[:, 0]))
        self._points = self.world.pos.take(self._order, axis=0)

    # -- time and faults -------------------------------------------------------------------------
    def _advance(self, t: float) -> None:
        """Apply every Move end, timed crash and corruption start due at or before t, in time order."""
        ends = self.move_ends
        if (not ends or ends[0][0] > t) and not self.crash_at_t and not self.corrupt_starts:
            if self.sep_on:
                self.sep.advance(t)
            self.t = max(self.t, t)
            return
        while True:
            nxt = math.inf
            kind = ""
            if self.move_ends and self.move_ends[0][0] <= t:
                nxt, kind = self.move_ends[0][0], "end"
            if self.crash_at_t and self.crash_at_t[0][0] <= t and self.crash_at_t[0][0] < nxt:
                nxt, kind = self.crash_at_t[0][0], "crash"
            if self.corrupt_starts and self.corrupt_starts[0][0] <= t and self.corrupt_starts[0][0] < nxt:
                nxt, kind = self.corrupt_starts[0][0], "corrupt"
            if not kind:
                break
            self.sep.advance(nxt)
            self.t = max(self.t, nxt)
            if kind == "end":
                self._end_due(heapq.heappop(self.move_ends))
            elif kind == "crash":
                t_c, r = self.crash_at_t.pop(0)
                self._crash(r, t_c)
            else:
                t_s, i = self.corrupt_starts.pop(0)
                _, _, robots, case = self.corrupt_windows[i]
                for r in sorted(robots):
                    if self.phase[r] == WAIT and not self.crashed[r]:
                        self._corrupt(r, t_s, case)
        self.sep.advance(t)
        self.t = max(self.t, t)

    def _crash(self, r: int, t: float) -> None:
        if self.crashed[r]:
            return
        w = self.world
        moving = w.is_moving[r]
        if moving:
            x, y = w.at(t)[r].tolist()
            w.stop(r, (x, y))
        self.crashed[r] = True
        self.phase[r] = WAIT
        self.scheduler.retire(r)
        entry = {"t": t, "robot": r, "position": list(w.rest[r]), "moving": moving,
                 "activations": self.activations[r]}
        self.crash_log.append(entry)
        if self.tracing:
            self.sink.emit({"t": t, "event": "crash", **{k: v for k, v in entry.items() if k != "t"}})

    def _corrupt(self, r: int, t: float, case: int) -> None:
        if self.alg.oblivious:
            return
        self.memory[r] = corrupt_memory(self.memory[r], case, self.rng_faults)
        self.counts["corruptions"] += 1
        if self.tracing:
            self.sink.emit({"t": t, "event": "corrupt", "robot": r, "case": case})

    def _end_due(self, end: tuple[float, int, int]) -> None:
        """A Move end popped from `move_ends`: time moves on to it; the Move ends unless superseded."""
        t, r, seq = end
        self.t = max(self.t, t)
        if seq != self.move_seq[r] or self.phase[r] != MOVING or self.crashed[r]:
            return
        w = self.world
        w.stop(r, w.mv_to[r])
        self.phase[r] = WAIT
        if self.tracing:
            self.sink.emit({"t": t, "event": "move_end", "robot": r, "position": list(w.rest[r])})
        for start, gst, robots, case in self.corrupt_windows:
            if start <= t < gst and r in robots:
                self._corrupt(r, t, case)

    # -- the cycle -------------------------------------------------------------------------------
    def _sorted(self, now: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Lexicographic (x, y) order of `now` and the points in it, updated from the previous order:
        between two Looks few robots pass one another, and a strictly increasing x makes the order
        the lexsort's. Kept until the next change of motion (or, while anyone moves, of time)."""
        w = self.world
        key = (w.version, t if w.n_moving else None)
        if key == self._sorted_version:
            return self._order, self._points
        order = self._order
        points = now.take(order, axis=0)  # what now[order] gives, without fancy indexing's overhead
        xs = points[:, 0]
        if len(xs) > 1 and np.count_nonzero(xs[1:] <= xs[:-1]):
            perm = np.argsort(xs, kind="stable")
            order, xs = order.take(perm), xs.take(perm)
            if np.count_nonzero(xs[1:] <= xs[:-1]):  # equal x: y decides, as in the lexsort
                order = np.lexsort((now[:, 1], now[:, 0]))
            points = now.take(order, axis=0)
        self._order, self._points = order, points
        self._sorted_version = key
        return order, points

    def _look(self, r: int, t: float) -> None:
        if self.phase[r] != WAIT:
            raise ParameterError("schedule", f"robot {r} Looks at t={t} before its previous Move ended")
        self.total_looks += 1
        self.activations[r] += 1
        self.kt.look(t, r)
        now = self.world.at(t)
        order, points = self._sorted(now, t)
        offset = self._offset_rows[r]
        if self.plain_snapshots:
            if self._offset_c is None:
                seen = points - offset
            else:  # the same subtractions, per (x, y) pair in one inner loop (no broadcast over pairs)
                seen = (points.view(np.complex128) - self._offset_c[r]).view(np.float64)
            snapshot = Snapshot(seen, now[r] - offset, _NONE, _NONE)
        else:
            snapshot, order = build_snapshot(now, r, offset, order, self.sensing_range_m, self.obstacles,
                                             self.path)
        self.snap[r] = (snapshot, order)
        self.phase[r] = LOOKED
        if self.tracing:
            self.sink.emit({"t": t, "event": "look", "robot": r, "activation": self.activations[r],
                            "positions": now.tolist(), "seen": len(order)})

    def _compute_and_move(self, r: int, t: float, t_end: float, fraction: float) -> None:
        if self.phase[r] != LOOKED:
            raise ParameterError("schedule", f"robot {r} Moves at t={t} without a Look before it")
        held = self.snap[r]
        assert held is not None
        snapshot, order = held
        self.snap[r] = None
        result = self.alg.step(snapshot, self.memory[r], self.params)
        self.memory[r] = result.memory
        w = self.world
        # back to the world as a displacement from where the robot is (it has not moved since its
        # Look): a coordinate the robot keeps (Algorithm 3's y) stays exactly what it was, instead of
        # picking up the rounding of (y - offset) + offset (docs/thesis-notes.md, ties at EPS_M).
        # Per coordinate in Python floats: the same IEEE operations as on the (2,) arrays.
        sx, sy = w.rest[r]
        d = np.asarray(result.destination, dtype=np.float64)
        own = snapshot.own
        if d.shape != (2,) or own.shape != (2,):
            dest = w.pos[r] + (d - own)
            raise ParameterError("destination", f"{self.alg.name} returned a malformed destination", dest)
        (ddx, ddy), (ox, oy) = d.tolist(), own.tolist()
        destx, desty = sx + (ddx - ox), sy + (ddy - oy)
        if not (math.isfinite(destx) and math.isfinite(desty)):
            raise ParameterError("destination", f"{self.alg.name} returned a non-finite destination",
                                 [destx, desty])
        dist = math.hypot(destx - sx, desty - sy)
        delta = self.delta_m
        if dist <= delta or fraction >= 1.0:
            end, s = (destx, desty), 1.0
        else:
            s = max(fraction, delta / dist)
            end = (sx + (destx - sx) * s, sy + (desty - sy) * s)
        if self.tracing:
            self.sink.emit({"t": t, "event": "compute", "robot": r, "activation": self.activations[r],
                            "destination": [destx, desty],
                            "report": self._map_report(result.report, snapshot, order, self.offsets[r])})
        counts = self.counts
        counts["moves"] += 1
        if dist == 0.0:
            counts["zero_moves"] += 1
        if s < 1.0:
            counts["early_stops"] += 1
            if s * dist + 1e-12 < min(delta, dist):
                counts["assumption1_violations"] += 1
        t1 = max(t_end, t)
        if self.sep_on:
            self.sep.advance(t)
            w.start_move(r, end, t, t1)
            self.sep.started(r, t)
        else:
            w.start_move(r, end, t, t1)
        self.phase[r] = MOVING
        seq = self.move_seq[r] = self.move_seq[r] + 1
        heapq.heappush(self.move_ends, (t1, r, seq))
        if self.tracing:
            self.sink.emit({"t": t, "event": "move_start", "robot": r, "from": [sx, sy],
                            "to": list(end), "t_end": t_end, "fraction": fraction})

    def _map_report(self, report: Report | None, snapshot: Snapshot, order: np.ndarray,
                    offset: np.ndarray) -> dict[str, Any] | None:
        if report is None:
            return None
        pts = snapshot.points

        def ids(points: np.ndarray | None) -> list[int | None] | None:
            if points is None:
                return None
            q = np.asarray(points, dtype=np.float64).reshape(-1, 2)
            if len(q) == 0 or len(pts) == 0:
                return [None] * len(q)
            d = np.abs(q[:, None, :] - pts[None, :, :]).max(axis=-1)
            best = d.argmin(axis=1)
            return [int(order[b]) if d[i, b] <= MATCH_TOL_M else None for i, b in enumerate(best)]

        out: dict[str, Any] = {}
        if report.rank_sequence is not None:
            out["rank_sequence"] = ids(report.rank_sequence)
        if report.leader is not None:
            leader = ids(report.leader)
            out["leader"] = leader[0] if leader else None
        if report.suspected is not None:
            out["suspected"] = ids(report.suspected)
        if report.target is not None:
            out["target"] = (np.asarray(report.target, dtype=np.float64) + offset).tolist()
        if report.values:
            out["values"] = dict(report.values)
        return out

    def execute(self) -> RunResult:
        # events and traces hold no reference cycles: the collector would only rescan the growing
        # list of kept events (most of the cost of keep_events), so it pauses during the run
        collecting = gc.isenabled()
        gc.disable()
        try:
            return self._execute()
        finally:
            if collecting:
                gc.enable()

    def _execute(self) -> RunResult:
        cfg = self.cfg
        wall0 = time.perf_counter()
        if self.tracing:
            self.sink.emit({"t": 0.0, "event": "header", "format": TRACE_FORMAT, "version": TRACE_VERSION,
                            "config": _plain_config(cfg), "start": self.world.pos.tolist(),
                            "frame_offsets": self.offsets.tolist()})
        for c in cfg.crashes:
            if c.initial:
                self._crash(c.robot, 0.0)
        try:
            # In FSYNC and SSYNC the budget ends at a round's end: the Looks of the round in which
            # it runs out still happen (a round is atomic), so end-of-run figures see whole rounds.
            rounds = cfg.model in ("fsync", "ssync")
            last_look_t: float | None = None
            next_event, crashed, crash_at_a = self.scheduler.next_event, self.crashed, self.crash_at_a
            budget = cfg.activations
            ends = self.move_ends
            # nothing but Move ends to apply: `_advance`'s first check inlined
            plain = not (self.sep_on or self.crash_at_t or self.corrupt_starts)
            while True:
                ev = next_event()
                if ev is None:
                    break
                t, kind, robot, t_end, fraction = ev
                look = kind == LOOK
                if look and self.total_looks >= budget and not (rounds and t == last_look_t):
                    break
                if plain:
                    while ends and ends[0][0] <= t:
                        self._end_due(heapq.heappop(ends))
                    self.t = max(self.t, t)
                else:
                    self._advance(t)
                if look:
                    last_look_t = t
                    if crash_at_a:
                        due = crash_at_a.pop(self.total_looks + 1, None)
                        if due:
                            for r in due:
                                self._crash(r, t)
                    if crashed[robot]:
                        continue
                    self._look(robot, t)
                else:
                    if crashed[robot]:
                        continue
                    self._compute_and_move(robot, t, t_end, fraction)
            self._drain()
            # let Moves in progress finish, so the final configuration is a resting one
            if self.move_ends:
                self._advance(max(e[0] for e in self.move_ends))
        finally:
            wall = time.perf_counter() - wall0
            summary = self._summary(wall)
            if self.summary_hook is not None and self.cfg.keep_events:
                summary[self.alg.name] = self.summary_hook(self.sink.events, self.cfg)
            if self.tracing:
                self.sink.emit({"t": self.t, "event": "summary", **summary})
            self.sink.close()
        return RunResult(cfg, summary, self.sink.events, self.world.pos.copy(), np.array(self.crashed, dtype=bool))

    def _drain(self) -> None:
        """After the last Look: let robots that have looked complete Compute and Move (no new Looks)."""
        budget = 100 * self.cfg.n + 100
        phase = self.phase
        # the robots still LOOKED: only a Move, and a crash its _advance applies, change the set
        looked = {r for r, p in enumerate(phase) if p == LOOKED}
        crashes = len(self.crash_log)
        while looked and budget > 0:
            budget -= 1
            ev = self.scheduler.next_event()
            if ev is None:
                break
            if ev.kind == LOOK or self.crashed[ev.robot] or phase[ev.robot] != LOOKED:
                continue
            self._advance(ev.t)
            self._compute_and_move(ev.robot, ev.t, ev.t_end, ev.fraction)
            looked.discard(ev.robot)
            if len(self.crash_log) != crashes:
                looked, crashes = {r for r in looked if phase[r] == LOOKED}, len(self.crash_log)

    def _summary(self, wall_s: float) -> dict[str, Any]:
        cfg = self.cfg
        live = ~np.asarray(self.crashed, dtype=bool)
        activations = np.asarray(self.activations, dtype=np.int64)
        rk = self.kt.value() if self.total_looks else 0
        return {
            "algorithm": self.alg.name,
            "model": cfg.model,
            "n": cfg.n,
            "k": cfg.k,
            "seed": cfg.seed,
            "adversary": cfg.adversary if cfg.schedule is None else "replay",
            "activations": self.total_looks,
            "activations_per_robot_min": int(activations[live].min()) if live.any() else 0,
            "activations_per_robot_max": int(activations.max()) if cfg.n else 0,
            "realized_k": rk,
            "k_respected": (rk <= cfg.k) if cfg.model != "fsync" else rk <= 1,
            "t_end": self.t,
            "min_separation_m": self.sep.min_m if self.sep.enabled else None,
            "min_separation_t": self.sep.at_t if self.sep.enabled else None,
            "min_separation_robots": list(self.sep.pair) if self.sep.enabled else None,
            "collisions": len(self.sep.collisions),
            "collision_events": self.sep.collisions[:20],
            "crashes": self.crash_log,
            **self.counts,
            "wall_s": wall_s,
            "us_per_activation": 1e6 * wall_s / self.total_looks if self.total_looks else None,
        }
