"""The onboard agent's sans-IO core, fed real MAVLink frames of our dialect (encoded, then decoded)."""

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import pytest

from flock_mav import algorithms
from flock_mav.agent.core import (
    AUTOPILOT_STREAMS,
    MAV_CMD_SET_MESSAGE_INTERVAL,
    MAV_FRAME_LOCAL_NED,
    MAV_STATE_ACTIVE,
    MAV_STATE_STANDBY,
    POSITION_ONLY_TYPE_MASK,
    STREAM_DEFAULT,
    STREAM_OFF,
    AgentConfig,
    AgentCore,
    memory_digest,
)
from flock_mav.algorithms.base import Report, StepResult
from flock_mav.protocol.dialect import mavlink, parser
from flock_mav.protocol.modes import CopterMode
from flock_mav.protocol.snapshot import ENTRIES_PER_PART, WireSnapshot, split

SYSID = 3


def _frames(*msgs, sysid=SYSID, compid=1):
    enc = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    dec = parser()
    out = []
    for m in msgs:
        out.extend(dec.parse_buffer(m.pack(enc)) or [])
    return out


def _heartbeat(armed=True, mode=CopterMode.GUIDED, sysid=SYSID):
    return _frames(mavlink.MAVLink_heartbeat_message(2, 3, 128 * armed | 1, int(mode), 4, 3), sysid=sysid)[0]


def _local(z):
    return _frames(mavlink.MAVLink_local_position_ned_message(1000, 0, 0, z, 0, 0, 0))[0]


def _origin():
    return _frames(mavlink.MAVLink_gps_global_origin_message(int(35e7), int(139e7), 0, 0))[0]


def _snapshot_parts(sid, own, robots, obstacles=None):
    obstacles = np.zeros((0, 3)) if obstacles is None else obstacles
    recs = split(WireSnapshot(sid, 5000 + sid, np.asarray(own, float), np.asarray(robots, float), obstacles))
    msgs = []
    for r in recs:
        msgs.append(mavlink.MAVLink_flock_snapshot_message(
            int(r["time_boot_ms"]), int(r["snapshot_id"]), float(r["own_x"]), float(r["own_y"]), float(r["own_z"]),
            int(r["robot_count"]), int(r["obstacle_count"]), int(r["part_index"]), int(r["part_count"]),
            int(r["count"]), r["x"].tolist(), r["y"].tolist(), r["z"].tolist()))
    return _frames(*msgs)


def _streams_off(o):
    return o.name == "COMMAND_LONG" and o.fields["command"] == MAV_CMD_SET_MESSAGE_INTERVAL and \
        o.fields["param2"] == STREAM_OFF


def _sent(core, msg, now):
    """What the core answers to `msg`, its HEARTBEATs and stream requests left out (tested on their own)."""
    return [o for o in core.receive(msg, now) if o.name != "HEARTBEAT" and not _streams_off(o)]


def _flying_core(name="move-right", params=None, **cfg):
    alg = algorithms.get(name) if isinstance(name, str) else name
    core = AgentCore(alg, params or alg.Params(), AgentConfig(altitude_m=10.0, **cfg))
    for m in (_heartbeat(), _local(-10.0), _origin()):
        core.receive(m, 0.0)
    return core


def test_the_agent_turns_off_the_streams_it_does_not_read_when_it_hears_its_vehicle_and_again_after_a_loss():
    alg = algorithms.get("move-right")
    core = AgentCore(alg, alg.Params(), AgentConfig(altitude_m=10.0))
    first = [o for o in core.receive(_heartbeat(), 0.0) if _streams_off(o)]
    off = {int(o.fields["param1"]) for o in first}
    names = {mavlink.mavlink_map[i].msgname for i in off}
    assert names == set(AUTOPILOT_STREAMS) and "LOCAL_POSITION_NED" not in names  # read: its altitude
    assert all(o.fields["target_system"] == SYSID for o in first)
    assert not [o for o in core.receive(_local(-10.0), 0.5) if _streams_off(o)]  # once per link up
    core.tick(10.0)  # nothing heard for 9.5 s: the link is lost
    assert len([o for o in core.receive(_heartbeat(), 10.5) if _streams_off(o)]) == len(first)
    tele = AgentCore(alg, alg.Params(), AgentConfig(altitude_m=10.0, perception="telemetry"))
    kept = {mavlink.mavlink_map[int(o.fields["param1"])].msgname
            for o in tele.receive(_heartbeat(), 0.0) if _streams_off(o)}
    assert kept == set(AUTOPILOT_STREAMS) - {"GLOBAL_POSITION_INT"}  # telemetry reads it (its clock)


