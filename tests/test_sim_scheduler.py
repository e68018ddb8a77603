"""Activation schedules in the simulator: free, fsync, ssync, async (k-bounded), stragglers, agents."""

from __future__ import annotations

from collections import defaultdict

import numpy as np
import pytest

from flock_mav.protocol.dialect import mavlink as M
from flock_mav.schedule import realized_k
from sim_vehicle.config import Schedule, SimConfig
from sim_vehicle.scheduler import AWAITING, IDLE, free_mean_interval_s
from sim_vehicle.testing import CoreHarness, InProcessAgents


def _step_east(own, robots):
    return (own[0], own[1] + 1.0, own[2])


def _world(model: str, n: int = 5, **schedule) -> tuple[CoreHarness, InProcessAgents]:
    cfg = SimConfig(count=n, start="hover", schedule=Schedule(model=model, **schedule), seed=4)
    h = CoreHarness(cfg)
    return h, InProcessAgents(h, list(range(n)), _step_east)


def _looks(h: CoreHarness) -> list[tuple[float, int]]:
    return [(e.t_us / 1e6, e.vehicle) for e in h.core.events if e.kind == M.FLOCK_EVENT_ACTIVATION]


def test_no_activation_without_an_active_agent():
    h, agents = _world("free")
    h.run(3.0)
    assert not _looks(h)
    agents.heartbeat(M.MAV_STATE_STANDBY)
    h.run(2.0)
    assert not _looks(h)
    agents.heartbeat()
    h.run(2.0)
    assert {i for _, i in _looks(h)} == set(range(5))
    h.core.events.clear()
    h.run(5.0)  # heartbeats stopped: the agents count as gone after 3 s
    assert max(t for t, _ in _looks(h)) < h.core.now_us / 1e6 - 1.5


def test_free_schedule_runs_each_vehicle_at_its_own_rate():
    h, agents = _world("free", n=6, rate_hz=4.0, rate_spread=0.5, jitter=0.1)
    agents.run(20.0)
    counts = defaultdict(int)
    for _, i in _looks(h):
        counts[i] += 1
    period = h.core.schedule.period_us
    for i in range(6):
        assert counts[i] == pytest.approx(20e6 / period[i], rel=0.1)
    assert max(counts.values()) - min(counts.values()) > 5  # the rates really differ


def test_fsync_rounds_activate_everyone_and_wait_for_every_move():
    h, agents = _world("fsync", rate_hz=10.0)
    agents.run(12.0)
    rounds = defaultdict(list)
    for t, i in _looks(h):
        rounds[t].append(i)
    assert len(rounds) >= 4
    assert all(sorted(v) == list(range(5)) for v in rounds.values())
    done = [e.t_us / 1e6 for e in h.core.events if e.kind == M.FLOCK_EVENT_MOVE_DONE]
    starts = sorted(rounds)
    for a, b in zip(starts, starts[1:], strict=False):
        moves = [t for t in done if a < t <= b]
        assert len(moves) == 5 and max(moves) <= b  # all five moves ended before the next round
    assert all(e.value == 1.0 for e in h.core.events if e.kind == M.FLOCK_EVENT_MOVE_DONE)


@pytest.mark.parametrize("k", [1, 2])
def test_ssync_rounds_are_subsets_within_the_k_bound(k):
    h, agents = _world("ssync", n=6, k=k, rate_hz=10.0)
    agents.run(25.0)
    looks = _looks(h)
    rounds = defaultdict(list)
    for t, i in looks:
        rounds[t].append(i)
    assert len(rounds) >= 8 and any(len(v) < 6 for v in rounds.values())
    assert 1 <= realized_k(looks, 6) <= k
    assert h.core.tracker.realized_k() == realized_k(looks, 6)


@pytest.mark.parametrize("k", [1, 2, 3])
def test_async_looks_keep_the_k_bound(k):
    h, agents = _world("async", n=5, k=k, rate_hz=3.0)
    # vehicle 0 flies 8 m per cycle, the others 1 m: without the bound they would lap it
    agents.policies[0] = lambda own, robots: (own[0] + 8.0 * (1 if own[0] < 1 else -1), own[1], own[2])
    agents.run(25.0)
    looks = _looks(h)
    assert len(looks) > 40
    assert realized_k(looks, 5) <= k
    assert h.core.tracker.realized_k() == realized_k(looks, 5)
    times = [t for t, _ in looks]
    assert len(set(times)) == len(times)  # one Look at a time
    if k > 1:
        assert realized_k(looks, 5) > 1  # k = 1 would not have been enough: the bound is used


