"""Free-running agents: the k-bound their rates imply (a formula), pinned against the simulator's own
free schedule; the mission refuses a smaller k; the run-time monitor of an agent's Look intervals."""

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from flock_mav.algorithms.ft import failure_detector as fd
from flock_mav.algorithms.ft.params import suspicion_threshold
from flock_mav.errors import ParameterError
from flock_mav.metrics import schedule_audit as sched
from flock_mav.mission import MissionError, load_mission
from flock_mav.schedule import LOOK, MOVE, RealizedK, ScheduleEvent, realized_k
from flock_mav.schedule.rate_bound import (
    LONG,
    SHORT,
    SLOW_ANSWER,
    LookRateMonitor,
    free_k_bound,
    free_look_intervals_s,
    free_running_schedule,
    k_bound,
    reaction_bound_s,
    still_looks_bound,
)
from sim_vehicle.config import Schedule as SimSchedule
from sim_vehicle.scheduler import FreeSchedule

ROOT = Path(__file__).resolve().parent.parent


def free_looks(n: int, rate_hz: float, spread: float, jitter: float, seed: int, duration_s: float,
               frame_us: int = 20_000) -> list[tuple[float, int]]:
    """(t_s, robot) of every Look the simulator's free schedule makes, every vehicle eligible, one frame at a time."""
    s = SimSchedule(model="free", rate_hz=rate_hz, rate_spread=spread, jitter=jitter)
    fs = FreeSchedule(n, s, np.random.default_rng(seed))
    out = []
    for now_us in range(0, int(duration_s * 1e6), frame_us):
        for i in fs.due(now_us, lambda i: True, None):  # type: ignore[arg-type]
            fs.activated(i, now_us)
            out.append((now_us / 1e6, i))
    return out


def test_no_vehicle_looks_before_every_live_one_is_eligible_then_all_start_within_a_period():
    """Vehicles reach mission altitude at different times: were each to start Looking on its own, an early
    one would Look many times before a late one's first Look, beyond the k the rates imply."""
    s = SimSchedule(model="free", rate_hz=5.0, rate_spread=0.3, jitter=0.4)
    fs = FreeSchedule(4, s, np.random.default_rng(3))
    fs.retire(3)  # crashed before the start: not waited for
    ready_at_us = {0: 0, 1: 200_000, 2: 3_000_000}
    first: dict[int, int] = {}
    looks = []
    for now_us in range(0, 10_000_000, 20_000):
        def eligible(i: int, now_us: int = now_us) -> bool:
            return now_us >= ready_at_us.get(i, 0)

        for i in fs.due(now_us, eligible, None):  # type: ignore[arg-type]
            fs.activated(i, now_us)
            first.setdefault(i, now_us)
            looks.append((now_us / 1e6, i))
    assert sorted(first) == [0, 1, 2]
    assert min(first.values()) >= 3_000_000
    assert max(first.values()) - 3_000_000 <= max(fs.period_us[:3]) + 20_000
    assert realized_k(looks, 3) <= free_k_bound(0.3, 0.4)


# ---- the formula -------------------------------------------------------------------------------

def test_the_free_running_missions_rates_imply_k_5():
    t_min, t_max = free_look_intervals_s(5.0, 0.3, 0.4)
    assert t_min == pytest.approx(0.6 / 6.5) and t_max == pytest.approx(1.4 / 3.5)
    assert k_bound(t_min, t_max) == 5 == free_k_bound(0.3, 0.4) == free_k_bound(0.3, 0.4, rate_hz=50.0)
    assert free_k_bound(0.0, 0.0) == 1 and free_k_bound(0.0, 0.1) == 2
    assert k_bound(0.1, 0.2) == 2 and k_bound(0.1, 0.2000001) == 3  # an exact ratio is not rounded up
    assert still_looks_bound(t_min, t_max, 0.0) == 5 and still_looks_bound(t_min, t_max, t_max) == 9
    a = reaction_bound_s(t_min, t_max, 10)
    assert a == pytest.approx(10 * t_min - t_max) and still_looks_bound(t_min, t_max, a * 0.999) == 10
    assert still_looks_bound(t_min, t_max, a * 1.001) == 11
    for bad in ((0.0, 1.0), (0.2, 0.1), (float("nan"), 1.0)):
        with pytest.raises(ParameterError):
            k_bound(*bad)
    with pytest.raises(ParameterError, match="jitter"):
        free_look_intervals_s(5.0, 0.3, 1.0)
    with pytest.raises(ParameterError, match="rate_hz"):  # CI's hypothesis case: 5e-324 * 0.5 underflows to 0
        free_look_intervals_s(5e-324, 0.5, 0.0)


