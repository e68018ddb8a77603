"""The agent core with telemetry perception, fed real frames: FLOCK_LOOK or its own clock, the
neighbour table from swarm fixes, and the "no news" rule (docs/thesis-notes.md)."""

import numpy as np
import pytest

from flock_mav import algorithms
from flock_mav.agent.core import OWN_CLOCK_STEP_S, AgentConfig, AgentCore
from flock_mav.protocol.dialect import mavlink, parser
from flock_mav.protocol.geodesy import GeoPoint, TangentPlane
from flock_mav.protocol.modes import CopterMode

SYSID = 3
HOME = GeoPoint(-35.363261, 149.165230, 584.0)


def _frame(msg, sysid=SYSID, compid=1):
    enc = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    return parser().parse_buffer(msg.pack(enc))[0]


def _vehicle(t_ms, north=0.0, east=0.0):
    """What the vehicle sends: its HEARTBEAT (armed, GUIDED), HOME_POSITION, LOCAL_POSITION_NED."""
    return [_frame(mavlink.MAVLink_heartbeat_message(2, 3, 128 | 1, int(CopterMode.GUIDED), 4, 3)),
            _frame(mavlink.MAVLink_home_position_message(int(HOME.lat_deg * 1e7), int(HOME.lon_deg * 1e7),
                                                         int(HOME.alt_m * 1000), 0, 0, 0, [1, 0, 0, 0], 0, 0, 0)),
            _frame(mavlink.MAVLink_local_position_ned_message(t_ms, north, east, -10.0, 0, 0, 0))]


def _fix(sysid, t_ms, north, east):
    lat, lon, _ = TangentPlane(HOME).to_global(north, east)
    return _frame(mavlink.MAVLink_global_position_int_message(t_ms, int(round(lat * 1e7)), int(round(lon * 1e7)),
                                                               594000, 10000, 0, 0, 0, 0), sysid=sysid)


def _look(look_id, t_ms):
    return _frame(mavlink.MAVLink_flock_look_message(t_ms, look_id))


class _Recorder:
    name = "recorder"
    oblivious = True

    @staticmethod
    def Params():
        return None

    def __init__(self):
        self.seen = []

    def check(self, *a):
        pass

    def step(self, snapshot, memory, params):
        from flock_mav.algorithms.base import StepResult

        self.seen.append(snapshot)
        return StepResult(snapshot.own + [0.5, 0.0], memory, None)


def _core(alg=None, **cfg):
    alg = alg or _Recorder()
    core = AgentCore(alg, None, AgentConfig(altitude_m=10.0, sysid=SYSID, perception="telemetry", **cfg))
    return core, alg


def _feed(core, msgs):
    out = []
    for m in msgs:
        out.extend(core.receive(m, 0.0))
    return [o for o in out if o.name not in ("HEARTBEAT", "COMMAND_LONG")]


def test_a_look_waits_for_news_of_every_neighbour_then_steps_on_the_fixes_in_the_thesis_frame():
    core, rec = _core(latency_s=0.1)
    _feed(core, _vehicle(1000, north=1.0, east=2.0))
    core.receive_swarm(_fix(5, 900, 10.0, 0.0))
    core.receive_swarm(_fix(7, 900, 0.0, 10.0))
    assert _feed(core, [_look(1, 1000)]) == []  # fixes from before the Look: no news yet
    _feed(core, _vehicle(1100, north=1.0, east=2.0)[2:])
    assert core.receive_swarm(_fix(5, 1000, 10.0, 0.0)) == []  # received 0.1 s after: too soon
    _feed(core, _vehicle(1000 + round(1000 * (0.1 + OWN_CLOCK_STEP_S)), north=1.0, east=2.0)[2:])
    assert core.receive_swarm(_fix(5, 1100, 10.0, 0.0)) == []  # 7 has no news yet
    out = core.receive_swarm(_fix(7, 1100, 0.0, 10.0))
    assert [o.name for o in out][:2] == ["SET_POSITION_TARGET_LOCAL_NED", "FLOCK_AGENT_BELIEF"]
    assert out[0].fields["time_boot_ms"] == 1000  # answers the Look it was asked for
    assert (out[0].fields["x"], out[0].fields["y"]) == pytest.approx((1.0, 2.5))
    snap = rec.seen[0]
    assert np.allclose(snap.own, [2.0, 1.0])
    assert np.allclose(snap.points, [[0.0, 10.0], [2.0, 1.0], [10.0, 0.0]], atol=1e-2)  # sorted, no sysids
    assert core.tstats.looks == 1 and core.tstats.looks_waited == 1


