"""Flaws of thesis chapter 4, each shown by a replayable run and pinned (docs/thesis-notes.md).

Every test runs both the thesis-literal behaviour (a parameter selects it) and ours on the same
start and schedule: the thesis's version breaks the claim, ours keeps it.
"""

import itertools

import numpy as np
import pytest

from flock_mav.algorithms.ft import FTParams
from flock_mav.algorithms.ft.formation import formation_targets
from flock_mav.algorithms.ft.params import base_step
from flock_mav.lcm import EngineConfig, run
from flock_mav.metrics.ft_claims import claims
from flock_mav.schedule import LOOK, MOVE, ScheduleEvent, realized_k

WATCHED, OBS, THIRD = 0, 1, 2  # a correct robot, its observer, a third keeping the schedule k-bounded


def still_window_schedule(k: int, rounds_after: int = 4) -> tuple[ScheduleEvent, ...]:
    """ASYNC, k-bounded: WATCHED ends a Move, OBS Looks k times, WATCHED Looks, OBS Looks k more
    times, and only then does WATCHED's Move (computed at that Look) start. OBS sees the correct
    robot unchanged at 2k consecutive Looks."""
    events: list[ScheduleEvent] = []
    t = 0.0

    def look(r: int) -> None:
        nonlocal t
        t += 1.0
        events.append(ScheduleEvent(t, LOOK, r))

    def move(r: int) -> None:
        nonlocal t
        t += 0.01
        events.append(ScheduleEvent(t, MOVE, r, t + 0.01, 1.0))
        t += 0.01

    def k_rounds_of_o_and_r() -> None:
        for _ in range(k):
            look(OBS)
            move(OBS)
            look(THIRD)
            move(THIRD)

    look(WATCHED)
    move(WATCHED)
    k_rounds_of_o_and_r()
    look(WATCHED)  # WATCHED's Compute lasts through the next k Looks of OBS ...
    k_rounds_of_o_and_r()
    move(WATCHED)  # ... and only then does its Move start
    for _ in range(rounds_after):
        for r in (WATCHED, OBS, THIRD):
            look(r)
            move(r)
    return tuple(events)


@pytest.mark.parametrize("k", [1, 2, 3])
def test_algorithm_1_threshold_k_suspects_a_correct_robot_in_async(k):
    schedule = still_window_schedule(k)
    assert realized_k([(e.t, e.robot) for e in schedule if e.kind == LOOK], 3) == k
    start = np.array([[0.0, 0.0], [1.5, 2.0], [3.0, 4.0]])
    looks = sum(e.kind == LOOK for e in schedule)
    out = {}
    for rule in ("thesis", "sound"):
        res = run(EngineConfig(algorithm="ft", params=FTParams(k=k, model="async", detector=rule), n=3,
                               model="async", k=k, start=start, schedule=schedule, activations=looks))
        assert res.summary["k_respected"]
        out[rule] = claims(res.events, res.config)
        # what the schedule does: OBS sees WATCHED at one point at 2k consecutive Looks; nobody crashes
        seen = [tuple(e["positions"][WATCHED]) for e in res.events
                if e["event"] == "look" and e["robot"] == OBS]
        longest = max(len(list(g)) for _, g in itertools.groupby(seen))
        assert longest == 2 * k
        assert not res.summary["crashes"]
    thesis, sound = out["thesis"], out["sound"]
    assert thesis["false_suspicions"] > 0
    assert thesis["false_suspicion_first"] == {"observer": OBS, "activation": k + 1, "suspected": WATCHED}
    assert sound["false_suspicions"] == 0


def test_thesis_zone_lets_two_rank_neighbours_freeze():
    """Lemma 9: with Algorithm 6's circle (radius from the smallest gap, in every direction; the same
    line only at y equal, as printed) two followers converging in y shrink each other's steps
    geometrically and never arrive; once a step is below what Algorithm 1 can see, a correct robot
    is suspected (FSYNC, k = 1)."""
    start = np.array([[0.0, 0.0], [-1.134, -3.0], [0.0, -3.05]])  # robots 1, 2: 5 cm apart in y
    out = {}
    for rule in ("thesis", "directional"):
        res = run(EngineConfig(algorithm="ft", params=FTParams(k=1, model="fsync", zone_rule=rule), n=3,
                               model="fsync", k=1, start=start, activations=3 * 450))
        c = claims(res.events, res.config)
        steps = [float(np.hypot(*(np.subtract(e["to"], e["from"]))))
                 for e in res.events if e["event"] == "move_start" and e["robot"] == 2]
        gaps = [abs(e["positions"][1][1] - e["positions"][2][1])
                for e in res.events if e["event"] == "look" and e["robot"] == 0]
        out[rule] = (c, steps, gaps)
    c, steps, gaps = out["thesis"]
    assert not c["formed_at_end"] and c["final_error_m"] > 10 * 0.2
    assert gaps[400] < 1e-7 and gaps[100] > 1e-3  # the y gap shrinks geometrically...
    assert sum(steps) < 2.05  # ...and robot 2 travels less than the 2.05 m to its target
    assert c["false_suspicions"] > 0 and c["false_suspicion_first"]["suspected"] == 1  # Theorem 2 falls too
    assert c["false_suspicion_first"]["activation"] > 400
    c, _, _ = out["directional"]
    assert c["formed_at_end"] and c["time_to_form"] is not None and c["false_suspicions"] == 0


def test_a_leader_as_fast_as_its_zone_loses_a_slow_follower():
    """Theorem 6 'maintain it in movement': k leader moves per follower move outrun the follower
    unless the leader is more than k+1 times slower than the followers' step."""
    k, n = 3, 4
    start = formation_targets(np.zeros(2), n, 1.0)
    out = {}
    for step in (None, base_step(0.2, k)):
        p = FTParams(k=k, model="ssync", heading_rad=0.0, leader_step_m=step)
        res = run(EngineConfig(algorithm="ft", params=p, n=n, model="ssync", k=k, start=start, seed=2,
                               activations=2400, adversary="slow:3"))
        assert res.summary["realized_k"] == k
        out[step] = claims(res.events, res.config)
    ours, thesis = out[None], out[base_step(0.2, k)]
    assert not thesis["formed_at_end"] and thesis["final_error_m"] > 10 * 0.2
    assert ours["formed_at_end"] and ours["held_activations"] == 2400 and ours["formation_exits"] == 0
    assert ours["leader_travel_held_m"] > 3 * 0.2


def test_lateral_move_when_formed_leaves_the_eps_band():
    """Algorithm 6, 'Formation = True: Lateral_Move_Right()': followers drift right until one leaves
    eps_r, come back, drift again: Definition 16's 'for all t >= t1' never holds."""
    start = formation_targets(np.zeros(2), 5, 1.0)
    out = {}
    for move in ("lateral", "track"):
        res = run(EngineConfig(algorithm="ft", params=FTParams(k=1, model="fsync", formed_move=move), n=5,
                               model="fsync", k=1, start=start, activations=1500))
        out[move] = claims(res.events, res.config)
    assert out["lateral"]["formation_exits"] >= 20
    assert out["track"]["formation_exits"] == 0 and out["track"]["time_to_form"] == 1
