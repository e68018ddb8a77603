"""The searched schedules as a state machine: FSYNC, SSYNC and ASYNC (CORDA) k-bounded schedules.

Sans-IO: robots are the algorithm's pure `step`, seen in the engine's own frames (the seed's frame
offsets, snapshots built by the engine's `build_snapshot`, destinations converted back the engine's
way), so a schedule found here replays in the engine to the same positions. A state is everything
a run's future depends on; a choice is one scheduling decision:

- FSYNC: a round of every live robot (one schedule, unless early stops are searched);
- SSYNC: a round of a non-empty subset of live robots that Definition 8 allows, each Move complete
  or stopped at delta (Assumption 1's shortest allowed move), when stops are searched;
- ASYNC: one event at a time: a Look (if the k-bound allows it), or the end of a robot's Compute and
  the start of its Move, lasting 0 or more ticks (a Look during it sees the robot mid-move) and
  reaching its destination or stopping at delta. A Compute lasts as long as the search likes.
- In every model, a crash of a live robot (at most `crashes` of them): in ASYNC it may be mid-move.

Times: SSYNC/FSYNC round r at t = r, Moves during [r, r + MOVE_SPAN], crashes at r + CRASH_AT;
ASYNC choice number c at t = c (a Move of m ticks from t ends at t + m).
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from flock_mav import algorithms
from flock_mav.algorithms.base import Snapshot
from flock_mav.errors import ParameterError
from flock_mav.lcm.config import CrashFault
from flock_mav.lcm.engine import MATCH_TOL_M, build_snapshot
from flock_mav.schedule import MODELS
from flock_mav.schedule.events import LOOK, MOVE, ScheduleEvent
from flock_mav.schedule.rounds import MOVE_SPAN
from flock_mav.search.figures import Tracker

WAIT, LOOKED, MOVING = 0, 1, 2
CRASH_AT = 0.75
"""SSYNC/FSYNC: a crash chosen before round r happens at r - 1 + CRASH_AT, after round r-1's Moves."""
FULL, DELTA = 1.0, 0.0
"""A Move's `fraction`: reach the destination, or stop after delta (the engine makes 0 into delta)."""


@dataclass(frozen=True)
class Spec:
    """What is searched: algorithm and params, robots, model, k, the engine's start and frames."""

    algorithm: str
    params: Any
    model: str
    k: int
    start: np.ndarray
    offsets: np.ndarray
    stops: bool = False
    durations: tuple[int, ...] = (0, 2)
    crashes: int = 0
    crash_robots: tuple[int, ...] = ()
    delta_m: float = 1e-3

    def __post_init__(self) -> None:
        if self.model not in MODELS:
            raise ParameterError("model", f"must be one of {', '.join(MODELS)}", self.model)
        if self.k < 1:
            raise ParameterError("k", "must be >= 1", self.k)
        if not self.durations or min(self.durations) < 0:
            raise ParameterError("durations", "need at least one Move length, each >= 0 ticks", self.durations)
        if any(not 0 <= r < len(self.start) for r in self.crash_robots):
            raise ParameterError("crash_robots", f"robots are 0..{len(self.start) - 1}", self.crash_robots)

    @property
    def n(self) -> int:
        """Robots."""
        return len(self.start)

    @property
    def alg(self) -> Any:
        """The algorithm object."""
        return algorithms.get(self.algorithm)


def told_params(algorithm: str, k: int, model: str, overrides: dict[str, Any] | None = None) -> Any:
    """The params the robots get, as `flock-mav lcm` gives them: the scheduler's k and model told."""
    alg = algorithms.get(algorithm)
    fields = {f.name for f in dataclasses.fields(alg.Params)}
    kw = {key: v for key, v in (("k", k), ("model", model)) if key in fields}
    kw.update(overrides or {})
    return alg.Params(**kw)


