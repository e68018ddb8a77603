"""Bad input never stops the simulator or moves a vehicle wrongly (hypothesis property tests)."""

from __future__ import annotations

import json
import math
import socket
import struct

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from flock_mav.protocol import codec
from flock_mav.protocol.dialect import parser
from sim_vehicle.config import SimConfig
from sim_vehicle.params import TABLE
from sim_vehicle.sim import Simulation
from sim_vehicle.testing import SimProcess

floats = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=32),
    st.sampled_from([0.0, -0.0, 1e30, -1e30, float("nan"), float("inf"), 1.0, 4.0, 21196.0, 2989.0]),
)
u8, u16, u32 = st.integers(0, 255), st.integers(0, 65535), st.integers(0, 2**32 - 1)
i32 = st.integers(-(2**31), 2**31 - 1)
sysids = st.sampled_from([0, 1, 2, 3, 7, 255])
commands = st.one_of(st.sampled_from([400, 176, 22, 21, 20, 192, 178, 115, 512, 511, 510, 410, 520]), u16)


def _frame(name: str, seq: int = 0, **fields) -> bytes:
    spec = codec.spec(name)
    values = {}
    for k, v in fields.items():
        if isinstance(v, float) and spec.dtype[k].kind in "iu":
            v = 0
        values[k] = v
    return codec.frame(spec, codec.payload(spec, values), seq, 255, 190)


absurd_frames = st.one_of(
    st.builds(
        lambda s, c, *p: _frame(
            "COMMAND_LONG",
            target_system=s,
            target_component=1,
            command=c,
            **{f"param{k + 1}": v for k, v in enumerate(p)},
        ),
        sysids,
        commands,
        *[floats] * 7,
    ),
    st.builds(
        lambda s, c, f, x, y, *p: _frame(
            "COMMAND_INT",
            target_system=s,
            target_component=1,
            command=c,
            frame=f,
            x=x,
            y=y,
            param1=p[0],
            param2=p[1],
            param3=p[2],
            param4=p[3],
            z=p[4],
        ),
        sysids,
        commands,
        u8,
        i32,
        i32,
        *[floats] * 5,
    ),
    st.builds(
        lambda s, f, m, *v: _frame(
            "SET_POSITION_TARGET_LOCAL_NED",
            target_system=s,
            target_component=1,
            coordinate_frame=f,
            type_mask=m,
            x=v[0],
            y=v[1],
            z=v[2],
            vx=v[3],
            vy=v[4],
            vz=v[5],
            afx=v[6],
            yaw=v[7],
        ),
        sysids,
        u8,
        u16,
        *[floats] * 8,
    ),
    st.builds(
        lambda s, f, m, la, lo, a: _frame(
            "SET_POSITION_TARGET_GLOBAL_INT",
            target_system=s,
            target_component=1,
            coordinate_frame=f,
            type_mask=m,
            lat_int=la,
            lon_int=lo,
            alt=a,
        ),
        sysids,
        u8,
        u16,
        i32,
        i32,
        floats,
    ),
    st.builds(lambda s, b, c: _frame("SET_MODE", target_system=s, base_mode=b, custom_mode=c), sysids, u8, u32),
    st.builds(
        lambda s, n, v, t: _frame(
            "PARAM_SET", target_system=s, target_component=1, param_id=n, param_value=v, param_type=t
        ),
        sysids,
        st.one_of(st.sampled_from([p.name for p in TABLE]), st.text(max_size=16)),
        floats,
        u8,
    ),
    st.builds(
        lambda s, i, n: _frame("PARAM_REQUEST_READ", target_system=s, target_component=1, param_index=i, param_id=n),
        sysids,
        st.integers(-32768, 32767),
        st.text(max_size=16),
    ),
    st.builds(
        lambda s, sid, r, on: _frame(
            "REQUEST_DATA_STREAM",
            target_system=s,
            target_component=1,
            req_stream_id=sid,
            req_message_rate=r,
            start_stop=on,
        ),
        sysids,
        u8,
        u16,
        u8,
    ),
    st.builds(
        lambda s, p: _frame("FILE_TRANSFER_PROTOCOL", target_system=s, target_component=1, payload=p),
        sysids,
        st.lists(u8, min_size=251, max_size=251),
    ),
    st.builds(lambda s, c, t: _frame("HEARTBEAT", type=t, autopilot=c, system_status=s), u8, u8, u8),
)


def _mangled(frame: bytes, how: int, where: int) -> bytes:
    if how == 0:
        return frame[: where % max(1, len(frame))]  # truncated
    b = bytearray(frame)
    b[where % len(b)] ^= 0x5A  # one corrupted byte
    return bytes(b)


datagrams = st.one_of(
    st.binary(max_size=300),
    absurd_frames,
    st.builds(_mangled, absurd_frames, st.integers(0, 1), st.integers(0, 300)),
    st.lists(st.one_of(absurd_frames, st.binary(max_size=40)), min_size=2, max_size=5).map(b"".join),
)


class FenceSeen:
    """The widest fence ever in force per vehicle: targets are checked against the fence of their
    moment, so a fence narrowed later (by a PARAM_SET in the garbage) may find a vehicle outside."""

    def __init__(self, sim: Simulation) -> None:
        self.radius = sim.core.params.column("FENCE_RADIUS").copy()
        self.alt = sim.core.params.column("FENCE_ALT_MAX").copy()
        self.home_shift = np.zeros(sim.core.n)
        """How far DO_SET_HOME ever moved each home (the fence's centre) from the LOCAL_NED origin."""

    def update(self, sim: Simulation) -> None:
        p, f = sim.core.params, sim.core.fleet
        np.maximum(self.radius, p.column("FENCE_RADIUS"), out=self.radius)
        np.maximum(self.alt, p.column("FENCE_ALT_MAX"), out=self.alt)
        off = p.column("FENCE_ENABLE") == 0  # DO_FENCE_ENABLE 0 (or a PARAM_SET): no bound from then on
        self.radius[off] = np.inf
        self.alt[off] = np.inf
        np.maximum(self.home_shift, np.hypot(*(f.home_pos_ne - f.home_ne).T), out=self.home_shift)