def test_crashed_vehicles_leave_the_schedule_and_the_rest_go_on():
    h, agents = _world("async", n=5, k=2, rate_hz=3.0)
    agents.run(5.0)
    h.core.crash(2)
    h.core.events.clear()
    agents.run(10.0)
    looks = _looks(h)
    assert looks and 2 not in {i for _, i in looks}
    assert len({i for _, i in looks}) == 4


def test_an_agent_that_never_answers_is_a_straggler_and_the_round_goes_on():
    h, agents = _world("fsync", rate_hz=10.0, answer_timeout_s=1.0)
    agents.silent.add(3)
    agents.run(10.0)
    stragglers = [e for e in h.core.events if e.kind == M.FLOCK_EVENT_STRAGGLER]
    assert stragglers and {e.vehicle for e in stragglers} == {3}
    assert all(e.value == pytest.approx(1.0, abs=0.05) for e in stragglers)
    rounds = {t for t, _ in _looks(h)}
    assert len(rounds) >= 3  # the silent agent did not stop the rounds


def test_a_lost_snapshot_is_sent_again_and_its_activation_completes():
    h, agents = _world("async", n=3, k=1, rate_hz=4.0)
    agents.run(2.0)
    looks_before = len(_looks(h))
    agents.lose_parts[1] = 1  # vehicle 1's next snapshot never arrives
    agents.run(6.0)
    assert h.core.tracker.resends >= 1
    assert not [e for e in h.core.events if e.kind == M.FLOCK_EVENT_STRAGGLER]
    acts = {(e.vehicle, e.snapshot_id) for e in h.core.events if e.kind == M.FLOCK_EVENT_ACTIVATION}
    answers = {(e.vehicle, e.snapshot_id) for e in h.core.events if e.kind == M.FLOCK_EVENT_ANSWER}
    assert len(_looks(h)) >= looks_before + 6
    last = {v: max(s for w, s in acts if w == v) for v, _ in acts}
    assert {(v, s) for v, s in acts - answers if s != last[v]} == set()  # all answered but those in flight
    # the resent copy is the same Look: same id, same time, same positions
    parts = h.ports[1][1].of_type("FLOCK_SNAPSHOT")
    by_id = defaultdict(list)
    for m in parts:
        by_id[m.snapshot_id].append((m.time_boot_ms, m.own_x, m.own_y, tuple(m.x)))
    resent = [v for v in by_id.values() if len(v) > 1]
    assert resent and all(len(set(v)) == 1 for v in resent)


def test_unanswered_time_is_wall_time_so_a_catch_up_burst_makes_no_stragglers():
    h, agents = _world("async", n=3, k=1, rate_hz=4.0)
    agents.run(2.0)
    wall = h.wall_s
    for _ in range(round(10e6 / h.core.frame_us)):  # 10 sim s while the wall clock stands still
        h.core.step(wall)
    assert not [e for e in h.core.events if e.kind == M.FLOCK_EVENT_STRAGGLER]
    assert AWAITING in h.core.tracker.state
    h.core.step(wall + Schedule().answer_timeout_s + 0.01)
    assert [e for e in h.core.events if e.kind == M.FLOCK_EVENT_STRAGGLER]


def test_a_setpoint_for_an_earlier_look_is_not_the_answer_to_the_current_one():
    h, agents = _world("free", n=1, rate_hz=2.0, answer_timeout_s=0.2)
    agents.silent.add(0)
    agents.run(1.5)  # looks, straggles, looks again
    snaps = agents.snapshots[0]
    assert len(snaps) >= 2 and h.core.tracker.state[0] == AWAITING
    old = snaps[-2]
    sp = h.agent.set_position_target_local_ned_encode(old.time_boot_ms, 1, 1, 1, 0x0DF8, 1.0, 0, -10,
                                                      0, 0, 0, 0, 0, 0, 0, 0)
    h.send(0, sp, link=1, source=h.agent)
    assert h.core.tracker.state[0] == AWAITING and h.core.tracker.late_answers == 1
    cur = snaps[-1]
    sp = h.agent.set_position_target_local_ned_encode(cur.time_boot_ms, 1, 1, 1, 0x0DF8, 1.0, 0, -10,
                                                      0, 0, 0, 0, 0, 0, 0, 0)
    h.send(0, sp, link=1, source=h.agent)
    assert h.core.tracker.state[0] != AWAITING


