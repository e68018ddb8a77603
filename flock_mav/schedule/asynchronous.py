"""ASYNC (CORDA) schedule: Look, Compute and Move are separate events at arbitrary times.

Each group of robots (a robot alone, or the adversary's pair) runs its own cycle: Look at t, Move
from t + compute to t + compute + move, wait, Look again; a Look that would break the k-bound waits
until the robot that blocks it has looked. Durations are seeded exponential draws whose means the
adversary bends (one robot as slow as k allows, bursts, long Compute phases).
"""

from __future__ import annotations

import heapq
import math

import numpy as np

from flock_mav.schedule.adversary import Adversary
from flock_mav.schedule.events import LOOK, MOVE, ScheduleEvent
from flock_mav.schedule.kbound import LookLedger

_NAN = float("nan")
_NEG_INF = float("-inf")
_POS_INF = float("inf")
_new = tuple.__new__  # what ScheduleEvent._make calls, without its Python frame

MIN_DRAW = 1e-6
"""Durations are at least this (before the wait factor): no robot does two things at one instant."""
SLOW_FACTOR = 1e3
"""A `slow` robot's waits are this many times longer: it Looks only when the k-bound forces it."""


class AsyncScheduler:
    """k-bounded CORDA schedule with seeded durations; `speed_spread` >= 1 varies robot speeds."""

    model = "async"

    def __init__(
        self,
        n: int,
        k: int,
        rng: np.random.Generator,
        adversary: Adversary | None = None,
        mean_wait: float = 1.0,
        mean_compute: float = 0.2,
        mean_move: float = 0.5,
        stop_probability: float = 0.3,
        speed_spread: float = 4.0,
    ) -> None:
        self._rng = rng
        self._exp: list[float] = []
        self._exp_i = 0
        self._adv = adversary or Adversary()
        self._kind = self._adv.kind
        self._ledger = LookLedger(n, k)
        self._k = k
        self._means = (mean_wait, mean_compute, mean_move)
        self._compute_mean = mean_compute * (20.0 if self._kind == "long-compute" else 1.0)
        self._stop_p = stop_probability
        self._speed = np.exp(rng.uniform(0.0, np.log(max(speed_spread, 1.0)), size=n)).tolist()
        self._groups: list[list[int]] = self._make_groups(n)
        self._group_of = {r: g for g, members in enumerate(self._groups) for r in members}
        self._heap: list[tuple[float, int, int, str, int]] = []  # (t, seq, group, kind, token)
        self._token = [0] * len(self._groups)
        self._ready_at = [0.0] * len(self._groups)  # when each group's current Move ends
        self._blocked: set[int] = set()
        self._blocked_heap: list[tuple[float, int]] = []
        self._seq = 0
        self._out: list[ScheduleEvent] = []
        self._burst = (0, 0)
        self._factor = [self._wait_factor(g) for g in range(len(self._groups))]
        """Each group's wait factor, except under `burst`, where it changes with the burster."""
        self._state = (self._heap, self._ledger, self._groups, self._token, self._ledger.thr, self._ledger._order,
                       self._factor, self._kind == "burst")
        """What next_event reads, in one attribute: these objects are only ever changed in place."""
        for g in range(len(self._groups)):
            self._push(float(rng.exponential(mean_wait)) * self._wait_factor(g), g, LOOK)

    def _make_groups(self, n: int) -> list[list[int]]:
        if self._adv.kind == "pair":
            a, b = self._adv.robots
            return [[a, b]] + [[r] for r in range(n) if r not in (a, b)]
        return [[r] for r in range(n)]

    def _push(self, t: float, g: int, kind: str) -> None:
        self._seq += 1
        self._token[g] += 1
        heapq.heappush(self._heap, (t, self._seq, g, kind, self._token[g]))

    def _wait_factor(self, g: int) -> float:
        lead = self._groups[g][0] if self._groups[g] else -1
        kind = self._adv.kind
        if kind == "slow" and lead == self._adv.robots[0]:
            return SLOW_FACTOR
        if kind == "burst":
            return 0.01 if lead == self._burst[0] else 100.0
        return 1.0 / self._speed[lead]

    def _refill(self) -> int:
        """A fresh batch of unit exponential draws (the durations' source); the index to read next."""
        self._exp = self._rng.exponential(1.0, size=4096).tolist()
        return 0

    def retire(self, robot: int) -> None:
        self._ledger.retire(robot)
        g = self._group_of.get(robot)
        if g is not None:
            self._groups[g] = [r for r in self._groups[g] if r != robot]
            self._factor[g] = self._wait_factor(g)
        self._out = [e for e in self._out if e.robot != robot]
        if self._adv.kind == "burst" and self._burst[0] == robot:
            self._next_burster()
        self._unblock(self._heap[0][0] if self._heap else 0.0, everyone=True)

    def _next_burster(self) -> None:
        live = sorted(r for members in self._groups for r in members)
        if live:
            cur = self._burst[0]
            nxt = [r for r in live if r > cur] or live
            self._burst = (nxt[0], 0)

    def _block(self, g: int) -> None:
        self._blocked.add(g)
        key = max(self._ledger.threshold(r) for r in self._groups[g])
        heapq.heappush(self._blocked_heap, (key, g))

    def _unblock(self, t: float, everyone: bool = False) -> None:
        """Release blocked groups whose Look the k-bound now allows (only possible once the
        robot that looked longest ago has looked, which raises the ledger's oldest time)."""
        ledger, blocked, waiting, tokens = self._ledger, self._blocked, self._blocked_heap, self._token
        limit = float("inf") if everyone else ledger.oldest()
        # strictly after t: a Look at the same instant would share i's interval end
        soon = math.nextafter(t, math.inf)
        deferred = []
        while waiting and waiting[0][0] <= limit:
            key, g = heapq.heappop(waiting)
            if g not in blocked:
                continue
            members = self._groups[g]
            if not members:
                blocked.discard(g)
            elif (ledger.may_look(members[0]) if len(members) == 1 else all(ledger.may_look(r) for r in members)):
                blocked.discard(g)
                self._seq += 1  # `_push`, inlined
                tokens[g] += 1
                heapq.heappush(self._heap, (soon, self._seq, g, LOOK, tokens[g]))
            else:
                deferred.append((key, g))
        for item in deferred:
            heapq.heappush(self._blocked_heap, item)

    def next_event(self) -> ScheduleEvent | None:
        """The next Look or Move start. Runs twice per activation, so `_push`, the duration draws (unit
        exponentials times a mean, at least MIN_DRAW, times the group's wait factor), the early-stop
        draw and LookLedger.may_look are written out here."""
        if self._out:
            return self._out.pop(0)
        heap, ledger, groups, tokens, thr, order, factors, burst = self._state
        pop, push = heapq.heappop, heapq.heappush
        while True:
            if not heap:
                return None
            t, _, g, kind, token = pop(heap)
            members = groups[g]
            if token != tokens[g] or not members:
                continue
            single = len(members) == 1  # then the one event is returned at once, never held in _out
            if kind == LOOK:
                if single:
                    r = members[0]
                    first, oldest = next(iter(order.items()))  # r is live, so the ledger is not empty
                    key = thr[r]
                    if key != _NEG_INF:  # else fewer than k Looks: always allowed
                        other = oldest
                        if first == r:
                            other = _POS_INF
                            for i, last in order.items():
                                if i != r:
                                    other = last
                                    break
                        if key > other:
                            self._blocked.add(g)
                            push(self._blocked_heap, (key, g))
                            continue
                    ledger.record_one(r, t)
                    ev = _new(ScheduleEvent, (t, LOOK, r, _NAN, 1.0))
                    # only the robot that looked longest ago can raise the ledger's oldest time
                    raised = first == r and next(iter(order.values())) != oldest
                else:
                    if not all(ledger.may_look(r) for r in members):
                        self._block(g)
                        continue
                    oldest = next(iter(order.values()), _POS_INF)
                    ledger.record(members, t)
                    self._out = [_new(ScheduleEvent, (t, LOOK, r, _NAN, 1.0)) for r in members]
                    raised = next(iter(order.values()), _POS_INF) != oldest
                i = self._exp_i
                if i >= len(self._exp):
                    i = self._refill()
                self._exp_i = i + 1
                x = self._exp[i] * self._compute_mean
                x = (x if x > MIN_DRAW else MIN_DRAW) * (self._wait_factor(g) if burst else factors[g])
                self._seq += 1
                tokens[g] += 1
                push(heap, (t + x, self._seq, g, MOVE, tokens[g]))
                if burst and members[0] == self._burst[0]:
                    robot, done = self._burst
                    self._burst = (robot, done + 1)
                    if done + 1 >= self._k:
                        self._next_burster()
                        self._reschedule_waits(t)
                if raised:
                    self._unblock(t)
            else:
                i = self._exp_i
                if i >= len(self._exp):
                    i = self._refill()
                x = self._exp[i] * self._means[2]
                t_end = t + (x if x > MIN_DRAW else MIN_DRAW) * (self._wait_factor(g) if burst else factors[g])
                self._ready_at[g] = t_end
                stop_p = self._stop_p
                fraction = float(self._rng.random()) if stop_p > 0 and self._rng.random() < stop_p else 1.0
                if single:
                    ev = _new(ScheduleEvent, (t, MOVE, members[0], t_end, fraction))
                else:
                    self._out = [_new(ScheduleEvent, (t, MOVE, r, t_end, fraction)) for r in members]
                i += 1
                if i >= len(self._exp):
                    i = self._refill()
                self._exp_i = i + 1
                x = self._exp[i] * self._means[0]
                x = (x if x > MIN_DRAW else MIN_DRAW) * (self._wait_factor(g) if burst else factors[g])
                self._seq += 1
                tokens[g] += 1
                push(heap, (t_end + x, self._seq, g, LOOK, tokens[g]))
            if single:
                return ev
            return self._out.pop(0)

    def _reschedule_waits(self, t: float) -> None:
        """Burst handover: pull the new burster's pending Look forward."""
        robot = self._burst[0]
        g = self._group_of[robot]
        pending = [e for e in self._heap if e[2] == g and e[4] == self._token[g]]
        if pending and pending[0][3] == LOOK and g not in self._blocked:
            soonest = max(math.nextafter(t, math.inf), self._ready_at[g])
            self._push(max(soonest, min(pending[0][0], t + 0.01)), g, LOOK)
