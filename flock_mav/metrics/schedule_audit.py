"""Scheduler audit: what schedule a run really had, against what the algorithm was told.

Input: Looks as (t, robot) pairs, Moves as `MoveRecord`s, crash times. The realized k is
Definition 8's bound measured on the Looks with the engine's own counter (`flock_mav.schedule.
realized_k`), so engine and SITL runs are measured the same way.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from flock_mav.schedule import realized_k


@dataclass(frozen=True)
class MoveRecord:
    """One activation's move: robot, Look time, Move start time, from and to (x east, y north, m)."""

    robot: int
    t_look: float
    t_move: float
    start: tuple[float, float]
    end: tuple[float, float]

    @property
    def length_m(self) -> float:
        """Straight-line length of the move."""
        return math.hypot(self.end[0] - self.start[0], self.end[1] - self.start[1])


@dataclass(frozen=True)
class ScheduleAudit:
    """Realized k against the assumed k, zero-length moves, snapshot ages and activation counts."""

    realized_k: int | None
    assumed_k: int | None
    k_respected: bool | None
    activations: dict[int, int]
    activations_min_correct: int | None
    activations_max: int | None
    moves: int
    zero_moves_correct: int
    """Moves of robots that had not crashed shorter than the zero threshold (Assumption 1 wants > 0)."""
    snapshot_age_mean: float | None
    snapshot_age_max: float | None
    """Age of the snapshot a move was computed from, when the move started (Look to Move)."""
    realized_k_after_start: int | None = None
    """Realized k without each robot's first interval (start, L_i^1]: what the rates give once
    every robot runs (free-running agents start at different times)."""
    start_spread: float | None = None
    """Time from the first robot's first Look to the last robot's first Look."""
    look_interval_min: float | None = None
    look_interval_max: float | None = None
    """Shortest and longest interval between two consecutive Looks of one robot."""


def audit(looks: Sequence[tuple[float, int]], moves: Sequence[MoveRecord], robots: Sequence[int],
          crashes: Mapping[int, float], assumed_k: int | None, zero_m: float) -> ScheduleAudit:
    """Audit a run's schedule. `robots` are ids 0..n-1 (the k-bound counter indexes by id)."""
    ordered = sorted(looks, key=lambda x: x[0])
    rk = realized_k(ordered, max(robots) + 1) if ordered and robots else None
    counts = Counter(r for _, r in ordered)
    acts = {r: int(counts.get(r, 0)) for r in robots}
    correct = [acts[r] for r in robots if r not in crashes]
    zero = sum(1 for m in moves if m.length_m <= zero_m and m.t_move < crashes.get(m.robot, math.inf))
    ages = np.array([m.t_move - m.t_look for m in moves], dtype=np.float64)
    rk_run = realized_k(ordered, max(robots) + 1, first_intervals=False) if ordered and robots else None
    firsts: dict[int, float] = {}
    lasts: dict[int, float] = {}
    gaps: list[float] = []
    for t, r in ordered:
        if r in lasts and t > lasts[r]:
            gaps.append(t - lasts[r])
        firsts.setdefault(r, t)
        lasts[r] = t
    return ScheduleAudit(
        realized_k=rk,
        assumed_k=assumed_k,
        k_respected=None if rk is None or assumed_k is None else rk <= assumed_k,
        activations=acts,
        activations_min_correct=min(correct) if correct else None,
        activations_max=max(acts.values()) if acts else None,
        moves=len(moves),
        zero_moves_correct=zero,
        snapshot_age_mean=float(ages.mean()) if len(ages) else None,
        snapshot_age_max=float(ages.max()) if len(ages) else None,
        realized_k_after_start=rk_run,
        start_spread=max(firsts.values()) - min(firsts.values()) if firsts else None,
        look_interval_min=min(gaps) if gaps else None,
        look_interval_max=max(gaps) if gaps else None,
    )


def moves_from_looks(looks: Iterable[tuple[float, int, float | None]],
                     position_at: Mapping[int, tuple[np.ndarray, np.ndarray]]) -> list[MoveRecord]:
    """Moves of a log without Move events: each robot's displacement from one Look to its next.

    `looks` are (Look time, robot, time the move started or None = at the Look); `position_at` maps a
    robot to its sampled track (t, xy (m, 2)); positions are interpolated.
    """
    per: dict[int, list[tuple[float, float]]] = {}
    for t, r, t_move in looks:
        per.setdefault(r, []).append((t, t if t_move is None else t_move))
    out: list[MoveRecord] = []
    for r, items in per.items():
        if r not in position_at or len(items) < 2:
            continue
        tt, xy = position_at[r]
        items.sort()
        ts_arr = np.array([a for a, _ in items], dtype=np.float64)
        x = np.interp(ts_arr, tt, xy[:, 0])
        y = np.interp(ts_arr, tt, xy[:, 1])
        for i in range(len(ts_arr) - 1):
            out.append(MoveRecord(r, float(ts_arr[i]), items[i][1], (float(x[i]), float(y[i])),
                                  (float(x[i + 1]), float(y[i + 1]))))
    return out