def test_answers_are_matched_to_their_activation():
    h, agents = _world("free", n=2, rate_hz=2.0)
    agents.run(5.0)
    answers = [e for e in h.core.events if e.kind == M.FLOCK_EVENT_ANSWER]
    acts = [e for e in h.core.events if e.kind == M.FLOCK_EVENT_ACTIVATION]
    assert len(answers) == len(acts)
    for a, b in zip(acts, answers, strict=True):
        assert (a.vehicle, a.snapshot_id, a.t_us) == (b.vehicle, b.snapshot_id, b.t_us)
    # a setpoint nobody asked for (no activation awaiting) is no answer
    assert all(h.core.tracker.state[i] in (IDLE, 2) for i in range(2))
    assert AWAITING not in h.core.tracker.state


def test_same_seed_same_run():
    def run() -> np.ndarray:
        h, agents = _world("async", n=4, k=2, rate_hz=3.0, jitter=0.3)
        agents.run(8.0)
        return np.array([(e.t_us, e.vehicle, e.kind) for e in h.core.events])

    assert np.array_equal(run(), run())


def _brute_realized_k(looks, n):
    """Definition 8 counted the slow way: Looks of j in (L_i^m, L_i^(m+1)], first interval from -inf."""
    worst = 0
    for i in range(n):
        times = [t for t, r in looks if r == i]
        bounds = [float("-inf"), *times]
        for a, b in zip(bounds, bounds[1:], strict=False):
            for j in range(n):
                if j != i:
                    worst = max(worst, sum(1 for t, r in looks if r == j and a < t <= b))
    return worst


def test_the_running_realized_k_agrees_with_definition_8_counted_directly():
    from flock_mav.schedule import RealizedK

    rng = np.random.default_rng(5)
    for n in (2, 3, 6):
        looks, t = [], 0
        meter = RealizedK(n)
        for step in range(120):
            t += int(rng.integers(0, 2))  # some Looks share an instant
            r = int(rng.integers(n))
            if (t, r) in looks[-n:]:
                t += 1  # a robot Looks at most once per instant
            looks.append((t, r))
            meter.look(t, r)
            if step % 7 == 0:
                closed = [x for x in looks if x[0] < t]  # the open instant is not closed yet for brute
                assert realized_k(closed, n) == _brute_realized_k(closed, n)
        assert meter.value() == realized_k(looks, n) == _brute_realized_k(looks, n)


def test_with_arrive_share_a_move_shorter_than_the_arrive_radius_is_really_flown():
    def step_10cm(own, robots):
        return (own[0], own[1] + 0.1, own[2])

    flown = {}
    for share in (0.0, 0.25):
        cfg = SimConfig(count=2, start="hover", seed=4,
                        schedule=Schedule(model="async", k=1, rate_hz=10.0, arrive_share=share))
        h = CoreHarness(cfg)
        agents = InProcessAgents(h, [0, 1], step_10cm)
        agents.run(12.0)
        snaps = agents.snapshots[0]
        gaps = [float(b.own_ned[1] - a.own_ned[1]) for a, b in zip(snaps, snaps[1:], strict=False)]
        flown[share] = float(np.median(gaps[3:]))
    assert flown[0.0] < 0.05  # the 0.2 m arrive radius ends a 0.1 m Move before it is flown...
    assert flown[0.25] >= 0.075  # ...a quarter of its length does not


def test_arrive_share_is_checked():
    from flock_mav.errors import ParameterError

    with pytest.raises(ParameterError) as err:
        SimConfig(count=1, schedule=Schedule(arrive_share=1.0))
    assert "arrive_share" in str(err.value)


def test_the_free_schedules_mean_interval_is_the_drawn_period_rounded_up_to_a_frame():
    """At 10 Hz with jitter 0.1 on 50 Hz frames every interval is 100 or 120 ms: 9.09 Looks a second."""
    assert free_mean_interval_s(0.1, 0.1, 0.02) == pytest.approx(0.110)
    assert free_mean_interval_s(0.1, 0.0, 0.02) == pytest.approx(0.100)
    assert free_mean_interval_s(0.25, 0.0, 0.02) == pytest.approx(0.26)
    draws = np.random.default_rng(1).uniform(0.9 * 0.23, 1.1 * 0.23, 200_000)
    assert free_mean_interval_s(0.23, 0.1, 0.02) == pytest.approx((np.ceil(draws / 0.02) * 0.02).mean(), rel=1e-3)
    h, agents = _world("free", n=4, rate_hz=10.0, jitter=0.1)
    agents.run(30.0)
    per = defaultdict(list)
    for t, i in _looks(h):
        per[i].append(t)
    gaps = np.concatenate([np.diff(ts) for ts in per.values()])
    assert set(np.round(gaps, 3)) <= {0.1, 0.12}
    assert gaps.mean() == pytest.approx(free_mean_interval_s(0.1, 0.1, 1 / SimConfig.control_hz), rel=0.03)
