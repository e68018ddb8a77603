"""When each agent Looks: the simulator's activation schedules and the bookkeeping of each cycle.

A delivered snapshot is an activation (a Look). The setpoint that follows on the companion link is
its answer (it carries the snapshot's time_boot_ms); the move ends when the vehicle reaches that
setpoint (or times out). A snapshot still unanswered after `resend_s` of wall time is sent again,
unchanged (the same Look), so a lost datagram does not turn into an activation without a move, which
the algorithms cannot tell from a crash; after `answer_timeout_s` of wall time it is a straggler.
Both are wall time because an agent computes in wall time, whatever the sim clock does. Schedules:

- free: each vehicle on its own timer (rate_hz, jittered), whatever the others do. The timer restarts
  at each Look and a Look happens on the first frame at or after it, so every interval is at least
  the drawn period (what the k-bound rests on, docs/thesis-notes.md) and the mean rate is below
  rate_hz: `free_mean_interval_s` gives it (110 ms at 10 Hz, jitter 0.1, 50 Hz frames: 9.09 Hz);
- fsync / ssync: rounds; the round's robots Look at its start and the next round starts once all
  of them have ended their moves. Which robots form a round comes from flock_mav.schedule;
- async: one Look at a time, at rate_hz per vehicle on average: a seeded draw among the idle
  robots that flock_mav.schedule's LookLedger allows to Look next under the k-bound. A robot whose
  agent is gone (ineligible after the start) is retired from the ledger like a crashed one, so it
  cannot hold the others up.

The realized k is measured from the Looks that really happened (flock_mav.schedule.realized_k).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from flock_mav.schedule import RealizedK
from sim_vehicle.config import Schedule

IDLE = 0
AWAITING = 1
"""Activated; waiting for the setpoint that answers it."""
MOVING = 2
"""Answered with a position target; flying to it."""
ARRIVE_MIN_M = 0.01
"""With arrive_share, no Move needs to end closer than this to its target (position hold is not exact)."""
EARLIER_LOOKS_KEPT = 8
"""Earlier Looks per vehicle whose late answers are recognised as such."""


@dataclass(frozen=True)
class CycleEvent:
    """STRAGGLER (no answer in time; value = seconds waited) or MOVE_DONE (value 1 reached, 0 timeout)."""

    kind: str
    vehicle: int
    snapshot_id: int
    value: float


class CycleTracker:
    """Per vehicle: where it is in its Look-Compute-Move cycle, and the log of Looks."""

    def __init__(self, n: int, schedule: Schedule) -> None:
        self.s = schedule
        self.state = np.full(n, IDLE, dtype=np.int64)
        self.snapshot_id = np.zeros(n, dtype=np.int64)
        self.activated_us = np.zeros(n, dtype=np.int64)
        self.activated_wall_s = np.zeros(n)
        self.sent_wall_s = np.zeros(n)
        self.answered_us = np.zeros(n, dtype=np.int64)
        self.target_ne = np.zeros((n, 2))
        self.move_len_m = np.full(n, np.inf)
        self._earlier_ms: list[deque[int]] = [deque(maxlen=EARLIER_LOOKS_KEPT) for _ in range(n)]
        self.k_meter = RealizedK(n)
        self.looks = 0
        self.stragglers = 0
        self.resends = 0
        self.late_answers = 0
        """Setpoints that answer an earlier Look than the one awaited (obeyed, but not its answer)."""

    def activate(self, i: int, snapshot_id: int, now_us: int, wall_s: float) -> None:
        """Vehicle i received snapshot `snapshot_id` (its Look) at now_us."""
        if self.looks_of(i):
            self._earlier_ms[i].append(int(self.activated_us[i] // 1000))
        self.state[i] = AWAITING
        self.snapshot_id[i] = snapshot_id
        self.activated_us[i] = now_us
        self.activated_wall_s[i] = wall_s
        self.sent_wall_s[i] = wall_s
        self.looks += 1
        self.k_meter.look(now_us, i)

    def looks_of(self, i: int) -> bool:
        """Whether vehicle i has Looked before."""
        return bool(self.snapshot_id[i])

    def due_resends(self, wall_s: float) -> list[int]:
        """Vehicles whose snapshot is unanswered `resend_s` after it was last sent (marked as sent now;
        the caller counts in `resends` those it could send)."""
        if self.s.resend_s <= 0:
            return []
        due = np.flatnonzero((self.state == AWAITING) & (wall_s - self.sent_wall_s >= self.s.resend_s))
        self.sent_wall_s[due] = wall_s
        return due.tolist()

    def answer(self, i: int, target_world_ne: np.ndarray | None, now_us: int, look_ms: int | None = None,
               here_ne: np.ndarray | None = None) -> int:
        """A setpoint from vehicle i's agent: returns the snapshot id it answers (0 if none awaited).

        `look_ms` is the setpoint's time_boot_ms; one equal to an earlier Look's answers that one, late.
        `here_ne`: where the vehicle is now, which gives the Move's length.
        """
        if self.state[i] != AWAITING:
            return 0
        if look_ms is not None and look_ms in self._earlier_ms[i]:
            self.late_answers += 1
            return 0
        self.answered_us[i] = now_us
        if target_world_ne is None:
            self.state[i] = IDLE
        else:
            self.state[i] = MOVING
            self.target_ne[i] = target_world_ne
            self.move_len_m[i] = np.inf if here_ne is None else float(np.hypot(*(target_world_ne - here_ne)))
        return int(self.snapshot_id[i])

    def retire(self, i: int) -> None:
        """Vehicle i crashed: its cycle ends here."""
        self.state[i] = IDLE

    def awaiting(self) -> np.ndarray:
        """Vehicles waiting for an answer."""
        return np.flatnonzero(self.state == AWAITING)

    def expire(self, wall_s: float) -> list[CycleEvent]:
        """Stragglers: activations unanswered after answer_timeout_s of wall time."""
        waiting = self.state == AWAITING
        if not waiting.any():
            return []
        waited = wall_s - self.activated_wall_s
        out = []
        for i in np.flatnonzero(waiting & (waited >= self.s.answer_timeout_s)):
            self.state[i] = IDLE
            self.stragglers += 1
            out.append(CycleEvent("straggler", int(i), int(self.snapshot_id[i]), float(waited[i])))
        return out

    def moves_done(self, now_us: int, pos_ne: np.ndarray, vel_ne: np.ndarray) -> list[CycleEvent]:
        """Moves that ended this frame: the target reached (within radius, slow) or timed out."""
        moving = np.flatnonzero(self.state == MOVING)
        if not len(moving):
            return []
        d = np.hypot(*(pos_ne[moving] - self.target_ne[moving]).T)
        speed = np.hypot(*vel_ne[moving].T)
        radius = self.s.arrive_radius_m
        if self.s.arrive_share > 0:
            radius = np.maximum(np.minimum(radius, self.s.arrive_share * self.move_len_m[moving]), ARRIVE_MIN_M)
        reached = (d <= radius) & (speed <= self.s.arrive_speed_m_s)
        late = (now_us - self.answered_us[moving]) / 1e6 >= self.s.move_timeout_s
        out = []
        for k in np.flatnonzero(reached | late):
            i = int(moving[k])
            self.state[i] = IDLE
            out.append(CycleEvent("move_done", i, int(self.snapshot_id[i]), 1.0 if reached[k] else 0.0))
        return out

    def realized_k(self) -> int:
        """The realized k of the Looks so far."""
        return self.k_meter.value()


def free_mean_interval_s(period_s: float, jitter: float, frame_s: float) -> float:
    """The free schedule's mean Look interval for a vehicle of period `period_s`: the period times
    (1 + jitter v), v uniform in [-1, 1], rounded up to a whole number of frames."""
    lo, hi = period_s * (1.0 - jitter), period_s * (1.0 + jitter)
    if hi - lo <= 0.0:
        return math.ceil(lo / frame_s - 1e-9) * frame_s
    total = 0.0
    k = max(1, math.ceil(lo / frame_s - 1e-9))
    while (k - 1) * frame_s < hi:
        share = (min(hi, k * frame_s) - max(lo, (k - 1) * frame_s)) / (hi - lo)
        total += max(0.0, share) * k * frame_s
        k += 1
    return total


class FreeSchedule:
    """Each vehicle looks on its own jittered timer."""

    def __init__(self, n: int, s: Schedule, rng: np.random.Generator) -> None:
        rates = s.rate_hz * (1.0 + s.rate_spread * rng.uniform(-1.0, 1.0, size=n))
        self.period_us = 1e6 / rates
        self._jitter = s.jitter
        self._rng = rng
        self.next_us = (rng.uniform(0.0, 1.0, size=n) * self.period_us).astype(np.int64)
        self.started = False

    def due(self, now_us: int, eligible: Callable[[int], bool], tracker: CycleTracker) -> list[int]:
        """Vehicles to activate now: timer due and eligible (an ineligible one retries a period later).

        No vehicle Looks before every live one is eligible: the timers then start together, each within
        one period, so even the first Look intervals keep the k-bound (docs/thesis-notes.md, free-running)."""
        if not self.started:
            live = np.flatnonzero(self.next_us != np.iinfo(np.int64).max)
            if not len(live) or not all(eligible(int(i)) for i in live):
                return []
            self.started = True
            self.next_us[live] = now_us + (self._rng.uniform(0.0, 1.0, size=len(live))
                                           * self.period_us[live]).astype(np.int64)
        out = []
        for i in np.flatnonzero(self.next_us <= now_us):
            if eligible(int(i)):
                out.append(int(i))
            else:
                self.next_us[i] = now_us + int(self.period_us[i])
        return out

    def activated(self, i: int, now_us: int) -> None:
        """Restart vehicle i's timer."""
        factor = 1.0 + self._jitter * float(self._rng.uniform(-1.0, 1.0))
        self.next_us[i] = now_us + int(self.period_us[i] * factor)

    def retire(self, i: int) -> None:
        self.next_us[i] = np.iinfo(np.int64).max