def test_at_exit_the_agent_puts_back_at_their_default_rates_the_streams_it_changed():
    alg = algorithms.get("move-right")
    core = AgentCore(alg, alg.Params(), AgentConfig(altitude_m=10.0))
    assert core.streams_restored() == []  # it never heard its vehicle: it changed nothing
    off = {int(o.fields["param1"]) for o in core.receive(_heartbeat(), 0.0) if _streams_off(o)}
    back = core.streams_restored()
    assert {int(o.fields["param1"]) for o in back} == off
    assert all(o.fields["command"] == MAV_CMD_SET_MESSAGE_INTERVAL and o.fields["param2"] == STREAM_DEFAULT
               and o.fields["target_system"] == SYSID for o in back)
    tele = AgentCore(alg, alg.Params(), AgentConfig(altitude_m=10.0, perception="telemetry"))
    for m in (_heartbeat(), _local(-10.0), _origin()):
        tele.receive(m, 0.0)
    names = {mavlink.mavlink_map[int(o.fields["param1"])].msgname for o in tele.streams_restored()}
    assert "GLOBAL_POSITION_INT" not in names  # it reads it: never turned off
    assert "LOCAL_POSITION_NED" in names  # it asked its own position at 20 Hz: that goes back too


def test_no_setpoint_until_armed_guided_and_at_altitude():
    alg = algorithms.get("move-right")
    core = AgentCore(alg, alg.Params(), AgentConfig(altitude_m=10.0))
    parts = _snapshot_parts(1, [0, 0, -10], [[5, 0, -10]])
    assert _sent(core, _heartbeat(armed=True, mode=CopterMode.LOITER), 0.0) == []
    assert _sent(core, _local(-10.0), 0.0) == []
    assert _sent(core, parts[0], 0.0) == []  # not in GUIDED: the activation is ignored
    assert core.stats.snapshots_ignored == 1
    assert core.tick(0.1)[0].fields["system_status"] == MAV_STATE_STANDBY
    _sent(core, _heartbeat(), 0.2)
    _sent(core, _local(-4.0), 0.2)  # still climbing
    assert _sent(core, _snapshot_parts(2, [0, 0, -4], [[5, 0, -4]])[0], 0.3) == []
    _sent(core, _local(-9.6), 0.4)
    out = _sent(core, _snapshot_parts(3, [0, 0, -9.6], [[5, 0, -9.6]])[0], 0.5)
    assert [o.name for o in out][0] == "SET_POSITION_TARGET_LOCAL_NED"
    assert core.tick(0.6)[0].fields["system_status"] == MAV_STATE_ACTIVE


def test_setpoint_is_the_algorithms_destination_in_local_ned():
    core = _flying_core(params=algorithms.get("move-right").Params(step_m=0.5))
    out = _sent(core, _snapshot_parts(1, [1.0, 2.0, -10], [[6, 2, -10], [1, 9, -10]])[0], 1.0)
    sp = out[0].fields
    # move-right is +0.5 m on the thesis x axis = east; NED keeps north, east + 0.5, z = -altitude
    assert sp["coordinate_frame"] == MAV_FRAME_LOCAL_NED and sp["type_mask"] == POSITION_ONLY_TYPE_MASK
    assert (sp["x"], sp["y"], sp["z"]) == pytest.approx((1.0, 2.5, -10.0))
    assert sp["target_system"] == SYSID and sp["target_component"] == 1
    belief = out[1].fields
    assert out[1].name == "FLOCK_AGENT_BELIEF" and belief["activation_count"] == 1
    assert (belief["destination_x"], belief["destination_y"]) == pytest.approx((1.0, 2.5))


