"""Packing by the dialect's struct (codec.struct_payload) and the agent link's send: pymavlink's bytes."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_security_agent import udp

from flock_mav.agent.companion_link import CompanionLink
from flock_mav.protocol import codec
from flock_mav.protocol.dialect import mavlink

_SPECIAL = (math.nan, -math.nan, math.inf, -math.inf, -0.0, 0.0, 1e-40, 3.4e38, 1e39, 5e-324)
_RANGE = {"b": (-128, 127), "B": (0, 255), "h": (-(1 << 15), (1 << 15) - 1), "H": (0, (1 << 16) - 1),
          "i": (-(1 << 31), (1 << 31) - 1), "I": (0, (1 << 32) - 1), "q": (-(1 << 63), (1 << 63) - 1),
          "Q": (0, (1 << 64) - 1)}


def _value(code: str, rng: np.random.Generator, trial: int) -> object:
    if code in "fd":
        if trial % 3 == 0:
            return _SPECIAL[int(rng.integers(len(_SPECIAL)))]
        return float(rng.normal(0, 10 ** int(rng.integers(-3, 6))))
    lo, hi = _RANGE[code]
    if trial % 4 == 0:
        return int(rng.choice([lo, hi, 0]))
    return int(rng.integers(lo, hi, endpoint=True, dtype=np.int64 if code != "Q" else np.uint64))


def _fields(msg: codec.MessageSpec, rng: np.random.Generator, trial: int) -> dict[str, object]:
    out: dict[str, object] = {}
    for name in msg.wire_fields:
        dt = msg.dtype[name]
        code = np.dtype(dt.base).char.replace("l", "q").replace("L", "Q")
        code = {"e": "f", "g": "d"}.get(code, code)
        if dt.shape:
            out[name] = [_value(code, rng, trial + j) for j in range(dt.shape[0])]
            if trial % 5 == 1:  # the agent's padding: trailing zeros cut on the wire
                out[name][dt.shape[0] // 2:] = [0] * (dt.shape[0] - dt.shape[0] // 2)
        else:
            out[name] = _value(code, rng, trial)
    return out


def test_struct_payloads_frame_to_pymavlinks_bytes_for_every_message_without_strings():
    rng = np.random.default_rng(11)
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=191)
    checked = 0
    for cls in sorted(mavlink.mavlink_map.values(), key=lambda c: c.id):
        msg = codec.spec(cls.msgname)
        if msg.has_strings:
            with pytest.raises(ValueError):
                codec.struct_payload(msg, {})
            continue
        for trial in range(6):
            fields = _fields(msg, rng, trial)
            if trial == 5:
                fields = dict.fromkeys(fields, 0) | {k: [0] * len(v) for k, v in fields.items() if isinstance(v, list)}
            mav.seq = (17 * trial + cls.id) % 256
            try:
                theirs = getattr(mav, cls.msgname.lower() + "_encode")(**fields).pack(mav)
            except Exception as exc:  # a value pymavlink's struct refuses: ours must refuse it too
                with pytest.raises(type(exc)):
                    codec.struct_payload(msg, fields)
                continue
            ours = codec.frame(msg, codec.struct_payload(msg, fields), mav.seq, 1, 191)
            assert ours == theirs, (cls.msgname, fields)
            checked += 1
    assert checked > 900  # the rest: values pymavlink refuses too (a float too large for a float32)


def test_the_agent_link_sends_what_mav_send_sends():
    vehicle = udp()
    port = vehicle.getsockname()[1]
    ours = CompanionLink(f"udpout:127.0.0.1:{port}", 3, 191, None, vehicle_sysid=3)
    theirs = CompanionLink(f"udpout:127.0.0.1:{port}", 3, 191, None, vehicle_sysid=3)
    try:
        nan = math.nan
        sent = [("SET_POSITION_TARGET_LOCAL_NED", {
                    "time_boot_ms": 1234, "target_system": 3, "target_component": 1, "coordinate_frame": 1,
                    "type_mask": 0x0DF8, "x": 1.25, "y": -7.5, "z": -10.0, "vx": 0.0, "vy": 0.0, "vz": 0.0,
                    "afx": 0.0, "afy": 0.0, "afz": 0.0, "yaw": 0.0, "yaw_rate": 0.0}),
                ("FLOCK_AGENT_BELIEF", {
                    "memory_digest": (1 << 64) - 5, "time_boot_ms": 99, "snapshot_id": 7, "activation_count": 3,
                    "leader_x": nan, "leader_y": nan, "target_x": 0.1, "target_y": -0.0, "destination_x": 1e-3,
                    "destination_y": 4.0, "rank": 2, "robot_count": 30, "suspected_count": 1, "flags": 6}),
                ("FLOCK_AGENT_SUSPECTED", {"snapshot_id": 7, "x": [1.5] + [0.0] * 19, "y": [-2.0] + [0.0] * 19,
                                           "part_index": 0, "part_count": 1, "count": 1}),
                ("COMMAND_LONG", {"target_system": 3, "target_component": 1, "command": 511, "confirmation": 0,
                                  "param1": 30.0, "param2": -1.0, "param3": 0.0, "param4": 0.0, "param5": 0.0,
                                  "param6": 0.0, "param7": 0.0}),
                ("HEARTBEAT", {"type": 18, "autopilot": 8, "base_mode": 0, "custom_mode": 0, "system_status": 4,
                               "mavlink_version": 3})]
        for k, (name, fields) in enumerate(sent * 60):  # the sequence number wraps
            ours.send(name, fields)
            theirs.mav.send(getattr(theirs.mav, name.lower() + "_encode")(**fields))
            a, b = vehicle.recvfrom(65535)[0], vehicle.recvfrom(65535)[0]
            assert a == b, (k, name)
        assert ours.mav.seq == theirs.mav.seq and ours.mav.total_bytes_sent == theirs.mav.total_bytes_sent
    finally:
        ours.close()
        theirs.close()
        vehicle.close()
