"""Faults as link wrappers: loss, latency, stopped snapshots, crash silence; through the control interface."""

from __future__ import annotations

import time

import numpy as np
import pytest

from flock_mav.protocol import codec
from flock_mav.protocol.dialect import mavlink as M
from flock_mav.protocol.dialect import mavutil_connection, parser
from sim_vehicle.core import REPLY, SNAPSHOT_PART, TELEMETRY
from sim_vehicle.faults import Delayed, Lossy, Silenced, SnapshotsStopped
from sim_vehicle.links import LinkPort, SinkEndpoint
from sim_vehicle.testing import SimProcess, UdpStubAgent


class Recorder(SinkEndpoint):
    def __init__(self) -> None:
        super().__init__()
        self.frames: list[tuple[int, bytes, int]] = []

    def send(self, kind, frame, now_us):
        super().send(kind, frame, now_us)
        self.frames.append((kind, frame, now_us))


def _port(clock):
    ep = Recorder()
    return ep, LinkPort(ep, codec.Channel(1, 1), lambda: clock[0])


SPEC = codec.spec("HEARTBEAT")
PAYLOAD = codec.payload(SPEC, {"type": 2})


def test_lossy_drops_the_asked_fraction_both_ways():
    clock = [0]
    ep, port = _port(clock)
    port.wrap(lambda inner: Lossy(inner, 0.3, np.random.default_rng(1)))
    for _ in range(4000):
        port.send(REPLY, SPEC, PAYLOAD)
    assert ep.sent / 4000 == pytest.approx(0.7, abs=0.03)
    got = sum(len(port.deliver(b"x")) for _ in range(4000))
    assert got / 4000 == pytest.approx(0.7, abs=0.03)
    seqs = [f[4] for _, f, _ in ep.frames]
    gaps = sum((b - a) % 256 != 1 for a, b in zip(seqs, seqs[1:], strict=False))
    assert gaps > 500  # sequence numbers advance for lost packets too: clients see the loss


def test_delayed_holds_traffic_for_the_latency_in_order():
    clock = [0]
    ep, port = _port(clock)
    port.wrap(lambda inner: Delayed(inner, 200_000))
    for k in range(5):
        clock[0] = k * 10_000
        port.send(TELEMETRY, SPEC, PAYLOAD)
        port.flush()
        assert port.deliver(bytes([k])) == []
    clock[0] = 230_000
    inbound = port.poll()
    assert [d[0] for d in inbound] == [0, 1, 2, 3]
    assert [t for _, _, t in ep.frames] == [230_000] * 4
    seqs = [f[4] for _, f, _ in ep.frames]
    assert seqs == sorted(seqs)
    clock[0] = 300_000
    assert port.poll() == [bytes([4])]


def test_telemetry_is_bundled_into_one_datagram_until_flushed():
    clock = [0]
    ep, port = _port(clock)
    for _ in range(3):
        port.send(TELEMETRY, SPEC, PAYLOAD)
    assert ep.frames == []
    port.flush()
    assert len(ep.frames) == 1
    msgs, bad = codec.decode_datagram(parser(), ep.frames[0][1])
    assert [m.get_seq() for m in msgs] == [0, 1, 2] and bad == 0
    for _ in range(200):  # a bundle never grows past BUNDLE_BYTES
        port.send(TELEMETRY, SPEC, PAYLOAD)
    port.flush()
    assert max(len(f) for _, f, _ in ep.frames) < 1300


def test_snapshot_gate_and_silence():
    clock = [0]
    ep, port = _port(clock)
    port.wrap(SnapshotsStopped)
    assert not port.accepts(SNAPSHOT_PART) and port.accepts(TELEMETRY)
    port.send(SNAPSHOT_PART, SPEC, PAYLOAD)
    port.send(REPLY, SPEC, PAYLOAD)
    assert [k for k, _, _ in ep.frames] == [REPLY]
    port.wrap(Silenced)
    port.send(REPLY, SPEC, PAYLOAD)
    assert port.deliver(b"abc") == [] and not port.accepts(REPLY)
    assert len(ep.frames) == 1
    port.unwrap(SnapshotsStopped)
    assert [type(w) for w in port.layers()] == [Silenced]


def _collect(conn, kind: str, seconds: float) -> list:
    out, end = [], time.monotonic() + seconds
    while time.monotonic() < end:
        m = conn.recv_match(type=kind, blocking=True, timeout=0.1)
        if m is not None:
            out.append(m)
    return out