@dataclass(frozen=True)
class _P:
    pass


class _Recorder:
    """Remembers the snapshots it was given; reports everyone as a rank sequence."""

    name: ClassVar[str] = "recorder"
    oblivious: ClassVar[bool] = False
    Params: ClassVar[type] = _P

    def __init__(self):
        self.seen = []

    def check(self, params, n, c):
        pass

    def initial_memory(self, params):
        return 0

    def step(self, snapshot, memory, params):
        self.seen.append(snapshot)
        seq = snapshot.points[np.argsort(-snapshot.points[:, 1], kind="stable")]
        report = Report(rank_sequence=seq, leader=seq[0], suspected=snapshot.points[:1], target=snapshot.own)
        return StepResult(snapshot.own + [0.1, 0.0], memory + 1, report)


def test_snapshot_in_thesis_frame_with_own_position_and_no_identity():
    rec = _Recorder()
    core = _flying_core(rec, _P())
    robots = [[10.0, -3.0, -10], [-2.0, 4.0, -10], [7.0, 7.0, -10]]
    out = _sent(core, _snapshot_parts(1, [1.0, 2.0, -10], robots)[0], 1.0)
    snap = rec.seen[0]
    assert np.allclose(snap.own, [2.0, 1.0])  # north 1, east 2 -> x east 2, y north 1
    expected = np.array([[-3.0, 10.0], [4.0, -2.0], [7.0, 7.0], [2.0, 1.0]])
    expected = expected[np.lexsort((expected[:, 1], expected[:, 0]))]
    assert np.allclose(snap.points, expected)
    # the same set in another wire order gives the same snapshot
    core2 = _flying_core(rec2 := _Recorder(), _P())
    _sent(core2, _snapshot_parts(1, [1.0, 2.0, -10], robots[::-1])[0], 1.0)
    assert np.array_equal(rec2.seen[0].points, snap.points)
    belief = out[1].fields
    assert belief["robot_count"] == 4 and belief["suspected_count"] == 1
    assert out[2].name == "FLOCK_AGENT_SUSPECTED" and out[2].fields["count"] == 1


def test_partial_or_malformed_snapshots_are_dropped_and_counted_never_acted_on():
    core = _flying_core()
    many = [[float(i), 0.0, -10.0] for i in range(1, ENTRIES_PER_PART + 5)]
    parts = _snapshot_parts(1, [0, 0, -10], many)
    assert len(parts) == 2
    assert _sent(core, parts[0], 1.0) == []  # half a snapshot: nothing yet
    nxt = _snapshot_parts(2, [0, 0, -10], many)
    assert _sent(core, nxt[0], 1.1) == []  # snapshot 1 never completes: dropped
    out = _sent(core, nxt[1], 1.2)
    assert out and core.assembler.dropped == 1 and core.stats.activations == 1
    bad = _snapshot_parts(3, [0, 0, -10], [[1, 1, -10]])[0]
    bad.count = 7  # says 7 entries, carries 1
    assert _sent(core, bad, 1.3) == [] and core.assembler.malformed == 1
    assert core.stats.setpoints == 1


def test_a_resent_snapshot_gets_the_same_answer_again_and_is_no_new_activation():
    core = _flying_core()
    parts = _snapshot_parts(1, [0, 0, -10], [[1, 0, -10], [0, 2, -10]])
    first = _sent(core, parts[0], 1.0)
    again = _sent(core, parts[0], 1.3)  # the simulator did not get our answer and sent it again
    assert [o.name for o in again] == [o.name for o in first] and again[0].fields == first[0].fields
    assert core.stats.activations == 1 and core.stats.answers_repeated == 1
    assert core.assembler.malformed == 0
    core.tick(10.0)  # nothing heard for long: the link is lost and the agent holds
    assert _sent(core, parts[0], 10.1) == [] and core.stats.answers_repeated == 1  # no setpoint while holding