def test_a_resent_look_gets_the_same_answer_and_a_pending_one_is_not_restarted():
    core, rec = _core()
    _feed(core, _vehicle(1000))
    core.receive_swarm(_fix(5, 1000, 10.0, 0.0))
    assert _feed(core, [_look(1, 1000)]) == []
    _feed(core, _vehicle(1000 + round(1000 * OWN_CLOCK_STEP_S))[2:])
    out = core.receive_swarm(_fix(5, 1100, 10.0, 0.0))
    assert out and core.stats.activations == 1
    again = _feed(core, [_look(1, 1000)])
    assert again == out and core.stats.answers_repeated == 1 and core.stats.activations == 1
    _feed(core, [_look(2, 2000)])
    _feed(core, [_look(2, 2000)])  # a resent copy while it waits: still the same Look
    assert core._pending == (2, 2000)


def test_a_silent_neighbour_holds_a_look_back_at_most_silence_s_and_stays_motionless():
    core, rec = _core(silence_s=0.5)
    _feed(core, _vehicle(1000))
    core.receive_swarm(_fix(5, 1000, 10.0, 0.0))
    _feed(core, [_look(1, 1000)])
    _feed(core, _vehicle(1400)[2:])
    assert rec.seen == []
    out = _feed(core, _vehicle(1500)[2:])  # 5 unheard for 0.5 s: silent, kept at its last fix
    assert out and len(rec.seen) == 1 and core.tstats.silent_seen == 1
    assert np.allclose(rec.seen[0].points[1], [0.0, 10.0], atol=1e-2)


def test_own_clock_looks_at_its_rate_of_vehicle_time_with_no_message_of_our_dialect():
    core, rec = _core(look="own-clock", look_rate_hz=2.0)
    t = 1000
    for _ in range(60):  # 3 s of vehicle time at 20 Hz: 1 s listening to the swarm, then 2 s of Looks
        _feed(core, _vehicle(t)[2:] if t > 1000 else _vehicle(t))
        core.receive_swarm(_frame(mavlink.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3), sysid=5, compid=191))
        core.receive_swarm(_fix(5, t, 10.0, 0.0))
        t += 50
    assert 3 <= core.stats.activations <= 4
    assert core.sysid == SYSID and core.stats.snapshots_completed == 0


def test_sensor_perception_ignores_look_messages_and_swarm_fixes():
    alg = algorithms.get("move-right")
    core = AgentCore(alg, alg.Params(), AgentConfig(altitude_m=10.0, sysid=SYSID))
    _feed(core, _vehicle(1000))
    assert _feed(core, [_look(1, 1000)]) == [] and core.receive_swarm(_fix(5, 1000, 1.0, 1.0)) == []
    assert core.stats.activations == 0


def test_telemetry_asks_its_vehicle_for_local_position_ned_at_20_hz_and_its_home_once():
    core, _ = _core()
    cmds = [o for m in _vehicle(1000) for o in core.receive(m, 0.0) if o.name == "COMMAND_LONG"
            and o.fields["param2"] != -1]  # streams turned off: tests/test_agent_core.py
    assert [c.fields["command"] for c in cmds] == [511, 512]
    assert cmds[0].fields["param1"] == 32 and cmds[0].fields["param2"] == pytest.approx(50_000)
    assert cmds[1].fields["param1"] == 242


def test_telemetry_heartbeat_says_active_only_once_the_agent_can_look():
    from flock_mav.agent.core import MAV_STATE_ACTIVE

    core, _ = _core()
    hb = _vehicle(1000)
    statuses = []
    for m in (hb[0], hb[2], hb[1]):  # flying at altitude before its home is known
        statuses += [o.fields["system_status"] for o in core.receive(m, 0.0) if o.name == "HEARTBEAT"]
    assert core.flying and statuses[-1] == MAV_STATE_ACTIVE and MAV_STATE_ACTIVE not in statuses[:-1]


def test_the_obstacle_map_gives_the_nearest_point_of_each_obstacle_within_range():
    plane = TangentPlane(HOME)
    lat, lon, _ = plane.to_global(0.0, 8.0)  # a disc 8 m east of home, radius 3 m
    far_lat, far_lon, _ = plane.to_global(50.0, 0.0)
    obstacles = ({"type": "disc", "lat_deg": lat, "lon_deg": lon, "radius_m": 3.0},
                 {"type": "disc", "lat_deg": far_lat, "lon_deg": far_lon, "radius_m": 1.0})
    core, rec = _core(range_m=10.0, obstacles_latlon=obstacles)
    _feed(core, _vehicle(1000))
    _feed(core, [_look(1, 1000)])
    assert len(rec.seen) == 1
    assert np.allclose(rec.seen[0].obstacle_points, [[5.0, 0.0]], atol=1e-3)  # x east 5; the far one is out