class LookOrder:
    """Groups of robots that Look together, in the order a flock_mav.schedule scheduler emits them."""

    def __init__(self, scheduler: Any) -> None:
        from flock_mav.schedule import LOOK

        self._s = scheduler
        self._look = LOOK
        self._held: Any = None

    def next_group(self) -> list[int]:
        """The robots of the next Look instant (empty once no robot can act)."""
        group: list[int] = []
        t = None
        while True:
            e = self._held if self._held is not None else self._s.next_event()
            self._held = None
            if e is None:
                return group
            if e.kind != self._look:
                continue
            if t is None:
                t = e.t
            elif e.t != t:
                self._held = e
                return group
            group.append(int(e.robot))

    def retire(self, robot: int) -> None:
        self._s.retire(robot)


class RoundSchedule:
    """fsync and ssync: rounds drawn by flock_mav.schedule, started once every agent is ready.

    A round starts when every robot of the previous round has ended its cycle (and not sooner
    than 1 / rate_hz after it started); robots whose agent is not there are skipped.
    """

    def __init__(self, n: int, s: Schedule, rng: np.random.Generator, make: Callable[..., Any] | None = None) -> None:
        from flock_mav.schedule import make_scheduler

        self.model = s.model
        k = 1 if s.model == "fsync" else s.k
        self._order = LookOrder((make or make_scheduler)(s.model, n, k, rng))
        self._live = np.ones(n, dtype=bool)
        self._period_us = int(1e6 / s.rate_hz)
        self._next_us = 0
        self._group: list[int] = []
        self._last: list[int] = []
        self.started = False
        self.skipped = 0

    def due(self, now_us: int, eligible: Callable[[int], bool], tracker: CycleTracker) -> list[int]:
        """The robots to activate now: the next group once its turn has come."""
        if not self.started:
            live = np.flatnonzero(self._live)
            if not len(live) or not all(eligible(int(i)) for i in live):
                return []
            self.started = True
        if now_us < self._next_us or any(tracker.state[i] != IDLE for i in self._last):
            return []
        if not self._group:
            self._group = [r for r in self._order.next_group() if self._live[r]]
            if not self._group:
                return []
        if any(tracker.state[i] != IDLE for i in self._group):
            return []
        group, self._group = self._group, []
        ready = [i for i in group if eligible(i)]
        self.skipped += len(group) - len(ready)
        self._last = ready
        self._next_us = now_us + self._period_us
        return ready

    def activated(self, i: int, now_us: int) -> None:
        pass

    def retire(self, i: int) -> None:
        self._live[i] = False
        self._order.retire(i)
        self._group = [r for r in self._group if r != i]
        self._last = [r for r in self._last if r != i]


