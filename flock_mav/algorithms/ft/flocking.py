"""Algorithm 4 (F_T): failure detection, ranking, then the leader (Alg. 5) or follower (Alg. 6) step.

Sans-IO: one `step` per activation, from the robot's snapshot (own frame) and its memory to a
destination, a new memory and a report. Interpretations of the thesis are in docs/thesis-notes.md.
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from flock_mav.algorithms.base import Report, Snapshot, StepResult
from flock_mav.algorithms.ft import formation, zones
from flock_mav.algorithms.ft.failure_detector import EMPTY_RECORD, StillnessRecord, observe, observe_list
from flock_mav.algorithms.ft.params import FTParams, check_run
from flock_mav.algorithms.ft.ranking import LIST_RANK_MAX_M, lateral_move_right, rank_order, rank_order_list


@dataclass(frozen=True, slots=True, eq=False)
class FTMemory:
    """What a robot keeps between activations (Algorithm 4's Memory(r_i)), in its own frame.

    activations: counter_act / nbr_act. stillness: S_PosPrevObser with Algorithm 1's counters.
    history: HistoryMove, the robot's path segments (h, 2, 2) of its last k+1 activations.
    waypoint: index of the first path waypoint the leader has not reached yet (tracked by every
    robot, so a follower that takes over after the leader's crash goes on from there).
    idle_phase: position on the tiny loop a leader with nowhere to go flies (Assumption 3).
    """

    activations: int = 0
    stillness: StillnessRecord = EMPTY_RECORD
    history: np.ndarray = field(default_factory=lambda: zones.EMPTY_HISTORY)
    waypoint: int = 0
    idle_phase: int = 0


def _nearest_index(points: list[list[float]], ox: float, oy: float) -> int:
    """argmin over the points of max(|x - ox|, |y - oy|), the first on a tie (finite coordinates)."""
    with contextlib.suppress(ValueError):
        return points.index([ox, oy])  # the first at distance 0: the snapshot holds own exactly
    best, best_i = math.inf, 0
    for i, (x, y) in enumerate(points):
        d = max(abs(x - ox), abs(y - oy))
        if d < best:
            best, best_i = d, i
    return best_i


def idle_loop_sides(k: int) -> int:
    """Sides of the idle loop: more than k+1, so the leader never revisits a point of its last k+1 moves."""
    return 4 * (k + 2)


class FaultTolerantTranslation:
    """F_T of thesis chapter 4: fault-tolerant flocking of a regular polygon that translates."""

    name: ClassVar[str] = "ft"
    oblivious: ClassVar[bool] = False
    Params: ClassVar[type] = FTParams

    def check(self, params: FTParams, n_robots: int, n_crashes: int) -> None:
        """ParameterError for n < 3, more than n-3 crashes, or parameters out of range."""
        check_run(params, n_robots, n_crashes)

    def initial_memory(self, params: FTParams) -> FTMemory:
        return FTMemory()

    def step(self, snapshot: Snapshot, memory: FTMemory, params: FTParams) -> StepResult:
        own = np.asarray(snapshot.own, dtype=np.float64)
        points = np.asarray(snapshot.points, dtype=np.float64)
        k, eps = params.k, params.eps_r_m
        history = zones.history_after_look(memory.history, own)

        seen = observe_list(memory.stillness, points, params.suspect_after, params.stillness_m)
        ox, oy = float(own[0]), float(own[1])
        # the scalar path: for small m, with finite coordinates (a sum is finite only if every term
        # is; an overflow merely takes the array path)
        listed = points.tolist() if len(points) <= LIST_RANK_MAX_M else None
        if seen is not None and listed is not None and math.isfinite(ox + oy + sum(points.ravel().tolist())):
            stillness, suspected_list = seen
            me = _nearest_index(listed, ox, oy)
            suspected_list[me] = False  # a robot running this code has not crashed
            if any(suspected_list):
                correct = [i for i, s in enumerate(suspected_list) if not s]
                rank_list = [correct[t] for t in rank_order_list([listed[i] for i in correct])]
                crashed = points.take([i for i, s in enumerate(suspected_list) if s], axis=0)
            else:
                rank_list = rank_order_list(listed)
                crashed = np.empty((0, 2))
            ranked = points.take(rank_list, axis=0)  # as points[rank_list], with less overhead
            rank = rank_list.index(me)
        else:
            if seen is None:
                stillness, suspected = observe(memory.stillness, points, params.suspect_after, params.stillness_m)
            else:
                stillness, suspected = seen[0], np.array(seen[1], dtype=bool)
            me = int(np.argmin(np.abs(points - own).max(axis=1)))
            suspected[me] = False
            if suspected.any():
                correct_idx = np.flatnonzero(~suspected)
                rank_idx = correct_idx[rank_order(points[correct_idx])]
            else:
                rank_idx = rank_order(points)
            ranked = points[rank_idx]
            rank = int(np.flatnonzero(rank_idx == me)[0])
            crashed = points[suspected]
        m = len(ranked)
        activations = memory.activations + 1

        path = snapshot.path
        waypoint = memory.waypoint
        reach = eps / 2 if rank == 0 else eps
        while waypoint < len(path) and float(np.hypot(*(ranked[0] - path[waypoint]))) <= reach:
            waypoint += 1

        targets = formation.formation_targets(ranked[0], m, params.d_m)
        errors = formation.target_errors(ranked, targets)
        formed = bool((errors <= eps).all())
        idle_phase = memory.idle_phase
        values: dict[str, float | int | str | bool] = {
            "rank": rank + 1,
            "n_ranked": m,
            "formed": formed,
            "waypoint": waypoint,
            "suspect_after": params.suspect_after,
        }

        if activations <= k:
            # Algorithm 2, lines 17-18: the first k activations only move right (y kept).
            dest = lateral_move_right(own, np.delete(points, me, axis=0), eps, k)
            values.update(phase="lateral", zone=zones.SEGMENT, radius_m=float(dest[0] - own[0]), fallback=0)
        else:
            prev = ranked[rank - 1] if rank > 0 else None
            nxt = ranked[rank + 1] if rank + 1 < m else None
            zone = zones.movement_zone(own, prev, nxt, eps, k, rule=params.zone_rule)
            if rank == 0:
                goal, step, idle_phase = self._leader_goal(
                    own, path, waypoint, idle_phase, params=params, m=m
                )
                max_len = min(step, float(np.hypot(*(goal - own))))
                floor = step / 4
                phase = "leader"
            elif formed and params.formed_move == "lateral":
                goal = lateral_move_right(own, np.delete(points, me, axis=0), eps, k)
                length = float(goal[0] - own[0])
                zone = zones.movement_zone(own, prev, nxt, eps, k, rule="thesis")
                zone = zones.Zone(
                    zones.SEGMENT, zone.radius_m, length, np.array([[0.0, 1.0], [0.0, -1.0]]), np.zeros(2)
                )
                max_len, floor, phase = length, length / 8, "formed"
            else:
                goal = targets[rank]
                max_len = float(errors[rank])
                floor = zone.radius_m / 8
                phase = "follower"
            choice = zones.choose_destination(
                own,
                zone,
                goal,
                max_len=max_len,
                floor=max(floor, params.visible_move_m),
                crashed=crashed,
                clearance=params.clearance_m,
                history=history,
            )
            dest = choice.destination
            values.update(phase=phase, zone=zone.kind, radius_m=zone.radius_m, fallback=choice.fallback)

        memory_out = FTMemory(
            activations=activations,
            stillness=stillness,
            history=zones.history_push(history, own, dest, k + 1),
            waypoint=waypoint,
            idle_phase=idle_phase,
        )
        report = Report(
            rank_sequence=ranked,
            leader=ranked[0],
            suspected=crashed,
            target=targets[rank],
            values=values,
        )
        return StepResult(destination=dest, memory=memory_out, report=report)

    @staticmethod
    def _leader_goal(
        own: np.ndarray, path: np.ndarray, waypoint: int, idle_phase: int, *, params: FTParams, m: int
    ) -> tuple[np.ndarray, float, int]:
        """Algorithm 5's "desired point": the next waypoint, else the heading, else a tiny loop."""
        step = params.leader_step(m)
        if waypoint < len(path):
            return np.asarray(path[waypoint], dtype=np.float64), step, idle_phase
        if params.heading_rad is not None:
            h = params.heading_rad
        else:
            h = 2 * math.pi * (idle_phase % idle_loop_sides(params.k)) / idle_loop_sides(params.k)
            idle_phase += 1
        return own + step * np.array([math.cos(h), math.sin(h)]), step, idle_phase