def test_a_snapshot_ignored_while_not_flying_is_used_when_resent_after_takeoff():
    core = _flying_core()
    _sent(core, _heartbeat(armed=False), 1.0)
    parts = _snapshot_parts(1, [0, 0, -10], [[1, 0, -10]])
    assert _sent(core, parts[0], 1.1) == [] and core.stats.snapshots_ignored == 1
    assert _sent(core, parts[0], 1.15) == [] and core.stats.snapshots_ignored == 1  # resent: one snapshot still
    assert core.stats.snapshots_completed == 1
    _sent(core, _heartbeat(), 1.2)
    out = _sent(core, parts[0], 1.3)
    assert out and out[0].name == "SET_POSITION_TARGET_LOCAL_NED" and core.stats.activations == 1


def test_other_systems_are_ignored_and_link_loss_holds():
    core = _flying_core()
    assert _sent(core, _heartbeat(armed=False, sysid=7), 1.0) == []
    assert core.flying
    core.tick(2.0)
    core.tick(5.0)  # nothing heard for 5 s > 3 s: hold
    assert not core.link_up and not core.flying and core.stats.link_losses == 1
    assert _sent(core, _snapshot_parts(1, [0, 0, -10], [[1, 0, -10]])[0], 5.1) == []
    _sent(core, _heartbeat(), 5.2)
    assert core.link_up and core.flying


def test_memory_corruption_fault_applies_only_inside_its_window():
    rec = _Recorder()
    core = _flying_core(rec, _P())
    fault = _frames(mavlink.MAVLink_flock_agent_fault_message(6000, 7000, 42, 0.0, SYSID, 0, 1, 3))[0]
    _sent(core, fault, 1.0)
    _sent(core, _snapshot_parts(1, [0, 0, -10], [[1, 0, -10]])[0], 1.0)  # t = 5001 ms: before
    assert core.memory == 1 and core.stats.corruptions == 0
    _sent(core, _snapshot_parts(1500, [0, 0, -10], [[1, 0, -10]])[0], 1.0)  # t = 6500 ms: inside
    assert core.stats.corruptions == 1 and core.memory == 0  # case 3 sets counters equal (to 0)
    _sent(core, _snapshot_parts(2500, [0, 0, -10], [[1, 0, -10]])[0], 1.0)  # t = 7500 ms: after t_GST
    assert core.stats.corruptions == 1 and core.memory == 1


def test_memory_digest_tells_memories_apart():
    assert memory_digest(None) == 0
    a = (np.array([[1.0, 2.0]]), 3)
    assert memory_digest(a) == memory_digest((np.array([[1.0, 2.0]]), 3))
    assert memory_digest(a) != memory_digest((np.array([[1.0, 2.5]]), 3))


def test_heartbeat_when_activity_changes_and_at_one_hertz_of_the_vehicles_clock():
    alg = algorithms.get("move-right")
    core = AgentCore(alg, alg.Params(), AgentConfig(altitude_m=10.0))
    assert [o.name for o in core.receive(_heartbeat(), 0.0) if not _streams_off(o)] == []
    hb = [o for o in core.receive(_local(-10.0), 0.0) if o.name == "HEARTBEAT"]
    assert hb and hb[0].fields["system_status"] == MAV_STATE_ACTIVE  # just became able to flock
    times = _frames(*(mavlink.MAVLink_system_time_message(0, t) for t in (400, 900, 1100, 1600, 2150)))
    beats = [any(o.name == "HEARTBEAT" for o in core.receive(m, 0.0)) for m in times]
    assert beats == [False, False, True, False, True]