@settings(max_examples=40, deadline=None)
@given(n=st.integers(2, 6), rate_hz=st.sampled_from([1.0, 2.0, 5.0, 10.0]), spread=st.floats(0.0, 0.6),
       jitter=st.floats(0.0, 0.6), seed=st.integers(0, 2**16))
def test_the_simulators_free_schedule_never_exceeds_the_formula(n, rate_hz, spread, jitter, seed):
    looks = free_looks(n, rate_hz, spread, jitter, seed, duration_s=120.0 / rate_hz)
    k = free_k_bound(spread, jitter, rate_hz)
    assert realized_k(looks, n) <= k
    t_min, t_max = free_look_intervals_s(rate_hz, spread, jitter)
    for r in range(n):
        gaps = np.diff([t for t, x in looks if x == r])
        # every interval is the drawn one rounded up to the simulator's 20 ms frame
        assert gaps.min() >= t_min - 1e-6 and gaps.max() < t_max + 0.02 + 1e-6


def test_the_bound_is_reached_and_k_2_is_not_enough_at_the_missions_rates():
    worst = max(realized_k(free_looks(6, 5.0, 0.3, 0.4, seed, 90.0), 6) for seed in range(1, 6))
    # T_min rounds up to 0.1 s on the 20 ms frame, so 4 = ceil(0.4 / 0.1) is what these rates can reach
    assert 3 <= worst <= free_k_bound(0.3, 0.4)
    assert max(realized_k(free_looks(4, 2.0, 0.0, 0.5, seed, 200.0), 4) for seed in range(3)) == free_k_bound(0.0, 0.5)


def _detector_run(looks, n, threshold, reaction_s, crash=None, seed=0):
    """Algorithm 1 of every robot over a free schedule: robot j moves (to a new point) reaction after each
    of its Looks, with reaction drawn in [0, reaction_s]; returns {(observer, suspect): first Look index}."""
    rng = np.random.default_rng(seed)
    moves = {j: np.sort([t + rng.uniform(0.0, reaction_s) for t, x in looks if x == j]) for j in range(n)}
    if crash is not None:  # a crashed vehicle freezes at once (sim_vehicle: world.freeze)
        moves[crash[0]] = moves[crash[0]][moves[crash[0]] < crash[1]]
    records = dict.fromkeys(range(n), fd.EMPTY_RECORD)
    seen_looks = dict.fromkeys(range(n), 0)
    suspicions = {}
    for t, i in looks:
        if crash is not None and i == crash[0] and t >= crash[1]:
            continue
        # robot j's position: the number of its moves so far, on its own line (distinct points)
        pts = np.array([[float(j), float(np.searchsorted(moves[j], t, side="right"))] for j in range(n)])
        records[i], mask = fd.observe(records[i], pts, threshold)
        seen_looks[i] += 1
        for j in np.flatnonzero(mask):
            if j != i:
                suspicions.setdefault((i, int(j)), (t, seen_looks[i]))
    return suspicions


def test_algorithm_1_with_2k_from_the_formula_never_suspects_a_free_running_robot():
    k = free_k_bound(0.3, 0.4)
    t_min, t_max = free_look_intervals_s(5.0, 0.3, 0.4)
    for seed in range(4):
        looks = free_looks(6, 5.0, 0.3, 0.4, seed, 60.0)
        assert _detector_run(looks, 6, suspicion_threshold(k, "async"), reaction_s=t_max, seed=seed) == {}
    assert still_looks_bound(t_min, t_max, t_max) <= suspicion_threshold(k, "async")
    # the extreme schedule the same bounds allow: robot 0 Looks every T_max, robot 1 every T_min (and a
    # third robot for the polygon). The mission's former k = 2 (threshold 4) suspects robot 0; 2k does not.
    extreme = sorted([(0.001 + m * t_max, 0) for m in range(40)] + [(0.002 + m * t_min, 1) for m in range(170)]
                     + [(0.003 + m * 0.2, 2) for m in range(80)])
    assert (1, 0) in _detector_run(extreme, 3, suspicion_threshold(2, "async"), reaction_s=0.0)
    assert _detector_run(extreme, 3, suspicion_threshold(k, "async"), reaction_s=t_max) == {}


