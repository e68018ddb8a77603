"""The simulator's fast inbound path (sim_vehicle/inbound.py) decodes and applies setpoint datagrams exactly as
pymavlink's path (codec.decode_datagram): same messages and fields, same bad-frame count, and fed to two
simulations the same vehicle states and the same datagrams out (replies and telemetry)."""

from __future__ import annotations

import math
import random
import struct

import numpy as np
import pytest

from flock_mav.protocol import codec
from flock_mav.protocol.dialect import mavlink as M
from flock_mav.protocol.dialect import parser
from sim_vehicle import inbound
from sim_vehicle import sim as sim_module
from sim_vehicle.config import Schedule, SimConfig
from sim_vehicle.sim import Simulation
from sim_vehicle.testing import record_every_link

_LOCAL = codec.spec("SET_POSITION_TARGET_LOCAL_NED")
_GLOBAL = codec.spec("SET_POSITION_TARGET_GLOBAL_INT")
_MASKS = (0x0DF8, 0x09F8, 0x0DC7, 0x0C3F, 0x0DF8 | 0x200, 0x0000, 0x0FFF, 0x05F8)
_FRAMES = (
    M.MAV_FRAME_LOCAL_NED,
    M.MAV_FRAME_LOCAL_OFFSET_NED,
    M.MAV_FRAME_BODY_NED,
    M.MAV_FRAME_BODY_OFFSET_NED,
    M.MAV_FRAME_GLOBAL_INT,
    M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    M.MAV_FRAME_GLOBAL,
    99,
)


def _value(rng: random.Random, scale: float) -> float:
    r = rng.random()
    if r < 0.25:
        return 0.0  # trailing zeros: the frame is truncated on the wire
    if r < 0.28:
        return rng.choice((math.nan, math.inf, -math.inf, 3e38))
    return rng.uniform(-scale, scale)


def _setpoint(rng: random.Random, sysids: list[int], lat_lon: tuple[float, float]) -> tuple[codec.MessageSpec, dict]:
    fields = {
        "time_boot_ms": rng.choice((0, rng.randrange(1 << 32))),
        "target_system": rng.choice((*sysids, *sysids, 0, 77)),  # sometimes for nobody here
        "target_component": rng.choice((1, 1, 1, 0, 5)),
        "coordinate_frame": rng.choice(_FRAMES),
        "type_mask": rng.choice(_MASKS),
        "vx": _value(rng, 5.0), "vy": _value(rng, 5.0), "vz": _value(rng, 1.0),
        "afx": _value(rng, 2.0), "afy": _value(rng, 2.0), "afz": _value(rng, 1.0),
        "yaw": _value(rng, 4.0), "yaw_rate": _value(rng, 1.0),
    }  # fmt: skip
    if rng.random() < 0.5:
        fields.update(x=_value(rng, 40.0), y=_value(rng, 40.0), z=-abs(_value(rng, 20.0)))
        return _LOCAL, fields
    lat, lon = lat_lon
    fields.update(
        lat_int=round((lat + rng.uniform(-3e-4, 3e-4)) * 1e7),
        lon_int=round((lon + rng.uniform(-3e-4, 3e-4)) * 1e7),
        alt=rng.choice((10.0, 15.0, math.nan, 0.0, 5e5)),
    )
    if rng.random() < 0.05:
        fields["lat_int"] = rng.choice((-(1 << 31), (1 << 31) - 1))  # not a valid location
    return _GLOBAL, fields


def _damaged(rng: random.Random, frame: bytes) -> bytes:
    kind = rng.random()
    if kind < 0.3:  # one byte flipped (a bad CRC, or a different length or id)
        j = rng.randrange(1, len(frame))
        return frame[:j] + bytes((frame[j] ^ (1 << rng.randrange(8)),)) + frame[j + 1 :]
    if kind < 0.5:  # truncated
        return frame[: rng.randrange(1, len(frame))]
    if kind < 0.7:  # signed: the flag and 13 bytes more (the link's security checks these, not the decoder)
        ch = codec.Channel(frame[5], frame[6])
        ch.seq = frame[4]
        mid = frame[7] | frame[8] << 8 | frame[9] << 16
        spec = _LOCAL if mid == _LOCAL.msg_id else _GLOBAL
        body = frame[10:-2] + bytes(spec.size - (len(frame) - 12))
        return codec.frame(spec, body, frame[4], frame[5], frame[6], codec.INCOMPAT_SIGNED) + rng.randbytes(13)
    if kind < 0.85:  # garbage before it
        return rng.randbytes(rng.randrange(1, 12)) + frame
    return frame + frame[: rng.randrange(1, len(frame))]  # a whole frame, then part of one