def test_the_agent_command_line_checks_telemetry_options_before_anything_opens():
    import argparse

    from flock_mav.agent.cli import add_arguments, build_core
    from flock_mav.errors import ParameterError

    p = argparse.ArgumentParser()
    add_arguments(p)
    base = ["--connect", "udpout:127.0.0.1:1", "--algorithm", "ft", "--altitude", "10"]
    tel = ["--perception", "telemetry", "--swarm", "x"]
    for extra, name in ((["--perception", "telemetry"], "--swarm"), (["--swarm", "udpin:0.0.0.0:1"], "--swarm"),
                        ([*tel, "--look", "own-clock"], "--look-rate"), ([*tel, "--silence", "0"], "--silence"),
                        ([*tel, "--obstacles-json", "[{}]"], "--obstacles-json")):
        with pytest.raises(ParameterError) as exc:
            build_core(p.parse_args(base + extra))
        assert exc.value.parameter == name
    core = build_core(p.parse_args(base + ["--perception", "telemetry", "--swarm", "udpin:0.0.0.0:1",
                                           "--look", "own-clock", "--look-rate", "5", "--latency-ms", "100"]))
    assert core.telemetry and core.config.look_rate_hz == 5.0 and core.config.latency_s == 0.1


def test_neighbours_local_position_ned_counts_as_a_fix_only_with_a_shared_origin():
    plane = TangentPlane(HOME)
    shared_lat, shared_lon, _ = plane.to_global(-20.0, 0.0)  # the common origin, 20 m south of our home
    local = _frame(mavlink.MAVLink_local_position_ned_message(1000, 30.0, 4.0, -10.0, 0, 0, 0), sysid=5)
    for origin, seen in ((None, 1), (GeoPoint(shared_lat, shared_lon, 584.0), 2)):
        core, rec = _core(shared_origin=origin)
        _feed(core, _vehicle(1000))
        core.receive_swarm(_fix(7, 1000, -5.0, 0.0))
        _feed(core, [_look(1, 1000)])
        _feed(core, _vehicle(1050)[2:])
        core.receive_swarm(local)
        core.receive_swarm(_fix(7, 1050, -5.0, 0.0))
        assert len(rec.seen[0].points) == seen + 1
    assert np.allclose(rec.seen[0].points[2], [4.0, 10.0], atol=1e-3)  # 30 m north of the origin: 10 m of home


def _fix_at(sysid, t_ms, north, east, height_m):
    lat, lon, _ = TangentPlane(HOME).to_global(north, east)
    return _frame(mavlink.MAVLink_global_position_int_message(t_ms, int(round(lat * 1e7)), int(round(lon * 1e7)),
                                                               584000 + round(height_m * 1000),
                                                               round(height_m * 1000), 0, 0, 0, 0), sysid=sysid)


def test_own_clock_looks_begin_once_every_neighbour_heard_is_at_mission_altitude():
    """All robots start together (Algorithm 1 counts from a common start): an agent at altitude does
    not Look while a neighbour it hears is still climbing, or it would see it still for many Looks."""
    core, rec = _core(look="own-clock", look_rate_hz=5.0)
    _feed(core, [_frame(mavlink.MAVLink_local_position_ned_message(950, 0, 0, 0.0, 0, 0, 0))])  # on the ground
    t = 1000
    for k in range(60):  # 3 s at 20 Hz; the neighbour climbs at 4 m/s and is within 1 m of 10 m from k = 45
        core.receive_swarm(_frame(mavlink.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3), sysid=5, compid=191))
        core.receive_swarm(_fix_at(5, t - 50, 10.0, 0.0, min(10.0, 0.2 * k)))
        _feed(core, _vehicle(t)[2:] if k else _vehicle(t))
        if k == 44:
            assert core.stats.activations == 0
        t += 50
    assert 2 <= core.stats.activations <= 3


def test_own_clock_looks_wait_for_every_neighbours_agent_to_be_active_or_start_wait_s():
    core, rec = _core(look="own-clock", look_rate_hz=5.0)
    _feed(core, [_frame(mavlink.MAVLink_local_position_ned_message(950, 0, 0, 0.0, 0, 0, 0))])
    t = 1000
    for k in range(40):  # 2 s: the neighbour hovers at 10 m; its agent is STANDBY for 1 s, then ACTIVE
        status = 3 if k < 20 else 4
        core.receive_swarm(_frame(mavlink.MAVLink_heartbeat_message(18, 8, 0, 0, status, 3), sysid=5, compid=191))
        core.receive_swarm(_fix_at(5, t - 50, 10.0, 0.0, 10.0))
        _feed(core, _vehicle(t)[2:] if k else _vehicle(t))
        if k == 19:
            assert core.stats.activations == 0  # at altitude, but its agent is not flocking yet
        t += 50
    assert 2 <= core.stats.activations <= 4


