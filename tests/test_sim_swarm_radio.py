"""The simulator's swarm radio (telemetry perception): in-process on recording endpoints, then over
real UDP to a pymavlink client; and a companion link with our dialect switched off."""

import json
import math

import numpy as np
import pytest

from flock_mav.protocol import codec
from flock_mav.protocol.dialect import mavlink, parser
from flock_mav.protocol.geodesy import GeoPoint, TangentPlane
from flock_mav.protocol.identity import sysid
from sim_vehicle.config import Perception, world_from_mapping
from sim_vehicle.faults import DialectOff, frame_msg_id
from sim_vehicle.state import FleetState
from sim_vehicle.swarm_radio import SwarmRadio
from sim_vehicle.telemetry import TelemetryBuilder
from sim_vehicle.testing import SimProcess

ORIGIN = GeoPoint(-35.363261, 149.165230, 584.0)
FRAME_US = 20_000


class _Endpoint:
    """Keeps what reaches it: (sim time, decoded message)."""

    def __init__(self):
        self.got = []
        self.port = 0
        self.tap = None
        self._p = parser()

    def send(self, kind, frame, now_us):
        for m in self._p.parse_buffer(frame) or []:
            self.got.append((now_us, m))

    def deliver(self, datagram, now_us):
        return [datagram]

    def poll(self, now_us):
        return []

    def open_for(self, kind):
        return True


def _radio(starts_ne, seed=0, **perception):
    n = len(starts_ne)
    fleet = FleetState(n, np.asarray(starts_ne, dtype=float))
    fleet.alt_m[:] = 10.0
    sysids = np.array([sysid(i) for i in range(n)])
    builder = TelemetryBuilder(fleet, TangentPlane(ORIGIN), sysids, 0)
    eps = [_Endpoint() for _ in range(n)]
    clock = {"us": 0}
    radio = SwarmRadio(Perception(source="telemetry", **perception), fleet, sysids, builder, eps,
                       np.random.default_rng(seed), lambda: clock["us"])
    return radio, fleet, eps, clock


def _run(radio, clock, seconds):
    for _ in range(round(seconds * 1e6 / FRAME_US)):
        clock["us"] += FRAME_US
        radio.step(clock["us"])


def test_every_vehicle_hears_every_other_at_the_rate_from_its_own_sysid_never_itself():
    radio, fleet, eps, clock = _radio([(0, 0), (5, 0), (0, 5)], rate_hz=10.0)
    _run(radio, clock, 10.0)
    for i, ep in enumerate(eps):
        senders = [m.get_srcSystem() for _, m in ep.got]
        assert {m.get_type() for _, m in ep.got} == {"GLOBAL_POSITION_INT"}
        assert sysid(i) not in senders
        for j in range(3):
            if j != i:
                assert 99 <= senders.count(sysid(j)) <= 101  # 10 Hz for 10 s
    lat, lon, _ = TangentPlane(ORIGIN).to_global(5.0, 0.0)
    fix = next(m for _, m in eps[0].got if m.get_srcSystem() == 2)
    assert (fix.lat, fix.lon, fix.relative_alt) == (round(lat * 1e7), round(lon * 1e7), 10000)


def test_latency_loss_and_range_are_the_missions_and_loss_is_seeded():
    radio, fleet, eps, clock = _radio([(0, 0), (5, 0), (30, 0)], rate_hz=10.0, latency_ms=100.0, loss=0.1,
                                      range_m=10.0)
    _run(radio, clock, 100.0)
    got = eps[0].got
    assert {m.get_srcSystem() for _, m in got} == {2}  # vehicle 2 is 30 m away, beyond range
    lags_us = {t - m.time_boot_ms * 1000 for t, m in got}
    assert lags_us <= set(range(100_000, 100_000 + FRAME_US + 1000, 1000))  # 100 ms, released at a frame
    share = len(got) / 1000
    assert 0.86 <= share <= 0.94  # 10 % of 1000 copies lost
    again = _radio([(0, 0), (5, 0), (30, 0)], rate_hz=10.0, latency_ms=100.0, loss=0.1, range_m=10.0)
    _run(again[0], again[3], 100.0)
    assert [m.time_boot_ms for _, m in again[2][0].got] == [m.time_boot_ms for _, m in got]


def test_a_crashed_vehicle_stops_broadcasting_and_hearing():
    radio, fleet, eps, clock = _radio([(0, 0), (5, 0), (0, 5)], rate_hz=10.0)
    _run(radio, clock, 1.0)
    fleet.crashed[1] = True
    radio.crash(1)
    heard = len(eps[1].got)
    t_crash = clock["us"]
    _run(radio, clock, 2.0)
    assert len(eps[1].got) == heard
    assert all(m.time_boot_ms * 1000 <= t_crash for t, m in eps[0].got if m.get_srcSystem() == 2)
    assert any(t > t_crash for t, m in eps[0].got if m.get_srcSystem() == 3)


