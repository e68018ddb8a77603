"""FSYNC and SSYNC (SYm) schedules: rounds of atomic Look-Compute-Move by a subset of robots."""

from __future__ import annotations

import numpy as np

from flock_mav.schedule.adversary import Adversary
from flock_mav.schedule.events import LOOK, MOVE, ScheduleEvent
from flock_mav.schedule.kbound import LookLedger

MOVE_SPAN = 0.5
"""Moves of round r happen during [r, r + MOVE_SPAN]; all are over before round r + 1."""


class RoundScheduler:
    """Round r at t = r: the chosen robots Look at t, then all Move during [t, t + MOVE_SPAN].

    FSYNC chooses every live robot; SSYNC a non-empty subset allowed by the k-bound, as the
    adversary likes. A Move stops early with probability `stop_probability`.
    """

    def __init__(
        self,
        n: int,
        k: int,
        rng: np.random.Generator,
        model: str = "ssync",
        adversary: Adversary | None = None,
        stop_probability: float = 0.0,
        activation_probability: float = 0.5,
    ) -> None:
        self.model = model
        self._rng = rng
        self._adv = adversary or Adversary()
        self._ledger = LookLedger(n, 1 if model == "fsync" else k)
        self._k = k
        self._live = set(range(n))
        self._stop_p = stop_probability
        self._p = activation_probability
        self._round = 0
        self._pending: list[ScheduleEvent] = []
        self._burst = (0, 0)  # (robot, activations so far in its burst)

    def retire(self, robot: int) -> None:
        self._live.discard(robot)
        self._ledger.retire(robot)
        self._pending = [e for e in self._pending if e.robot != robot]

    def next_event(self) -> ScheduleEvent | None:
        while not self._pending:
            if not self._live:
                return None
            chosen = self._choose()
            if chosen:
                t = float(self._round)
                self._ledger.record(chosen, t)
                looks = [ScheduleEvent(t, LOOK, r) for r in chosen]
                moves = [ScheduleEvent(t, MOVE, r, t + MOVE_SPAN, self._fraction()) for r in chosen]
                self._pending = (looks + moves)[::-1]  # popped from the end: next event last
            self._round += 1
        return self._pending.pop()

    def _fraction(self) -> float:
        if self._stop_p > 0 and self._rng.random() < self._stop_p:
            return float(self._rng.random())
        return 1.0

    def _choose(self) -> list[int]:
        live = sorted(self._live)
        if self.model == "fsync":
            return live
        eligible = [r for r in live if self._ledger.may_look(r)]
        kind, robots = self._adv.kind, [r for r in self._adv.robots if r in self._live]
        if kind == "burst":
            robot, done = self._burst
            if robot not in self._live or done >= self._k or robot not in eligible:
                nxt = [r for r in eligible if r > robot] or eligible
                robot, done = nxt[0], 0
            self._burst = (robot, done + 1)
            return [robot]
        if kind == "slow" and robots:
            slow = robots[0]
            others = [r for r in eligible if r != slow]
            if not others:
                return [slow] if slow in eligible else []
            return self._random_subset(others)
        if kind == "pair" and len(robots) == 2:
            a, b = robots
            together = a in eligible and b in eligible
            singles = [r for r in eligible if r not in (a, b)]
            chosen = self._random_subset(singles, allow_empty=together)
            if together and (not chosen or self._rng.random() < self._p):
                chosen = sorted([*chosen, a, b])
            if not chosen and not together:
                # the pair cannot go together and nobody else can go: let the allowed member go
                # so the run progresses (the k-bound forces it)
                chosen = [r for r in (a, b) if r in eligible][:1]
            return chosen
        return self._random_subset(eligible)

    def _random_subset(self, candidates: list[int], allow_empty: bool = False) -> list[int]:
        if not candidates:
            return []
        mask = self._rng.random(len(candidates)) < self._p
        if not mask.any() and not allow_empty:
            mask[int(self._rng.integers(len(candidates)))] = True
        return [r for r, m in zip(candidates, mask, strict=True) if m]
