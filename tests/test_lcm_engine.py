"""The Look-Compute-Move engine, checked from its own traces: the model's rules hold in every run."""

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from flock_mav.algorithms.base import Report, Snapshot, StepResult
from flock_mav.errors import ParameterError
from flock_mav.lcm import CorruptionFault, CrashFault, EngineConfig, read_trace, run
from flock_mav.lcm.engine import build_snapshot
from flock_mav.obstacles import Disc
from flock_mav.schedule import realized_k


@dataclass(frozen=True)
class ProbeParams:
    step_m: float = 0.05


@dataclass(frozen=True)
class ProbeMemory:
    seen: np.ndarray
    count: int


class Probe:
    """Walks a little in a direction that depends on what it saw; reports its own position."""

    name: ClassVar[str] = "probe"
    oblivious: ClassVar[bool] = False
    Params: ClassVar[type] = ProbeParams

    def check(self, params, n_robots, n_crashes):
        pass

    def initial_memory(self, params):
        return ProbeMemory(np.zeros((0, 2)), 0)

    def step(self, snapshot: Snapshot, memory: ProbeMemory, params: ProbeParams) -> StepResult:
        angle = 0.7 * memory.count + 0.1 * len(memory.seen)
        dest = snapshot.own + params.step_m * np.array([np.cos(angle), np.sin(angle)])
        report = Report(target=snapshot.own, rank_sequence=snapshot.points, leader=snapshot.points[0],
                        values={"count": memory.count})
        return StepResult(dest, ProbeMemory(snapshot.points.copy(), memory.count + 1), report)


def _run(**kw):
    base = {"algorithm": Probe(), "n": 6, "model": "async", "k": 2, "seed": 0, "activations": 400}
    base.update(kw)
    return run(EngineConfig(**base))


def _by_robot(events, kind):
    out = {}
    for e in events:
        if e["event"] == kind:
            out.setdefault(e["robot"], []).append(e)
    return out


@given(
    model=st.sampled_from(["fsync", "ssync", "async"]),
    k=st.integers(1, 3),
    seed=st.integers(0, 5000),
    adversary=st.sampled_from(["random", "slow:1", "pair:0,2", "burst", "long-compute"]),
    crash_at=st.integers(1, 300),
)
def test_model_rules_hold_in_every_run(model, k, seed, adversary, crash_at):
    res = _run(model=model, k=k, seed=seed, adversary=adversary,
               crashes=(CrashFault(3, at_activation=crash_at), CrashFault(5, initial=True)))
    ev = res.events
    looks = [(e["t"], e["robot"]) for e in ev if e["event"] == "look"]
    # the k-bound, recomputed from the trace
    assert realized_k(looks, 6) <= (1 if model == "fsync" else k)
    assert res.summary["realized_k"] == realized_k(looks, 6)
    # Assumption 1: a Move covers at least delta towards its destination, or reaches it
    delta = res.config.delta_m
    for e in ev:
        if e["event"] == "move_start":
            frm, to = np.array(e["from"]), np.array(e["to"])
            assert np.linalg.norm(to - frm) >= min(delta, np.linalg.norm(to - frm)) - 1e-12
    computes = {(e["robot"], e["activation"]): np.array(e["destination"]) for e in ev if e["event"] == "compute"}
    starts = _by_robot(ev, "move_start")
    for r, ss in starts.items():
        for i, s in enumerate(ss, start=1):
            dest = computes.get((r, i))
            if dest is None:
                continue
            frm, to = np.array(s["from"]), np.array(s["to"])
            full = np.linalg.norm(dest - frm)
            assert np.linalg.norm(to - frm) >= min(delta, full) - 1e-9
            # the robot moves on the straight segment towards its destination
            u, w = dest - frm, to - frm
            assert abs(u[0] * w[1] - u[1] * w[0]) <= 1e-9 * max(1.0, full)
    # crashed robots never move again and stay visible where they stopped
    crashes = {e["robot"]: (i, np.array(e["position"])) for i, e in enumerate(ev) if e["event"] == "crash"}
    assert 5 in crashes
    for r, (i_c, p_c) in crashes.items():
        after = ev[i_c + 1:]
        assert not any(e["robot"] == r for e in after if e["event"] in ("look", "move_start", "move_end"))
        for e in after:
            if e["event"] == "look":
                assert np.array_equal(np.array(e["positions"][r]), p_c)
    assert res.summary["assumption1_violations"] == 0