def test_a_crash_is_detected_within_2k_plus_1_looks_of_every_observer():
    k = free_k_bound(0.3, 0.4)
    threshold = suspicion_threshold(k, "async")
    looks = free_looks(6, 5.0, 0.3, 0.4, 7, 60.0)
    got = _detector_run(looks, 6, threshold, reaction_s=0.2, crash=(2, 30.0))
    assert {s for _, s in got} == {2} and {o for o, _ in got} == {0, 1, 3, 4, 5}
    for (o, _), (t, _) in got.items():
        after = [x for x, r in looks if r == o and 30.0 <= x <= t]
        assert len(after) <= threshold + 1, (o, len(after))


# ---- the audit's start-up view ---------------------------------------------------------------

def test_realized_k_without_first_intervals_leaves_the_start_spread_out():
    # robot 1 starts late: robot 0 Looks 5 times before its first Look, then they alternate
    looks = [(0.1 * i, 0) for i in range(1, 6)] + [(0.55, 1)]
    looks += [(0.6 + 0.1 * i, i % 2) for i in range(10)]
    looks.sort()
    assert realized_k(looks, 2) == 5 and realized_k(looks, 2, first_intervals=False) <= 2
    live = RealizedK(2, first_intervals=False)
    for t, r in looks:
        live.look(t, r)
    assert live.value() == realized_k(looks, 2, first_intervals=False)
    a = sched.audit(looks, [], [0, 1], {}, assumed_k=2, zero_m=1e-9)
    assert a.realized_k == 5 and a.realized_k_after_start <= 2
    assert a.start_spread == pytest.approx(0.45) and a.look_interval_min == pytest.approx(0.1)


# ---- the mission: k derived, a smaller one refused ---------------------------------------------

MISSION = """
name = "fr"
duration_s = 30
[vehicles]
count = 4
[algorithm]
name = "ft"
[algorithm.params]
d_m = 8.0
eps_r_m = 3.5
{params}
[schedule]
kind = "free"
rate_hz = 5.0
jitter = 0.4
rate_spread = 0.3
{schedule}
"""


def _mission(tmp_path, params="", schedule=""):
    p = tmp_path / "m.toml"
    p.write_text(MISSION.format(params=params, schedule=schedule))
    return load_mission(p)


def test_a_free_mission_without_k_gets_the_bound_and_the_detector_follows(tmp_path):
    m = _mission(tmp_path)
    assert m.schedule.k == 5 and m.params.k == 5 and m.params.suspect_after == 10
    assert _mission(tmp_path, schedule="k = 7").params.k == 7  # above the bound: allowed (conservative)
    shipped = load_mission(ROOT / "missions/free-running.toml")
    assert shipped.schedule.k == free_k_bound(shipped.schedule.rate_spread, shipped.schedule.jitter)
    assert shipped.params.k == shipped.schedule.k


@pytest.mark.parametrize("params, schedule, field", [
    ("", "k = 2", "schedule.k"),
    ("k = 4", "", "algorithm.params.k"),
])
def test_a_k_below_the_bound_is_refused_naming_the_field_and_the_formula(tmp_path, params, schedule, field):
    with pytest.raises(MissionError) as e:
        _mission(tmp_path, params, schedule)
    assert e.value.field == field
    assert "k = 5" in e.value.rule and "ceil(T_max / T_min) = ceil(0.4000 / 0.0923)" in e.value.rule
    assert _mission(tmp_path, params, schedule + "\nallow_unsound_k = true").params.k in (2, 4)


def test_free_running_agents_must_be_told_async(tmp_path):
    with pytest.raises(MissionError) as e:
        _mission(tmp_path, 'model = "ssync"')
    assert e.value.field == "algorithm.params.model"


def test_scheduled_missions_keep_their_k(tmp_path):
    p = tmp_path / "a.toml"
    p.write_text(MISSION.format(params="", schedule="").replace('kind = "free"', 'kind = "async"\nk = 2'))
    assert load_mission(p).params.k == 2


# ---- the run-time monitor --------------------------------------------------------------------

def test_the_monitor_reports_intervals_outside_the_bounds():
    mon = LookRateMonitor(0.1, 0.4)
    assert [mon.look(t) for t in (10.0, 10.1, 10.5, 10.5)] == [None, None, None, None]  # 0.4 is in; a repeat
    v = mon.look(10.95)
    assert v is not None and v.kind == LONG and v.interval_s == pytest.approx(0.45) and v.bound_s == 0.4
    assert "0.450 s" in v.describe() and "above T_max = 0.400 s" in v.describe()
    v = mon.look(11.0)
    assert v is not None and v.kind == SHORT and "below T_min = 0.100 s" in v.describe()
    assert mon.look(11.0995) is None  # within the millisecond clock's tolerance
    assert mon.look(5.0) is None and mon.restarts == 1  # the vehicle's clock restarted
    assert mon.look(5.2) is None
    c = mon.counters()
    assert c["looks"] == 8 and c["rate_violations"] == 2 and c["too_long"] == 1 and c["too_short"] == 1
    assert c["shortest_s"] == pytest.approx(0.05) and c["longest_s"] == pytest.approx(0.45)