@dataclass
class State:
    """One point of a searched run (copied, never shared, when a choice is applied)."""

    t: float
    pos: np.ndarray  # resting positions (a moving robot's Move start)
    end: np.ndarray  # Move ends
    vel: np.ndarray
    t0: np.ndarray
    dur: np.ndarray
    phase: np.ndarray
    crashed: np.ndarray
    mems: list[Any]
    held: list[Any]  # per robot: (snapshot, order, Look number) between its Look and its Move
    counts: np.ndarray  # counts[i, j]: j's Looks since i's last Look (Definition 8)
    looks: int
    crashes_left: int
    tracker: Tracker
    events: tuple[ScheduleEvent, ...] = ()
    crash_faults: tuple[CrashFault, ...] = ()
    choices: tuple[Any, ...] = ()

    def copy(self) -> State:
        """A copy that a choice may change."""
        return State(self.t, self.pos.copy(), self.end.copy(), self.vel.copy(), self.t0.copy(), self.dur.copy(),
                     self.phase.copy(), self.crashed.copy(), list(self.mems), list(self.held), self.counts.copy(),
                     self.looks, self.crashes_left, self.tracker.copy(), self.events, self.crash_faults,
                     self.choices)

    def at(self, t: float) -> np.ndarray:
        """True positions at time t (the engine's interpolation)."""
        if not (self.phase == MOVING).any():
            return self.pos
        return self.pos + self.vel * np.clip(t - self.t0, 0.0, self.dur)[:, None]

    def key(self) -> bytes:
        """A hash of everything the run's future depends on (times relative to now)."""
        h = hashlib.blake2b(digest_size=16)
        moving = self.phase == MOVING
        for a in (self.pos, self.end, self.vel, np.where(moving, self.t - self.t0, 0.0),
                  np.where(moving, self.dur, 0.0), self.phase, self.crashed, self.counts):
            h.update(np.ascontiguousarray(a).tobytes())
        h.update(b"%d" % self.crashes_left)
        for m in self.mems:
            _digest(m, h)
        for x in self.held:
            _digest(None if x is None else x[:2], h)
        h.update(self.tracker.key())
        return h.digest()


def _digest(value: Any, h: Any) -> None:
    if value is None:
        h.update(b"N")
    elif dataclasses.is_dataclass(value) and not isinstance(value, type):
        for f in dataclasses.fields(value):
            _digest(getattr(value, f.name), h)
    elif isinstance(value, (tuple, list)):
        h.update(b"T%d" % len(value))
        for x in value:
            _digest(x, h)
    elif isinstance(value, np.ndarray):
        h.update(repr(value.shape).encode())
        h.update(np.ascontiguousarray(value).tobytes())
    else:
        h.update(repr(value).encode())


def initial_state(spec: Spec, tracker: Tracker) -> State:
    """The run before its first choice."""
    n = spec.n
    alg = spec.alg
    alg.check(spec.params, n, spec.crashes)
    start = np.asarray(spec.start, dtype=np.float64).copy()
    tracker.start(start)
    mems = [None if alg.oblivious else alg.initial_memory(spec.params) for _ in range(n)]
    return State(0.0, start, start.copy(), np.zeros((n, 2)), np.zeros(n), np.zeros(n), np.zeros(n, dtype=np.int8),
                 np.zeros(n, dtype=bool), mems,
                 [None] * n, np.zeros((n, n), dtype=np.int64), 0, spec.crashes, tracker)


def may_look(s: State, j: int, k: int) -> bool:
    """Definition 8: one more Look of j keeps every live robot's current interval at <= k Looks of j."""
    live = ~s.crashed
    live[j] = False
    return bool((s.counts[live, j] < k).all())


def allowed_subsets(counts: np.ndarray, k: int, live: list[int] | None = None) -> list[tuple[int, ...]]:
    """Non-empty subsets S of the live robots whose Looks together keep Definition 8."""
    n = len(counts)
    live = list(range(n)) if live is None else live
    out = []
    for size in range(1, len(live) + 1):
        for sub in itertools.combinations(live, size):
            if all(counts[i, j] < k for i in live for j in sub if j != i):
                out.append(sub)
    return out


def choices(spec: Spec, s: State) -> list[tuple[Any, ...]]:
    """The decisions the scheduler may take in state s."""
    live = [i for i in range(spec.n) if not s.crashed[i]]
    out: list[tuple[Any, ...]] = []
    stop_opts = (FULL, DELTA) if spec.stops else (FULL,)
    if spec.model == "async":
        for i in live:
            if s.phase[i] == WAIT and may_look(s, i, spec.k):
                out.append(("look", i))
            elif s.phase[i] == LOOKED:
                out += [("move", i, f, d) for f in stop_opts for d in spec.durations]
        if not out and (s.phase == MOVING).any():
            out.append(("wait",))
    else:
        subsets = [tuple(live)] if spec.model == "fsync" else allowed_subsets(s.counts, spec.k, live)
        for sub in subsets:
            out += [("round", sub, f) for f in itertools.product(stop_opts, repeat=len(sub))]
    if s.crashes_left > 0:
        out += [("crash", c) for c in live if not spec.crash_robots or c in spec.crash_robots]
    return out