def test_look_intervals_outside_the_bound_the_k_came_from_are_counted_and_told():
    """Free-running agents: k (Algorithm 1's threshold) comes from [T_min, T_max] of the Look intervals
    (docs/thesis-notes.md); the agent checks its own Looks against it, on its vehicle's clock."""
    core = _flying_core(look_interval_s=(0.18, 0.22), look_tolerance_s=0.02)
    for sid, t_ms in enumerate([1000, 1200, 1420, 1500, 1900, 2100], start=1):
        recs = split(WireSnapshot(sid, t_ms, np.array([0.0, 0.0, -10.0]), np.array([[1.0, 0.0, -10.0]]),
                                  np.zeros((0, 3))))
        msgs = [mavlink.MAVLink_flock_snapshot_message(
            int(r["time_boot_ms"]), int(r["snapshot_id"]), float(r["own_x"]), float(r["own_y"]), float(r["own_z"]),
            int(r["robot_count"]), int(r["obstacle_count"]), int(r["part_index"]), int(r["part_count"]),
            int(r["count"]), r["x"].tolist(), r["y"].tolist(), r["z"].tolist()) for r in recs]
        for f in _frames(*msgs):
            _sent(core, f, t_ms / 1000)
    assert core.stats.activations == 6
    warnings = [n for n in core.notes if n["event"] == "look_rate"]
    assert core.stats.look_rate_violations == 2 == len(warnings)  # 1420 is within the 20 ms tolerance
    assert "0.080 s" in warnings[0]["warning"] and "below T_min" in warnings[0]["warning"]
    assert "0.400 s" in warnings[1]["warning"] and "above T_max" in warnings[1]["warning"]
    assert warnings[1]["too_short"] == 1 and warnings[1]["too_long"] == 1
    assert _flying_core().rate_monitor is None  # no bound given: nothing checked


def _digest_fed_piece_by_piece(memory):
    """memory_digest as it was first written (one blake2b update per piece): the digest must not change."""
    import hashlib

    def feed(h, value):
        if isinstance(value, np.ndarray):
            h.update(str(value.shape).encode())
            h.update(np.ascontiguousarray(value).tobytes())
        elif hasattr(value, "__dataclass_fields__"):
            for name in value.__dataclass_fields__:
                h.update(name.encode())
                feed(h, getattr(value, name))
        elif isinstance(value, tuple | list):
            for x in value:
                feed(h, x)
        else:
            h.update(repr(value).encode())

    h = hashlib.blake2b(digest_size=8)
    feed(h, memory)
    return int.from_bytes(h.digest(), "little")


def test_memory_digest_is_the_piece_by_piece_digest_for_ft_memories_and_odd_arrays():
    @dataclass
    class Inner:
        a: np.ndarray
        b: object

    rng = np.random.default_rng(5)
    m = rng.normal(size=(4, 3))
    odd = [m.T, m[::2], np.asfortranarray(m), np.float64(2.5), np.array(3.0), np.zeros((0, 2)), m[:, 1],
           np.arange(6, dtype=np.int32).reshape(2, 3)[:, ::-1]]
    cases = [Inner(a, [None, 1, (2.0, a)]) for a in odd] + [tuple(odd), [Inner(m, Inner(m.T, "x"))]]
    ft = algorithms.get("ft")
    cases.append(ft.initial_memory(ft.Params()))
    for memory in cases:
        assert memory_digest(memory) == _digest_fed_piece_by_piece(memory)


class _BadReport(_Recorder):
    """A plugin that breaks Report's shapes: a leader of three numbers."""

    def step(self, snapshot, memory, params):
        return StepResult(snapshot.own + [0.1, 0.0], memory + 1, Report(leader=np.array([1.0, 2.0, 3.0])))


def test_a_report_of_the_wrong_shape_is_an_algorithm_fault_that_holds_not_the_agents_end():
    core = _flying_core(_BadReport(), _P())
    out = _sent(core, _snapshot_parts(1, [1.0, 2.0, -10], [[6, 2, -10]])[0], 1.0)
    assert out == [] and core.stats.step_errors == 1 and core.stats.activations == 0
