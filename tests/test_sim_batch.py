"""Setpoints handled in bulk (SimCore.receive_many, Autopilot.plain_local_setpoints) do exactly what handling
each datagram on its own does: the same vehicle states bit for bit, the same datagrams out (replies,
telemetry, snapshots) and the same truth events, on a mix of plain setpoints, refusals, bad frames and other
messages for many vehicles at once, on both links, with activations answered."""

from __future__ import annotations

import hashlib
import math
import random
import socket
import time

import numpy as np
from test_sim_frame_digest import HOVER_DIGEST, SIM_S, _hover_script
from test_sim_inbound import _datagrams

from flock_mav.protocol import codec
from flock_mav.protocol.dialect import mavlink as M
from sim_vehicle import core as core_module
from sim_vehicle.config import Schedule, Security, SimConfig
from sim_vehicle.sim import Simulation
from sim_vehicle.testing import record_every_link

N = 24
_PLAIN_MASKS = (0x0DF8, 0x09F8, 0x0DC0, 0x09C0)
"""Position, position and yaw, position and velocity, all three: what the bulk pass takes."""


def _plain(rng: random.Random, ch: codec.Channel, sysid: int) -> bytes:
    """A setpoint the bulk pass should mostly take: LOCAL_NED or LOCAL_OFFSET_NED, some beyond the fence
    or absurd or not finite, a few for another vehicle."""
    z = rng.choice((-10.0, -12.5, 0.0, -0.0, 3.0, -135.0, rng.uniform(-20.0, 0.0)))
    x, y = rng.uniform(-26.0, 26.0), rng.uniform(-26.0, 26.0)  # the fence: 30 m
    if rng.random() < 0.05:
        x = rng.choice((math.nan, math.inf, 2e5))
    return ch.pack(
        "SET_POSITION_TARGET_LOCAL_NED", time_boot_ms=rng.randrange(1 << 32),
        target_system=sysid if rng.random() < 0.95 else rng.choice((0, 77)), target_component=rng.choice((1, 1, 0)),
        coordinate_frame=rng.choice((M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_OFFSET_NED)),
        type_mask=rng.choice(_PLAIN_MASKS), x=x, y=y, z=z,
        vx=rng.uniform(-3.0, 3.0), vy=150.0 if rng.random() < 0.05 else rng.uniform(-3.0, 3.0),
        vz=rng.uniform(-1.0, 1.0),
        yaw=rng.choice((rng.uniform(-7.0, 7.0), rng.uniform(-7.0, 7.0), math.pi, -math.pi, 3 * math.pi, math.nan)),
    )  # fmt: skip