class _Sink:
    def __init__(self):
        self.datagrams = []

    def send(self, kind, frame, now_us):
        self.datagrams.append(frame)


def test_dialect_off_drops_our_messages_and_keeps_every_other_frame_of_a_datagram():
    ch = codec.Channel(1, 1)
    hb = ch.pack("HEARTBEAT", type=2, autopilot=3, base_mode=0, custom_mode=4, system_status=4, mavlink_version=3)
    look = ch.pack("FLOCK_LOOK", time_boot_ms=5, look_id=1)
    pos = ch.pack("LOCAL_POSITION_NED", time_boot_ms=5, x=1.0)
    sink = _Sink()
    off = DialectOff(sink)
    off.send(0, hb + look + pos, 0)
    off.send(0, look, 0)
    assert sink.datagrams == [hb + pos] and off.dropped == 2
    assert frame_msg_id(look) == mavlink.MAVLINK_MSG_ID_FLOCK_LOOK


def test_perception_table_of_a_world_file_is_validated_naming_its_field():
    cfg = world_from_mapping({"perception": {"source": "telemetry", "loss": 0.1, "latency_ms": 100,
                                             "range_m": "inf"}})
    assert cfg.perception.telemetry and cfg.perception.loss == 0.1 and math.isinf(cfg.perception.range_m)
    for bad, field in (({"source": "radar"}, "perception.source"), ({"loss": 1.0}, "perception.loss"),
                       ({"latency_ms": -1}, "perception.latency_ms"), ({"look": "now"}, "perception.look"),
                       ({"rate_hz": 0}, "perception.rate_hz"), ({"dialect": 1}, "perception.dialect"),
                       ({"colour": 1}, "perception.colour")):
        with pytest.raises(Exception) as exc:
            world_from_mapping({"perception": bad})
        assert field in str(exc.value)


def test_fixes_reach_a_pymavlink_client_of_the_swarm_port_over_udp(tmp_path):
    from pymavlink import mavutil

    world = tmp_path / "world.toml"
    world.write_text('[vehicles]\ncount = 3\nstart = "hover"\n\n[perception]\nsource = "telemetry"\n'
                     'look = "own-clock"\nrate_hz = 10.0\n')
    with SimProcess(["--world", str(world), "--speedup", "2", "--link-tlogs", str(tmp_path)]) as sim:
        info = sim.info
        assert info["perception"] == {"source": "telemetry", "look": "own-clock", "dialect": True}
        conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{info['vehicles'][0]['swarm_port']}",
                                          source_system=1, source_component=191)
        try:
            conn.mav.heartbeat_send(18, 8, 0, 0, 3)
            senders = []
            for _ in range(200):
                m = conn.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=5)
                assert m is not None
                senders.append(m.get_srcSystem())
                if {2, 3} <= set(senders) and len(senders) >= 20:
                    break
            assert set(senders) == {2, 3}
            assert sim.control("crash", vehicle=1)["ok"]
            sim.control("wait", until_s=sim.control("status")["t_s"] + 1.0)
            after = [conn.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=5) for _ in range(30)]
            assert [m.get_srcSystem() for m in after[-10:]] == [3] * 10  # 2 crashed: silent
        finally:
            conn.close()
    assert (tmp_path / "swarm-vehicle000.tlog").stat().st_size > 0
    assert json.loads(json.dumps(info))["vehicles"][2]["swarm_port"] > 0


def test_the_command_line_switches_perception_and_the_dialect():
    from sim_vehicle.__main__ import build_parser, config_from_args

    cfg = config_from_args(build_parser().parse_args(["--count", "3", "--perception", "telemetry", "--look",
                                                      "own-clock", "--no-dialect"]))
    assert (cfg.perception.source, cfg.perception.look, cfg.perception.dialect) == ("telemetry", "own-clock", False)
    assert config_from_args(build_parser().parse_args(["--count", "3"])).perception == Perception()


def test_agents_heartbeats_are_relayed_to_the_others_from_the_agents_own_ids():
    radio, fleet, eps, clock = _radio([(0, 0), (5, 0), (0, 5)], rate_hz=10.0)
    hb = parser().parse_buffer(codec.Channel(2, 191).pack("HEARTBEAT", type=18, autopilot=8, base_mode=0,
                                                           custom_mode=0, system_status=4, mavlink_version=3))[0]
    radio.relay_agent(1, hb)
    got = {i: [m for _, m in ep.got if m.get_type() == "HEARTBEAT"] for i, ep in enumerate(eps)}
    assert got[1] == [] and len(got[0]) == len(got[2]) == 1
    assert (got[0][0].get_srcSystem(), got[0][0].get_srcComponent(), got[0][0].system_status) == (2, 191, 4)
    radio.crash(1)
    radio.relay_agent(1, hb)
    assert len([m for _, m in eps[0].got if m.get_type() == "HEARTBEAT"]) == 1