class AsyncSchedule:
    """async: Looks one at a time among idle robots the k-bound allows (flock_mav.schedule.LookLedger)."""

    def __init__(self, n: int, s: Schedule, rng: np.random.Generator) -> None:
        from flock_mav.schedule import LookLedger

        self._ledger = LookLedger(n, s.k)
        self._rng = rng
        self._live = np.ones(n, dtype=bool)
        self._in_ledger = np.ones(n, dtype=bool)
        self._rate_hz = s.rate_hz
        self._jitter = s.jitter
        self._next_us = 0
        self.started = False
        self.retired_absent = 0

    def due(self, now_us: int, eligible: Callable[[int], bool], tracker: CycleTracker) -> list[int]:
        """At most one robot, when its turn has come."""
        live = np.flatnonzero(self._live)
        if not len(live):
            return []
        if not self.started:
            if not all(eligible(int(i)) for i in live):
                return []
            self.started = True
        if now_us < self._next_us:
            return []
        candidates = []
        for i in live.tolist():
            if not eligible(i):
                if self._in_ledger[i]:
                    self._ledger.retire(i)  # its agent is gone: it must not hold the others up
                    self._in_ledger[i] = False
                    self.retired_absent += 1
                continue
            if tracker.state[i] == IDLE and self._ledger.may_look(i):
                candidates.append(i)
        if not candidates:
            return []
        i = candidates[int(self._rng.integers(len(candidates)))]
        self._ledger.record([i], now_us / 1e6)
        factor = 1.0 + self._jitter * float(self._rng.uniform(-1.0, 1.0))
        self._next_us = now_us + int(1e6 / self._rate_hz / len(live) * factor)
        return [i]

    def activated(self, i: int, now_us: int) -> None:
        pass

    def retire(self, i: int) -> None:
        self._live[i] = False
        if self._in_ledger[i]:
            self._ledger.retire(i)
            self._in_ledger[i] = False


def make_schedule(n: int, s: Schedule, rng: np.random.Generator) -> FreeSchedule | RoundSchedule | AsyncSchedule:
    """The schedule object for `s.model`."""
    if s.model == "free":
        return FreeSchedule(n, s, rng)
    if s.model == "async":
        return AsyncSchedule(n, s, rng)
    return RoundSchedule(n, s, rng)