def test_without_agent_heartbeats_on_the_channel_own_clock_looks_begin_start_wait_s_after_ready():
    from flock_mav.agent.core import START_WAIT_S

    core, rec = _core(look="own-clock", look_rate_hz=5.0)
    _feed(core, [_frame(mavlink.MAVLink_local_position_ned_message(950, 0, 0, 0.0, 0, 0, 0))])  # on the ground
    t = 1000
    while core.stats.activations == 0 and t < 1000 + 2000 * START_WAIT_S:
        core.receive_swarm(_fix_at(5, t - 50, 10.0, 0.0, 10.0))
        _feed(core, _vehicle(t)[2:] if t > 1000 else _vehicle(t))
        t += 50
    assert START_WAIT_S * 1000 <= t - 1000 <= START_WAIT_S * 1000 + 1000


def test_fixes_before_the_vehicle_tells_its_time_are_not_taken_so_no_sender_reads_as_silent():
    """An agent that comes up late hears the swarm before its vehicle: a fix stamped on a clock that has
    not started would look 15 s old at the first Look, its sender silent, and own-clock Looks would
    begin without waiting for it."""
    core, rec = _core(look="own-clock", look_rate_hz=5.0)
    assert core.receive_swarm(_fix_at(5, 14900, 10.0, 0.0, 10.0)) == [] and not core.table.fixes
    _feed(core, _vehicle(15000))
    core.receive_swarm(_fix_at(5, 14950, 10.0, 0.0, 10.0))
    _feed(core, _vehicle(15050)[2:])
    assert core.table.not_started(10.0, 1.0, core.clock_s) == [5]  # its agent's HEARTBEAT not heard yet
    assert core._next_look_ms is None


def _own_clock_flight(look_wait_s, silent_from_ms=None, duration_ms=12000):
    """An own-clock agent at 5 Hz (10 % jitter, 100 ms latency) beside neighbour 5, fixes at 20 Hz, 5 going
    silent at silent_from_ms; its monitor checks the Look intervals the mission derives k from."""
    from flock_mav.schedule.rate_bound import free_look_intervals_s, look_wait_bounds_s, own_clock_look_intervals_s

    shortest, longest = look_wait_bounds_s(0.1, 1.0)
    bounds = own_clock_look_intervals_s(*free_look_intervals_s(5.0, 0.0, 0.1), shortest,
                                        longest if look_wait_s is None else look_wait_s)
    core, rec = _core(look="own-clock", look_rate_hz=5.0, look_jitter=0.1, latency_s=0.1, silence_s=1.0,
                      look_interval_s=bounds, look_tolerance_s=0.001)
    for t in range(1000, 1000 + duration_ms, 50):
        _feed(core, _vehicle(t)[2:] if t > 1000 else _vehicle(t))
        if silent_from_ms is None or t < silent_from_ms:
            core.receive_swarm(_frame(mavlink.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3), sysid=5, compid=191))
            core.receive_swarm(_fix(5, t, 10.0, 0.0))
        core.receive_swarm(_frame(mavlink.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3), sysid=6, compid=191))
        core.receive_swarm(_fix(6, t, 0.0, 10.0))
    return core


def test_own_clock_look_intervals_stay_within_the_bound_k_is_derived_from_even_across_a_silence_wait():
    """T_min = t_min + latency + step, T_max = t_max + step + the longest wait (latency + 2 step +
    silence_s): the core's own timing never leaves them, a neighbour falling silent included."""
    core = _own_clock_flight(None, silent_from_ms=6000)
    assert core.stats.activations > 15 and core.tstats.wait_s_max >= 0.8  # one Look waited for 5 to fall silent
    assert core.stats.look_rate_violations == 0, core.rate_monitor.counters()
    assert core.rate_monitor.shortest_s >= core.rate_monitor.t_min_s - 0.001


def test_a_stated_look_wait_below_a_silence_wait_is_left_there_and_warned():
    """With look_wait_s = 0.3 (a smaller k), the Look that waits for a neighbour to fall silent leaves
    T_max: one LONG violation, noted with the monitor's counters; without the silence, none."""
    assert _own_clock_flight(0.3).stats.look_rate_violations == 0
    core = _own_clock_flight(0.3, silent_from_ms=6000)
    assert core.stats.look_rate_violations == 1
    note = next(n for n in core.notes if n["event"] == "look_rate")
    assert "above T_max" in note["warning"] and note["too_long"] == 1