def _sane(sim: Simulation, fence: FenceSeen) -> None:
    f = sim.core.fleet
    for name in ("pos_ne", "vel_ne", "alt_m", "climb_m_s", "target_ne", "target_vel_ne", "target_alt_m", "yaw_rad"):
        assert np.isfinite(getattr(f, name)).all(), name
    dist = np.hypot(*(f.pos_ne - f.home_ne).T)
    assert (dist <= fence.radius + fence.home_shift + 5).all()
    assert (f.alt_m <= fence.alt + 1).all() and (f.alt_m >= 0).all()
    assert (np.hypot(*f.vel_ne.T) <= 20.5).all()
    for k, p in enumerate(TABLE):
        assert (sim.core.params.values[:, k] >= p.low).all() and (sim.core.params.values[:, k] <= p.high).all()


@pytest.fixture(scope="module")
def sink_sim():
    sim = Simulation(SimConfig(count=3, start="hover"), sink=True)
    yield sim, FenceSeen(sim)
    sim.close()


@settings(max_examples=150, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 2), st.integers(0, 1), datagrams), min_size=1, max_size=12))
def test_garbage_and_absurd_messages_leave_the_world_sane(sink_sim, batch):
    sim, fence = sink_sim
    for i, link, data in batch:
        sim._datagram(i, link, data)
        fence.update(sim)
    for _ in range(10):
        sim.frame()
    _sane(sim, fence)


@settings(max_examples=60, deadline=None)
@given(st.lists(absurd_frames, min_size=1, max_size=8))
def test_messages_for_other_systems_change_nothing(batch):
    sim = Simulation(SimConfig(count=2, start="hover"), sink=True)
    try:
        others = []
        for frame in batch:
            m = parser().decode(bytearray(frame))
            if getattr(m, "target_system", 0) not in (0, 1) and m.get_type() != "HEARTBEAT":
                others.append(frame)
        before = {k: v.copy() for k, v in vars(sim.core.fleet).items() if isinstance(v, np.ndarray)}
        params = sim.core.params.values.copy()
        for frame in others:
            sim._datagram(0, 0, frame)
        after = vars(sim.core.fleet)
        for k, v in before.items():
            assert np.array_equal(v, after[k], equal_nan=True), k
        assert np.array_equal(params, sim.core.params.values)
    finally:
        sim.close()


@pytest.fixture(scope="module")
def live_sim():
    with SimProcess(["--count", "2", "--speedup", "20"]) as sim:
        yield sim, set()


def _arm_commands(data: bytes, sysid: int) -> bool:
    """Whether a datagram holds a well-formed MAV_CMD_COMPONENT_ARM_DISARM for `sysid` (or everyone)
    that is not a disarm: it may arm the vehicle."""
    msgs, _ = codec.decode_datagram(parser(), data)
    return any(m.get_type() in ("COMMAND_LONG", "COMMAND_INT") and m.command == 400 and m.param1 != 0
               and m.target_system in (0, sysid) for m in msgs)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 4), datagrams), min_size=1, max_size=10))
def test_a_running_simulator_survives_garbage_on_every_port(live_sim, batch):
    sim, arm_sent = live_sim
    ports = [sim.ground_port(0), sim.companion_port(0), sim.ground_port(1), sim.companion_port(1)]
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for k, data in batch:
            if k < 4:
                if _arm_commands(data, k // 2 + 1):
                    arm_sent.add(k // 2)  # for the rest of the module: what it did to the vehicle stays
                s.sendto(data, ("127.0.0.1", ports[k]))
    control = next((d for k, d in batch if k == 4), None)
    if control is not None:
        line = control.replace(b"\n", b" ").replace(b"\r", b" ")
        with socket.create_connection(("127.0.0.1", sim.info["control_port"]), timeout=5) as c:
            c.sendall(line + b"\n")
            if line.strip():  # a blank line is no request and gets no reply
                reply = json.loads(c.makefile().readline())
                assert reply["ok"] is False and reply["error"]  # garbage is refused, not fatal
    status = sim.control("status")
    assert sim.alive() and status["ok"]
    for i, v in enumerate(status["vehicles"]):
        assert all(math.isfinite(v[k]) for k in ("north_m", "east_m", "alt_m"))
        if i not in arm_sent:
            # on the ground and disarmed: garbage alone cannot arm it and take it off (a well-formed
            # ARM_DISARM among the garbage may, as it would on ArduCopter)
            assert (v["north_m"], v["east_m"], v["alt_m"], v["armed"]) == (0.0, 0.0, 0.0, False)


def test_the_garbage_counter_counts(sink_sim):
    sim, _ = sink_sim
    ch = codec.Channel(255, 190)
    good = ch.pack("HEARTBEAT", type=6)
    bad = bytearray(good)
    bad[-1] ^= 1
    before = sim.core.bad_frames
    sim._datagram(0, 0, bytes(bad) + struct.pack("<I", 7))
    assert sim.core.bad_frames == before + 1
    assert math.isfinite(sim.core.now_us)