def _flight(bulk: bool) -> tuple[dict[str, np.ndarray], list[list[bytes]], list, dict, int]:
    # no resends and no stragglers: both go by wall time, which differs between the two flights
    schedule = Schedule(rate_hz=2.0, require_agent=False, resend_s=0.0, answer_timeout_s=1e6)
    cfg = SimConfig(count=N, start="hover", speedup=math.inf, schedule=schedule, spacing_m=6.0,
                    params=(("FENCE_RADIUS", 30.0),))  # fmt: skip
    sim = Simulation(cfg, sink=True, epoch_us=1_700_000_000_000_000)
    recorders = record_every_link(sim)
    core = sim.core
    sysids = [int(s) for s in core.sysids]
    lat, lon, _ = core.autopilot.plane.to_global(0.0, 0.0)
    rng = random.Random(11)
    other = _datagrams(rng, 1500, sysids, (float(lat), float(lon)))
    gcs, agents = codec.Channel(255, 190), [codec.Channel(s, 191) for s in sysids]
    events: list = []
    drain = sim._drain_events

    def keep_events() -> None:
        events.extend(core.events)
        drain()

    sim._drain_events = keep_events  # type: ignore[method-assign]
    for k in range(400):
        batch = []
        if k % 5 == 0 or rng.random() < 0.1:
            for i in rng.sample(range(N), rng.randrange(N // 2, N + 1)):
                link = rng.choice((0, 1))
                batch.append((i, link, _plain(rng, agents[i] if link else gcs, sysids[i])))
                if rng.random() < 0.1:  # a second one for the same vehicle, or something else, in the same run
                    batch.append((i, link, _plain(rng, gcs, sysids[i]) if rng.random() < 0.5 else other.pop()))
                if rng.random() < 0.05:
                    batch.append((rng.randrange(N), rng.choice((0, 1)), other.pop()))
        if k == 150:
            core.crash(3)
        if k == 200:  # a mode change mid-run: that vehicle's setpoints are refused from then on
            batch.append((5, 0, gcs.pack("SET_MODE", target_system=sysids[5], base_mode=1, custom_mode=5)))
        if bulk:
            sim._datagrams(batch)
        else:
            for item in batch:
                sim._datagram(*item)
        sim.frame()
    state = {k: np.array(v, copy=True) for k, v in vars(core.fleet).items() if isinstance(v, np.ndarray)}
    counts = dict(sim.counts, messages_in=core.messages_in, answers_seen=len(core.tracker.awaiting()))
    bad = core.bad_frames
    sim.close()
    return state, [r.datagrams for r in recorders], events, counts, bad


def test_bulk_setpoints_fly_exactly_as_one_by_one(monkeypatch):
    taken = []
    original = core_module.Autopilot.plain_local_setpoints

    def counting(self, vehicles, msgs, now_us):
        out = original(self, vehicles, msgs, now_us)
        taken.append((len(msgs), sum(p is not None for p in out)))
        return out

    monkeypatch.setattr(core_module.Autopilot, "plain_local_setpoints", counting)
    bulk = _flight(True)
    assert sum(t for _, t in taken) > 500 and sum(m - t for m, t in taken) > 100  # both paths ran
    taken.clear()
    one = _flight(False)
    assert not taken  # one datagram at a time never makes a run
    b_state, b_out, b_events, b_counts, b_bad = bulk
    o_state, o_out, o_events, o_counts, o_bad = one
    assert b_state.keys() == o_state.keys() and len(b_state) > 10
    for k in b_state:
        np.testing.assert_array_equal(b_state[k], o_state[k], err_msg=k)
        assert b_state[k].tobytes() == o_state[k].tobytes(), k  # signed zeros and NaN payloads too
    assert b_out == o_out
    assert repr(b_events) == repr(o_events) and len(b_events) > 100
    assert b_counts == o_counts and b_counts["answers"] > 50 and b_counts["activations"] > 100
    assert b_bad == o_bad and b_bad > 0
    statustext = codec.spec("STATUSTEXT").msg_id
    assert sum(1 for link in b_out for d in link if d[7] | d[8] << 8 | d[9] << 16 == statustext) > 20


def test_bulk_hovering_fleet_is_bit_identical_to_the_recorded_one(monkeypatch):
    """The benchmark's traffic (8 vehicles, one run of 8 setpoints a frame) in bulk: the digest recorded
    before any of the frame's fast paths (tests/test_sim_frame_digest.py)."""
    taken = []
    original = core_module.Autopilot.plain_local_setpoints
    monkeypatch.setattr(core_module.Autopilot, "plain_local_setpoints",
                        lambda self, *a: taken.append(1) or original(self, *a))  # fmt: skip
    sim = Simulation(SimConfig(count=8, start="hover", speedup=math.inf, spacing_m=6.0, seed=3), sink=True,
                     epoch_us=1_700_000_000_000_000)  # fmt: skip
    core = sim.core
    f = core.fleet
    ch = codec.Channel(255, 190)
    sysids = [int(s) for s in core.sysids]
    arrays = [name for name, v in vars(f).items() if isinstance(v, np.ndarray)]
    h = hashlib.sha256()
    for k in range(round(SIM_S * 1e6 / core.frame_us)):
        sim._datagrams([(i, 0, d) for i, d in _hover_script(ch, sysids, k * core.frame_us / 1e6)])
        sim.frame()
        for name in arrays:
            h.update(np.ascontiguousarray(getattr(f, name)).tobytes())
    sim.close()
    assert len(taken) == SIM_S * 2
    assert h.hexdigest() == HOVER_DIGEST


def _home_request(ch: codec.Channel, sysid: int) -> bytes:
    return ch.pack("COMMAND_LONG", target_system=sysid, target_component=1, command=M.MAV_CMD_GET_HOME_POSITION,
                   confirmation=0, param1=0, param2=0, param3=0, param4=0, param5=0, param6=0, param7=0)


def _lossy_flight(together: bool) -> list[list[bytes]]:
    """Two vehicles whose ground links lose half their packets (one random stream for every packet, either
    way), asked for their home 20 times over real UDP: both requests in one poll, or one poll each."""
    sim = Simulation(SimConfig(count=2, start="hover", speedup=math.inf, seed=7), epoch_us=1_700_000_000_000_000)
    cli = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        recs = record_every_link(sim)
        for i in range(2):
            sim.set_link_fault(i, [0], drop=0.5, delay_s=0.0)
        gcs = codec.Channel(255, 190)
        cli.bind(("127.0.0.1", 0))
        ports = [sim._endpoints[i][0].port for i in range(2)]
        sysids = [int(s) for s in sim.core.sysids]
        for _ in range(20):
            for i in range(2):
                cli.sendto(_home_request(gcs, sysids[i]), ("127.0.0.1", ports[i]))
                if not together:
                    time.sleep(0.02)
                    sim.poll_io(0.0)
            if together:
                time.sleep(0.02)
                sim.poll_io(0.0)
        return [list(r.datagrams) for r in recs]
    finally:
        cli.close()
        sim.close()


def test_a_lossy_link_loses_the_same_packets_whether_requests_share_a_poll_or_not():
    """A faulted link's datagrams are handled as they arrive, not held to the poll's end: each request's reply
    draws its loss right after the request, so the same seed loses the same packets either way."""
    together, apart = _lossy_flight(True), _lossy_flight(False)
    assert sum(map(len, together)) > 0
    assert together == apart


def test_a_ground_stations_answers_leave_its_socket_in_the_order_of_its_frames():
    """One datagram through --out with a command for vehicle 1 (from SYSID_MYGCS: taken) and one for vehicle 2
    from a stranger (SYSID_ENFORCE: refused at the link): the ACCEPTED answer leaves first, as the frames came."""
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs.bind(("127.0.0.1", 0))
    gcs.settimeout(0.5)
    cfg = SimConfig(count=2, start="hover", speedup=math.inf, outs=(("127.0.0.1", gcs.getsockname()[1]),),
                    security=Security(sysid_enforce=True, sysid_mygcs=255))
    sim = Simulation(cfg, epoch_us=1_700_000_000_000_000)
    try:
        sysids = [int(s) for s in sim.core.sysids]
        taken = _home_request(codec.Channel(255, 190), sysids[0])  # SYSID_MYGCS
        refused = _home_request(codec.Channel(200, 190), sysids[1])
        gcs.sendto(taken + refused, ("127.0.0.1", sim._outs[0].port))
        acks = []
        for _ in range(5):
            sim.poll_io(0.02)
        parser = M.MAVLink(None)
        parser.robust_parsing = True
        try:
            while len(acks) < 2:
                for m in parser.parse_buffer(gcs.recv(65535)) or []:
                    if m.get_type() == "COMMAND_ACK":
                        acks.append((m.get_srcSystem(), m.result))
        except TimeoutError:
            pass
        assert acks == [(sysids[0], M.MAV_RESULT_ACCEPTED), (sysids[1], M.MAV_RESULT_DENIED)]
    finally:
        gcs.close()
        sim.close()