def test_algorithm_sees_only_its_own_frame_and_reports_map_back():
    res = _run(frame_offset_m=500.0, seed=3)
    looks = {(e["robot"], e["activation"]): e for e in res.events if e["event"] == "look"}
    checked = 0
    for e in res.events:
        if e["event"] != "compute":
            continue
        look = looks[(e["robot"], e["activation"])]
        # target = the robot's own position in its frame; mapped back it is its true position
        assert np.allclose(e["report"]["target"], look["positions"][e["robot"]], atol=1e-9)
        # rank_sequence = every point seen, mapped back to robot ids: everyone, once
        assert sorted(e["report"]["rank_sequence"]) == list(range(6))
        checked += 1
    assert checked > 300
    offsets = np.array([e for e in res.events if e["event"] == "header"][0]["frame_offsets"])
    assert np.abs(offsets).max() > 100  # the frames really differ


def test_snapshot_order_reveals_no_identity():
    rng = np.random.default_rng(5)
    pts = rng.uniform(-10, 10, size=(9, 2))
    off = np.array([3.25, -7.5])
    for observer in range(9):
        snap, order = build_snapshot(pts, observer, off)
        perm = rng.permutation(9)  # relabel the robots: new id i is old id perm[i]
        snap2, order2 = build_snapshot(pts[perm], int(np.flatnonzero(perm == observer)[0]), off)
        assert np.array_equal(snap.points, snap2.points) and np.array_equal(snap.own, snap2.own)
        assert np.array_equal(perm[order2], order)
        assert np.allclose(snap.points + off, pts[order], atol=0)


def test_sensing_range_hides_far_robots_and_obstacles():
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [5.0, 0.0]])
    snap, order = build_snapshot(pts, 0, np.zeros(2), sensing_range_m=2.0,
                                 obstacles=(Disc((1.5, 1.5), 0.5), Disc((9.0, 0.0), 1.0)))
    assert sorted(order.tolist()) == [0, 1]
    assert len(snap.obstacle_points) == 1
    assert np.allclose(np.linalg.norm(snap.obstacle_points[0] - np.array([1.5, 1.5])), 0.5)


def test_async_robots_are_seen_mid_move_and_moves_can_stop_early():
    res = _run(model="async", n=5, seed=11, activations=1500, stop_probability=0.5)
    moves = _by_robot(res.events, "move_start")
    mid = 0
    for e in res.events:
        if e["event"] != "look":
            continue
        for r, ms in moves.items():
            for m in ms:
                if m["t"] < e["t"] < m["t_end"]:
                    p, a, b = np.array(e["positions"][r]), np.array(m["from"]), np.array(m["to"])
                    # seen strictly between the Move's ends, on its segment
                    s = np.dot(p - a, b - a) / np.dot(b - a, b - a)
                    assert 0.0 < s < 1.0 and np.linalg.norm(a + s * (b - a) - p) < 1e-9
                    mid += 1
    assert mid > 50
    assert res.summary["early_stops"] > 100


def test_crash_mid_move_freezes_the_robot_where_it_is():
    res = _run(model="async", n=4, seed=2, activations=300, crashes=(CrashFault(1, at_time=20.0),))
    crash = [e for e in res.events if e["event"] == "crash"][0]
    assert crash["t"] == 20.0
    assert np.array_equal(res.positions[1], np.array(crash["position"]))


def test_memory_corruption_only_while_waiting_and_only_before_gst():
    res = _run(model="async", n=5, seed=4, activations=800,
               corruptions=(CorruptionFault(case=4, start_t=10.0, gst_t=60.0, robots=(0, 2)),))
    state = {}
    seen = 0
    for e in res.events:
        kind = e["event"]
        if kind == "look":
            state[e["robot"]] = "looked"
        elif kind == "move_start":
            state[e["robot"]] = "moving"
        elif kind == "move_end":
            state[e["robot"]] = "waiting"
        elif kind == "corrupt":
            seen += 1
            assert e["robot"] in (0, 2) and 10.0 <= e["t"] < 60.0
            assert state.get(e["robot"], "waiting") == "waiting"
    assert seen > 5