def test_link_faults_and_snapshot_stops_through_the_control_interface():
    with SimProcess(["--count", "2", "--speedup", "4", "--start", "hover", "--rate", "4"]) as sim:
        gcs = mavutil_connection(f"udpout:127.0.0.1:{sim.ground_port(0)}", source_system=255, source_component=190)
        try:
            gcs.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            before = _collect(gcs, "GLOBAL_POSITION_INT", 1.0)
            assert sim.control("link", vehicle=0, link="ground", drop=0.5)["ok"]
            lossy = _collect(gcs, "GLOBAL_POSITION_INT", 2.0)
            assert len(lossy) / 2 == pytest.approx(len(before) / 2, rel=0.35)  # about half of the rate
            assert len(lossy) < 0.75 * 2 * len(before)
            assert sim.control("link", vehicle=0, link="ground", drop=0.0, delay_s=2.0)["ok"]
            delayed = _collect(gcs, "SYSTEM_TIME", 1.5)
            st = sim.control("status")
            assert st["vehicles"][0]["layers"]["ground"] == ["Delayed"]
            assert delayed  # SYSTEM_TIME is 1 Hz of sim time: several arrive, late
            assert st["t_s"] * 1000 - delayed[-1].time_boot_ms >= 1500  # 2 s of sim time late
            assert sim.control("link", vehicle=0, link="ground")["ok"]
            assert sim.control("status")["vehicles"][0]["layers"]["ground"] == []
        finally:
            gcs.close()
        # every vehicle has an agent: the free schedule starts once all are ready
        with UdpStubAgent(sim.companion_port(0), 1, lambda own, robots: tuple(own)), \
                UdpStubAgent(sim.companion_port(1), 2, lambda own, robots: tuple(own)) as agent:
            deadline = time.monotonic() + 5
            while agent.answered < 4 and time.monotonic() < deadline:
                time.sleep(0.05)
            assert agent.answered >= 4
            assert sim.control("snapshots", vehicle=1, enabled=False)["ok"]
            assert sim.control("snapshots", vehicle=0, enabled=False)["ok"]  # so the global count must stand still
            time.sleep(0.2)
            stopped_at = agent.answered
            time.sleep(1.0)
            assert agent.answered <= stopped_at + 1
            a1 = sim.control("status")["activations"]
            time.sleep(0.5)
            assert sim.control("status")["activations"] == a1  # no Look while the sensor is off
            assert sim.control("snapshots", vehicle=1, enabled=True)["ok"]
            time.sleep(1.0)
            assert agent.answered > stopped_at + 2


def test_faults_scheduled_at_a_sim_time_happen_then():
    from sim_vehicle.config import SimConfig
    from sim_vehicle.sim import Simulation

    sim = Simulation(SimConfig(count=2, start="hover"), sink=True)
    try:
        assert sim._control({"op": "crash", "vehicle": 1, "at_s": 1.0})["scheduled_s"] == 1.0
        assert sim._control({"op": "snapshots", "vehicle": 0, "enabled": False, "at_s": 0.5})["ok"]
        events = []
        drain = sim._drain_events

        def record():
            events.extend((e.t_us, e.kind, e.vehicle) for e in sim.core.events)
            drain()

        sim._drain_events = record
        while sim.core.now_us < 2_000_000:
            sim.frame()
        crash = [t for t, kind, i in events if kind == M.FLOCK_EVENT_CRASH]
        assert crash == [1_000_000] and sim.core.fleet.crashed[1] and not sim.core.fleet.crashed[0]
        assert [t for t, kind, _ in events if kind == M.FLOCK_EVENT_FAULT] == [500_000]
        assert [type(w) for w in sim.ports[0][1].layers()] == [SnapshotsStopped]
    finally:
        sim.close()


def test_agent_faults_are_relayed_to_the_companion_link():
    with SimProcess(["--count", "2", "--speedup", "4"]) as sim:
        agent = mavutil_connection(f"udpout:127.0.0.1:{sim.companion_port(1)}", source_system=2, source_component=191)
        try:
            agent.mav.heartbeat_send(M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            assert agent.wait_heartbeat(timeout=5)
            reply = sim.control(
                "agent_fault",
                vehicle=1,
                kind="memory_corruption",
                variant=3,
                start_s=10.0,
                end_s=20.0,
                seed=42,
                value=0.5,
            )
            assert reply["ok"], reply
            m = agent.recv_match(type="FLOCK_AGENT_FAULT", blocking=True, timeout=5)
            assert m is not None
            assert (m.target_system, m.target_component, m.kind, m.variant) == (2, 191, 1, 3)
            assert (m.start_ms, m.end_ms, m.seed, m.value) == (10_000, 20_000, 42, 0.5)
            assert "kind" in sim.control("agent_fault", vehicle=1, kind="sunburn")["error"]
        finally:
            agent.close()