def _datagrams(rng: random.Random, count: int, sysids: list[int], lat_lon: tuple[float, float]) -> list[bytes]:
    gcs = codec.Channel(255, 190)
    agent = codec.Channel(sysids[0], 191)
    v1 = M.MAVLink(None, srcSystem=255, srcComponent=190)  # MAVLink 1 frames go to pymavlink
    v1.WIRE_PROTOCOL_VERSION = "1.0"
    out = []
    for _ in range(count):
        frames = []
        for _ in range(rng.choice((1, 1, 1, 2, 3))):
            r = rng.random()
            if r < 0.75:
                spec, fields = _setpoint(rng, sysids, lat_lon)
                f = rng.choice((gcs, agent)).pack(spec.name, **fields)
                frames.append(_damaged(rng, f) if rng.random() < 0.35 else f)
            elif r < 0.85:
                frames.append(gcs.pack("HEARTBEAT", type=M.MAV_TYPE_GCS, autopilot=M.MAV_AUTOPILOT_INVALID))
            elif r < 0.92:
                frames.append(
                    gcs.pack(
                        "COMMAND_LONG",
                        target_system=rng.choice(sysids),
                        target_component=1,
                        command=M.MAV_CMD_REQUEST_MESSAGE,
                        param1=float(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION),
                    )
                )
            else:
                m = M.MAVLink_set_position_target_local_ned_message(
                    1, rng.choice(sysids), 1, M.MAV_FRAME_LOCAL_NED, 0x0DF8, 3.0, -2.0, -12.0, 0, 0, 0, 0, 0, 0, 0, 0
                )
                frames.append(bytes(m.pack(v1)))
        out.append(b"".join(frames))
    return out


def _same_value(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a):
        return math.isnan(b) and struct.pack("<d", a) == struct.pack("<d", b)
    return type(a) is type(b) and a == b


def test_fast_decoder_gives_pymavlinks_messages_and_bad_counts():
    rng = random.Random(17)
    datagrams = _datagrams(rng, 3000, [1, 2, 3], (47.397742, 8.545594))
    fast_p, slow_p = parser(), parser()
    fast_seen = light = 0
    for d in datagrams:
        fast, bad_fast = inbound.decode_datagram(fast_p, d)
        slow, bad_slow = codec.decode_datagram(slow_p, d)
        assert bad_fast == bad_slow, d.hex()
        assert [m.get_type() for m in fast] == [m.get_type() for m in slow], d.hex()
        for f, s in zip(fast, slow, strict=True):
            assert (f.get_srcSystem(), f.get_srcComponent()) == (s.get_srcSystem(), s.get_srcComponent())
            for name in s.get_fieldnames():
                assert _same_value(getattr(f, name), getattr(s, name)), (name, d.hex())
            if isinstance(f, tuple):
                light += 1
        fast_seen += len(fast)
    assert light > 1500 and fast_seen > light  # the fast path ran, and others went to pymavlink
    bad_total = sum(codec.decode_datagram(parser(), d)[1] for d in datagrams)
    assert bad_total > 300


def _flight(fast: bool, monkeypatch: pytest.MonkeyPatch) -> tuple[dict[str, np.ndarray], list[list[bytes]], int]:
    cfg = SimConfig(
        count=3, start="hover", speedup=math.inf, schedule=Schedule(rate_hz=2.0, require_agent=True), spacing_m=6.0
    )
    sim = Simulation(cfg, sink=True, epoch_us=1_700_000_000_000_000)
    recorders = record_every_link(sim)
    with monkeypatch.context() as m:
        if not fast:
            m.setattr(sim_module.inbound, "decode_datagram", codec.decode_datagram)
        sysids = [int(s) for s in sim.core.sysids]
        lat, lon, _ = sim.core.autopilot.plane.to_global(0.0, 0.0)
        rng = random.Random(5)
        script = _datagrams(rng, 900, sysids, (float(lat), float(lon)))
        for _ in range(600):
            for _n in range(rng.choice((0, 1, 2, 3))):
                if script:
                    sim._datagram(rng.randrange(3), rng.choice((0, 1)), script.pop())
            sim.frame()
    f = sim.core.fleet
    state = {k: np.array(v, copy=True) for k, v in vars(f).items() if isinstance(v, np.ndarray)}
    bad = sim.core.bad_frames
    sim.close()
    return state, [r.datagrams for r in recorders], bad


def test_fast_and_pymavlink_paths_fly_the_same(monkeypatch):
    fast_state, fast_out, fast_bad = _flight(True, monkeypatch)
    slow_state, slow_out, slow_bad = _flight(False, monkeypatch)
    assert fast_bad == slow_bad and fast_bad > 50
    assert fast_state.keys() == slow_state.keys() and len(fast_state) > 10
    for k in fast_state:
        np.testing.assert_array_equal(fast_state[k], slow_state[k], err_msg=k)
    assert fast_out == slow_out
    # the setpoints moved the vehicles and drew replies (STATUSTEXT refusals among them)
    assert (fast_state["last_setpoint_us"] > 0).all()
    statustext = codec.spec("STATUSTEXT").msg_id
    texts = sum(1 for link in fast_out for d in link if d[7] | d[8] << 8 | d[9] << 16 == statustext)
    assert texts > 0