def test_runs_are_deterministic_and_replayable(tmp_path):
    path = tmp_path / "t.jsonl"
    a = _run(seed=9, trace=str(path), crashes=(CrashFault(2, at_activation=100),))
    b = _run(seed=9, crashes=(CrashFault(2, at_activation=100),))
    strip = ("wall_s", "us_per_activation")
    assert {k: v for k, v in a.summary.items() if k not in strip} == {
        k: v for k, v in b.summary.items() if k not in strip}
    from flock_mav.schedule import load_schedule

    replay = _run(seed=9, schedule=tuple(load_schedule(path)), crashes=(CrashFault(2, at_activation=100),))
    assert np.array_equal(replay.positions, a.positions)
    events = list(read_trace(path))
    assert events[0]["event"] == "header" and events[-1]["event"] == "summary"


def test_trace_survives_a_cut_short_last_line(tmp_path):
    path = tmp_path / "t.jsonl"
    _run(trace=str(path), activations=50)
    text = path.read_text()
    path.write_text(text[: len(text) - 25])  # the run was killed mid-line
    events = list(read_trace(path))
    assert events[0]["event"] == "header" and len(events) == text.count("\n") - 1


def test_bad_configuration_names_the_parameter():
    with pytest.raises(ParameterError, match="model"):
        EngineConfig(model="csync")
    with pytest.raises(ParameterError, match="k"):
        EngineConfig(k=0)
    with pytest.raises(ParameterError, match="crash.robot"):
        EngineConfig(n=3, crashes=(CrashFault(3, initial=True),))
    with pytest.raises(ParameterError, match="corruption.case"):
        CorruptionFault(case=5, start_t=0, gst_t=1)
    with pytest.raises(ParameterError, match="start"):
        EngineConfig(n=3, start=np.zeros((2, 2)))


def _k_by_definition(looks, n, first_intervals):
    """Definition 8 counted directly: the most Looks of j in one interval (L_i^m, L_i^(m+1)] of i."""
    times = [sorted({t for t, r in looks if r == i}) for i in range(n)]
    worst = 0
    for i in range(n):
        prev = float("-inf")
        for m, cur in enumerate(times[i]):
            if m or first_intervals:
                for j in range(n):
                    if j != i:
                        worst = max(worst, sum(prev < t <= cur for t in times[j]))
            prev = cur
    return worst


@given(
    steps=st.lists(st.tuples(st.booleans(), st.integers(0, 4)), max_size=40),
    first_intervals=st.booleans(),
)
def test_realized_k_polled_look_by_look_is_definition_8(steps, first_intervals):
    from flock_mav.schedule import RealizedK

    tracker, looks, t = RealizedK(5, first_intervals), [], 0.0
    for advance, robot in steps:
        t += 1.0 if advance else 0.0  # same instant: one group of Looks
        tracker.look(t, robot)
        looks.append((t, robot))
        assert tracker.value() == _k_by_definition(looks, 5, first_intervals)


class _Recorder(Probe):
    """Probe that also keeps every snapshot it was given, as bytes (layout included)."""

    def __init__(self):
        self.seen: list[tuple] = []

    def step(self, snapshot, memory, params):
        p = snapshot.points
        self.seen.append((p.shape, p.dtype.str, p.flags.c_contiguous, p.tobytes(), snapshot.own.tobytes()))
        return super().step(snapshot, memory, params)


@pytest.mark.parametrize("offset_m", [100.0, 0.0])
def test_frame_change_by_complex_numbers_gives_the_same_snapshots(monkeypatch, offset_m):
    from flock_mav.lcm import engine

    n = engine.COMPLEX_FRAME_N
    runs = []
    for threshold in (n, n + 1):  # the complex path, then the plain subtraction
        monkeypatch.setattr(engine, "COMPLEX_FRAME_N", threshold)
        alg = _Recorder()
        res = _run(algorithm=alg, n=n, activations=600, frame_offset_m=offset_m, keep_events=False,
                   separation=False)
        runs.append((alg.seen, res.positions.tobytes()))
    assert len(runs[0][0]) > 500
    assert runs[0] == runs[1]