def apply(spec: Spec, s: State, choice: tuple[Any, ...]) -> State:
    """The state after `choice` (s is left unchanged)."""
    s = s.copy()
    s.choices = (*s.choices, choice)
    kind = choice[0]
    if spec.model == "async":
        t = s.t + 1.0
        _advance(s, t)
        if kind == "look":
            _look(spec, s, choice[1], t)
            _count_looks(s, [choice[1]])
        elif kind == "move":
            _, i, fraction, ticks = choice
            _move(spec, s, i, t, t + ticks, fraction)
        elif kind == "crash":
            _crash(s, choice[1], t)
        s.t = t
        return s
    r = float(sum(1 for c in s.choices[:-1] if c[0] == "round"))
    if kind == "crash":
        t = r - 1.0 + CRASH_AT
        _advance(s, t)
        _crash(s, choice[1], t)
        s.t = t
        return s
    _, sub, fractions = choice
    _advance(s, r)
    for i in sub:
        _look(spec, s, i, r)
    _count_looks(s, list(sub))
    for i, f in zip(sub, fractions, strict=True):
        _move(spec, s, i, r, r + MOVE_SPAN, f)
    s.t = r
    return s


def finished(spec: Spec, s: State) -> State:
    """s with every Move in progress run to its end and no new decision (how the engine ends a replay)."""
    moving = s.phase == MOVING
    if not moving.any():
        return s
    s = s.copy()
    _advance(s, float((s.t0 + s.dur)[moving].max()))
    return s


def _advance(s: State, t: float) -> None:
    """Move ends due at or before t, in time order (then robot), each interval's closest approach."""
    while True:
        moving = np.flatnonzero(s.phase == MOVING)
        if not len(moving):
            break
        ends = s.t0[moving] + s.dur[moving]
        order = np.lexsort((moving, ends))
        nxt = float(ends[order[0]])
        if nxt > t:
            break
        s.tracker.separation(s, nxt)
        r = int(moving[order[0]])
        s.pos[r] = s.end[r]
        s.vel[r] = 0.0
        s.dur[r] = 0.0
        s.phase[r] = WAIT
    s.tracker.separation(s, t)


def _look(spec: Spec, s: State, i: int, t: float) -> None:
    now = s.at(t)
    snapshot, order = build_snapshot(now, i, spec.offsets[i], None)
    s.looks += 1
    s.held[i] = (snapshot, order, s.tracker.look(i, now, s.crashed))
    s.phase[i] = LOOKED
    s.events = (*s.events, ScheduleEvent(t, LOOK, i))


def _count_looks(s: State, robots: list[int]) -> None:
    """Robots that Looked together at one instant: each closes its interval, which counts the others."""
    s.counts[:, robots] += 1
    s.counts[robots, :] = 0


def _move(spec: Spec, s: State, i: int, t: float, t_end: float, fraction: float) -> None:
    snapshot, order, look_no = s.held[i]
    s.held[i] = None
    out = spec.alg.step(snapshot, s.mems[i], spec.params)
    s.mems[i] = out.memory
    rep = out.report
    if rep is not None and rep.suspected is not None:
        s.tracker.report(i, look_no, _ids(np.asarray(rep.suspected, dtype=np.float64), snapshot, order))
    dest = s.pos[i] + (np.asarray(out.destination, dtype=np.float64) - snapshot.own)
    start = s.pos[i].copy()
    dist = math.hypot(float(dest[0] - start[0]), float(dest[1] - start[1]))
    if dist <= spec.delta_m or fraction >= 1.0:
        end = dest
    else:
        end = start + (dest - start) * max(fraction, spec.delta_m / dist)
    s.end[i] = end
    s.t0[i] = t
    s.dur[i] = t_end - t
    s.vel[i] = (end - s.pos[i]) / (t_end - t) if t_end > t else 0.0
    if t_end <= t:
        s.pos[i] = end
    s.phase[i] = MOVING
    s.events = (*s.events, ScheduleEvent(t, MOVE, i, t_end, fraction))


def _crash(s: State, c: int, t: float) -> None:
    if s.phase[c] == MOVING:
        s.pos[c] = s.at(t)[c].copy()
        s.vel[c] = 0.0
        s.dur[c] = 0.0
    s.phase[c] = WAIT
    s.held[c] = None
    s.crashed[c] = True
    s.crashes_left -= 1
    s.tracker.crash(c, s.looks)
    s.crash_faults = (*s.crash_faults, CrashFault(c, at_time=t))


def _ids(points: np.ndarray, snapshot: Snapshot, order: np.ndarray) -> list[int | None]:
    """Robot ids of reported points (the engine's matching: a seen point within MATCH_TOL_M)."""
    q = points.reshape(-1, 2)
    pts = snapshot.points
    if len(q) == 0 or len(pts) == 0:
        return [None] * len(q)
    d = np.abs(q[:, None, :] - pts[None, :, :]).max(axis=-1)
    best = d.argmin(axis=1)
    return [int(order[b]) if d[i, b] <= MATCH_TOL_M else None for i, b in enumerate(best)]