def test_the_monitor_checks_the_answer_time_when_asked():
    mon = LookRateMonitor(0.1, 0.4, reaction_max_s=0.4)
    assert mon.answered(1.0, 1.3) is None
    v = mon.answered(2.0, 2.5)
    assert v is not None and v.kind == SLOW_ANSWER and mon.violations == 1
    assert LookRateMonitor(0.1, 0.4).answered(2.0, 9.0) is None  # no reaction bound: measured only
    for kw in ({"t_min_s": 0.0, "t_max_s": 1.0}, {"t_min_s": 0.1, "t_max_s": 0.4, "tolerance_s": 0.2},
               {"t_min_s": 0.1, "t_max_s": 0.4, "reaction_max_s": -1.0}):
        with pytest.raises(ParameterError):
            LookRateMonitor(**kw)


def test_the_monitor_is_quiet_on_the_simulators_free_schedule_at_its_frame_tolerance():
    t_min, t_max = free_look_intervals_s(5.0, 0.3, 0.4)
    looks = free_looks(6, 5.0, 0.3, 0.4, 3, 60.0)
    for r in range(6):
        mon = LookRateMonitor(t_min, t_max, tolerance_s=0.02)
        assert all(mon.look(t) is None for t, x in looks if x == r)
        tighter = LookRateMonitor(t_min * 2, t_max / 2, tolerance_s=0.0)  # bounds a 40 % jitter cannot keep
        assert any(tighter.look(t) is not None for t, x in looks if x == r)


# ---- F_T in the engine under the free schedule -------------------------------------------------

def _ft_run(events, k, crash_t=None):
    from flock_mav.algorithms.ft.params import FTParams
    from flock_mav.lcm.cli import summary_hook
    from flock_mav.lcm.config import CrashFault, EngineConfig
    from flock_mav.lcm.engine import run

    looks = sum(1 for e in events if e.kind == LOOK)
    n = 1 + max(e.robot for e in events)
    crashes = () if crash_t is None else (CrashFault(2, at_time=crash_t),)
    cfg = EngineConfig(algorithm="ft", params=FTParams(d_m=8.0, eps_r_m=3.5, k=k, leader_step_m=0.03), n=n,
                       model="async", k=k, schedule=tuple(events), layout="polygon", spacing_m=8.0,
                       activations=looks, crashes=crashes, separation=False)
    return run(cfg, summary_hook("ft")).summary


def test_ft_with_the_derived_k_under_free_running_looks_in_the_engine():
    k = free_k_bound(0.3, 0.4)
    for seed in (0, 1):
        events = free_running_schedule(6, 5.0, 0.3, 0.4, 60.0, np.random.default_rng(seed), reaction_s=0.05,
                                       move_s=0.15)
        s = _ft_run(events, k, crash_t=30.0)
        ft = s["ft"]
        assert s["realized_k"] <= k
        assert ft["false_suspicions"] == 0 and ft["detections"] == 5 and ft["detections_missed"] == 0
        assert ft["detection_worst_latency"] <= 2 * k + 1 and ft["formed_at_end"]


def test_ft_with_k_2_suspects_a_slow_correct_robot_on_a_schedule_the_missions_rates_allow():
    t_min, t_max = free_look_intervals_s(5.0, 0.3, 0.4)
    events = []
    for r in range(6):  # robot 0 Looks every T_max, the others every T_min just after, each Move at once and short
        step = t_max if r == 0 else t_min
        for m in range(int(20.0 / step)):
            t = 0.0003 * r + m * step
            events += [ScheduleEvent(t, LOOK, r), ScheduleEvent(t + 0.0001, MOVE, r, t + 0.0002, 1.0)]
    events.sort(key=lambda e: (e.t, e.kind != MOVE, e.robot))
    assert _ft_run(events, 2)["ft"]["false_suspicions"] > 0
    assert _ft_run(events, free_k_bound(0.3, 0.4))["ft"]["false_suspicions"] == 0
