"""Algorithm 7 (F_R): persistent ranks, selection of correct robots, then the leader (Alg. 8) or
follower (Alg. 9) move; with Algorithm 12 (Reset) in the `fr-mc` variant.

Sans-IO: one `step` per activation from the snapshot (own frame) and the memory. Robustness to
corrupted memory (chapter 6) is part of the contract: any values the engine's corruption can
produce are accepted, and a memory that makes no sense is treated as such, never as a crash.
Interpretations of the thesis: docs/thesis-notes.md, chapters 5 and 6.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from flock_mav.algorithms.base import Report, Snapshot, StepResult
from flock_mav.algorithms.fr import moves, reset
from flock_mav.algorithms.fr.motion import leader_goal
from flock_mav.algorithms.fr.params import FRParams, check_run, leader_step, search_radius, step_bound
from flock_mav.algorithms.fr.ranks import TRACK_LOST, assign_ranks, persist_ranks
from flock_mav.algorithms.fr.selection import select_correct
from flock_mav.algorithms.fr.shared import EMPTY_RECORD, StillnessRecord
from flock_mav.algorithms.fr.targets import assign_targets
from flock_mav.geometry import EPS_M

_NO_POINTS = np.zeros((0, 2))
_NO_POINTS.setflags(write=False)


@dataclass(frozen=True, slots=True, eq=False)
class FRMemory:
    """What a robot keeps between activations (Algorithm 7's inputs), in its own frame.

    activations: N_act. ranks: HistoryRankPos's rank table (row r: last position of rank r+1).
    stillness: S_PrePosObser with Algorithm 11's counters (F_T's failure-detector record).
    history: the snapshots of the last k Looks (HistoryRankPos's positions, for Assumption 3).
    slow_down: Algorithm 8's m. waypoint: first path waypoint the leader has not reached.
    grace: Algorithm 12, activations left in which a re-formation after Reset is not interrupted.
    """

    activations: int = 0
    ranks: np.ndarray = field(default_factory=lambda: _NO_POINTS)
    stillness: StillnessRecord = EMPTY_RECORD
    history: tuple[np.ndarray, ...] = ()
    slow_down: int = 1
    waypoint: int = 0
    grace: int = 0


class FaultTolerantRotation:
    """F_R of thesis chapter 5: fault-tolerant flocking of a regular polygon that may rotate (SSYNC)."""

    name: ClassVar[str] = "fr"
    oblivious: ClassVar[bool] = False
    Params: ClassVar[type] = FRParams
    with_reset: ClassVar[bool] = False

    def check(self, params: FRParams, n_robots: int, n_crashes: int) -> None:
        """ParameterError for n < 3, more than n-3 crashes, or parameters out of range."""
        check_run(params, n_robots, n_crashes)

    def initial_memory(self, params: FRParams) -> FRMemory:
        return FRMemory()

    def step(self, snapshot: Snapshot, memory: FRMemory, params: FRParams) -> StepResult:
        pts = np.asarray(snapshot.points, dtype=np.float64)
        own = np.asarray(snapshot.own, dtype=np.float64)
        me = int(np.argmin(np.abs(pts - own).max(axis=1)))
        n, k = len(pts), params.k
        step, disc = step_bound(params, n), search_radius(params, n)
        lim = moves.limits_for(step, disc, k)
        act = max(int(memory.activations), 0) + 1
        history = tuple(h for h in memory.history if isinstance(h, np.ndarray) and h.ndim == 2 and h.shape[1] == 2)
        hist_pts = np.concatenate(history) if history else _NO_POINTS

        stillness, suspected = select_correct(memory.stillness, pts, params.suspect_after, me)
        fresh = act == 1 or len(memory.ranks) == 0 or (params.assign_rule == "thesis" and act <= k)
        if fresh:
            table, row_of = assign_ranks(pts)
            status = "assign"
        else:
            tr = persist_ranks(memory.ranks, pts, suspected, disc)
            table, row_of, status = tr.table, tr.row_of, tr.status
        correct = np.flatnonzero(~suspected)
        members = correct[np.argsort(row_of[correct], kind="stable")]  # rank order
        leader = int(members[0])
        slow_down = max(int(memory.slow_down), 1)
        grace = max(int(memory.grace), 0)
        waypoint = min(max(int(memory.waypoint), 0), len(snapshot.path))
        values: dict[str, float | int | str | bool] = {
            "rank": int(row_of[me]) + 1, "n_tracked": len(table), "tracking": status, "step_m": step,
        }
        others = np.delete(np.arange(n), me)
        crashed_pts = pts[suspected]
        live_others = pts[np.setdiff1d(others, np.flatnonzero(suspected))]

        trigger = None
        if (self.with_reset or params.reset) and not fresh and act > k:
            trigger = reset.reset_trigger(status == TRACK_LOST, pts, pts[members], disc, params.d_m,
                                          params.xi_m, grace)
        waypoint = _advance_waypoint(snapshot.path, waypoint, pts[leader], step * (1 if leader == me else 2))
        if trigger is not None:
            spread = reset.reset_configuration(pts, lim.clear_m * 1.05)
            _, row_of = assign_ranks(spread)
            members = correct[np.argsort(row_of[correct], kind="stable")]
            leader = int(members[0])
            lead_idx = int(np.flatnonzero(members == leader)[0])
            grace = reset.grace_activations(spread[members], lead_idx, params.d_m, step, k) \
                if params.grace_after_reset else 0
            values.update(rank=int(row_of[me]) + 1, trigger=trigger, grace=grace)
            table = np.empty_like(pts)
            table[row_of] = spread if params.reset_reading == "spread" else pts
        if trigger is not None and params.reset_reading == "spread":
            # Our first reading: the activation's Move is Reset()'s move to the spread configuration.
            dest = spread[me]
            if float(np.hypot(*(dest - own))) < lim.min_move_m:
                dest = own + np.array([step, 0.0])
            table[row_of[me]] = dest
            slow_down, target, phase = 1, dest, "reset"
        elif act <= k:
            # Algorithm 10, line 5: the first k activations only move right, y kept.
            dest = own + np.array([_lateral_step(own, np.delete(pts, me, axis=0), step, k), 0.0])
            target, phase = dest, "assign"
        else:
            # The thesis's reading: Algorithm 12 is the rank step; after Reset and Assign_Rank the
            # robot makes its leader or follower move in the same activation.
            if trigger is None:
                grace = max(grace - 1, 0)
            m_pts = pts[members]
            lead_idx = int(np.flatnonzero(members == leader)[0])
            targets = assign_targets(m_pts, lead_idx, params.d_m)
            if leader == me:
                error = float(np.hypot(*(m_pts - targets).T).sum())
                formed = error <= params.formed_margin * params.xi_m
                slow_down = 1 if formed else slow_down + 1
                want = leader_step(params, n) / slow_down
                wp = snapshot.path[waypoint] if waypoint < len(snapshot.path) else None
                goal = leader_goal(params.motion, own, targets.mean(axis=0), want, activation=act,
                                   heading_rad=params.heading_rad, waypoint=wp)
                phase = "leader"
                values.update(formed=formed, slow_down=slow_down, formation_error_m=error)
            else:
                goal = targets[int(np.flatnonzero(members == me)[0])]
                phase = "follower"
            choice = moves.choose_move(own, goal, lim, correct=live_others, crashed=crashed_pts,
                                       history=hist_pts, phase=act, k=k)
            dest, target = choice.destination, goal
            values["fallback"] = choice.fallback
        values["phase"] = phase
        values["grace"] = grace

        memory_out = FRMemory(
            activations=act,
            ranks=table,
            stillness=stillness,
            history=(*history, pts)[-k:],
            slow_down=slow_down,
            waypoint=waypoint,
            grace=grace,
        )
        report = Report(rank_sequence=pts[members], leader=pts[leader], suspected=crashed_pts,
                        target=target, values=values)
        return StepResult(destination=dest, memory=memory_out, report=report)


class FaultTolerantRotationMC(FaultTolerantRotation):
    """F_R^MC: F_R with Algorithm 12 (persistent rank with Reset), thesis 6.4."""

    name: ClassVar[str] = "fr-mc"
    with_reset: ClassVar[bool] = True


def _lateral_step(own: np.ndarray, others: np.ndarray, step: float, k: int) -> float:
    """Algorithm 10 line 5's move right, shortened when a robot on the same line is near on the right."""
    if len(others):
        dx = others[:, 0] - own[0]
        on_right = (np.abs(others[:, 1] - own[1]) <= EPS_M) & (dx > 0)
        if on_right.any():
            return min(step, float(dx[on_right].min()) / (k + 2))
    return step


def _advance_waypoint(path: np.ndarray, waypoint: int, leader_pos: np.ndarray, reach: float) -> int:
    while waypoint < len(path) and float(np.hypot(*(leader_pos - path[waypoint]))) <= reach:
        waypoint += 1
    return waypoint
