"""flock_mav.protocol: dialect, framing, frames, ports, identities, geodesy, snapshots on the wire, tlogs."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from pymavlink.generator import mavparse

from flock_mav.errors import ParameterError
from flock_mav.protocol import codec, frames, geodesy, identity, ports, snapshot, tlog, units
from flock_mav.protocol.dialect import mavlink, parser
from flock_mav.protocol.generate import DIALECT_XML, GENERATED, generate, pymavlink_definitions
from flock_mav.protocol.modes import CopterMode, mode_name

OUR_IDS = range(52100, 60000)


def test_generated_module_matches_the_dialect_xml():
    """Our messages in the committed module have exactly the XML's ids, fields and CRC extras."""
    xml = mavparse.MAVXML(str(DIALECT_XML), mavparse.PROTOCOL_2_0)
    assert xml.message, "the dialect defines messages"
    for m in xml.message:
        assert m.id in OUR_IDS
        cls = mavlink.mavlink_map[m.id]
        assert cls.msgname == m.name
        assert cls.crc_extra == m.crc_extra
        assert list(cls.fieldnames) == [f.name for f in m.fields]


def test_generated_module_is_what_mavgen_makes_now(tmp_path):
    """Regenerating from the XML with the installed pymavlink gives the committed file byte for byte."""
    out = generate(tmp_path / "flockmav.py")
    assert out.read_bytes() == GENERATED.read_bytes(), "run `python -m flock_mav.protocol.generate`"
    assert (pymavlink_definitions() / "common.xml").exists()


def test_our_ids_are_free_in_common_and_ardupilotmega():
    from pymavlink.dialects.v20 import ardupilotmega

    for m in mavparse.MAVXML(str(DIALECT_XML), mavparse.PROTOCOL_2_0).message:
        assert m.id not in ardupilotmega.mavlink_map


@pytest.mark.parametrize(
    ("name", "fields"),
    [
        (
            "HEARTBEAT",
            {"type": 2, "autopilot": 3, "base_mode": 217, "custom_mode": 4, "system_status": 4, "mavlink_version": 3},
        ),
        ("LOCAL_POSITION_NED", {"time_boot_ms": 7, "x": 1.5, "y": -2.0, "z": -10.0, "vx": 0.1, "vy": 0.0, "vz": 0.0}),
        ("STATUSTEXT", {"severity": 4, "text": "Arm: Mode not armable"}),
        (
            "PARAM_VALUE",
            {"param_id": "WPNAV_SPEED", "param_value": 500.0, "param_type": 9, "param_count": 3, "param_index": 1},
        ),
        ("COMMAND_ACK", {"command": 400, "result": 0, "target_system": 255, "target_component": 190}),
        ("HOME_POSITION", {"latitude": -353632610, "longitude": 1491652300, "altitude": 584000, "q": (1, 0, 0, 0)}),
    ],
)
def test_fast_encoder_gives_pymavlink_frames_byte_for_byte(name, fields):
    mav = parser(7, 1)
    mav.seq = 5
    cls = mavlink.mavlink_map[getattr(mavlink, f"MAVLINK_MSG_ID_{name}")]
    values = {}
    for f, ctype in zip(cls.fieldnames, cls.fieldtypes, strict=True):
        length = cls.array_lengths[cls.ordered_fieldnames.index(f)]
        v = fields.get(f, 0)
        if ctype == "char":
            v = v.encode() if v else b""
        elif length and not isinstance(v, tuple | list):
            v = [v] * length
        values[f] = v
    expected = cls(**values).pack(mav)
    ch = codec.Channel(7, 1)
    ch.seq = 5
    assert ch.pack(name, **fields) == expected


def test_batch_payloads_equal_single_payloads():
    spec = codec.spec("LOCAL_POSITION_NED")
    recs = np.zeros(3, dtype=spec.dtype)
    recs["x"] = [1.0, 2.0, 0.0]
    recs["time_boot_ms"] = [5, 6, 7]
    for rec, p in zip(recs, codec.payloads(spec, recs), strict=True):
        assert p == codec.payload(spec, {"x": rec["x"], "time_boot_ms": rec["time_boot_ms"]})


def test_payload_rejects_unknown_fields():
    with pytest.raises(KeyError):
        codec.payload(codec.spec("HEARTBEAT"), {"no_such_field": 1})


def test_decoder_finds_every_valid_frame_among_garbage():
    ch = codec.Channel(3, 1)
    a = ch.pack("HEARTBEAT", type=2, autopilot=3)
    b = ch.pack("LOCAL_POSITION_NED", x=4.0)
    bad_crc = bytearray(ch.pack("LOCAL_POSITION_NED", x=5.0))
    bad_crc[-1] ^= 0xFF
    unknown_flags = bytearray(a)
    unknown_flags[2] = 0x80
    data = b"\x00\xfd\x05junk" + a + bytes(bad_crc) + bytes(unknown_flags) + b"\xfe\x03" + b + a[:7]
    msgs, bad = codec.decode_datagram(parser(), data)
    assert [m.get_type() for m in msgs] == ["HEARTBEAT", "LOCAL_POSITION_NED"]
    assert msgs[1].x == 4.0
    assert bad >= 1


def test_decoder_reads_mavlink1_frames():
    mav1 = parser(9, 1)
    msg = mav1.heartbeat_encode(2, 3, 0, 0, 0)
    frame = msg.pack(mav1, force_mavlink1=True)
    assert frame[0] == codec.STX_V1
    msgs, bad = codec.decode_datagram(parser(), frame)
    assert [m.get_type() for m in msgs] == ["HEARTBEAT"] and bad == 0


def test_frames_swap_axes_once_and_round_trip():
    ned = np.array([[10.0, 3.0, -5.0], [-1.0, 2.0, 0.0]])
    xy = frames.ned_to_thesis(ned)
    assert xy.tolist() == [[3.0, 10.0], [2.0, -1.0]]  # x east, y north
    assert frames.thesis_to_ned(xy).tolist() == [[10.0, 3.0], [-1.0, 2.0]]
    assert frames.thesis_to_ned(xy, -5.0)[0].tolist() == [10.0, 3.0, -5.0]


@pytest.mark.parametrize("yaw_deg", [0.0, 90.0, -135.0, 200.0])
def test_body_frame_rotation_round_trips(yaw_deg):
    yaw = math.radians(yaw_deg)
    n, e = frames.body_to_ned(2.0, 1.0, yaw)
    assert frames.ned_to_body(n, e, yaw) == pytest.approx((2.0, 1.0))
    if yaw_deg == 90.0:  # facing east, forward is east and right is south
        assert (n, e) == pytest.approx((-1.0, 2.0))


def test_ports_follow_the_sitl_convention():
    assert ports.DEFAULT_BASE_PORT == 5760
    assert [ports.ground_port(5760, i) for i in range(3)] == [5760, 5770, 5780]
    assert [ports.companion_port(5760, i) for i in range(3)] == [5761, 5771, 5781]
    assert ports.control_port(5760) == 5762
    assert ports.highest_port(5760, 3) == 5781


def test_sysids_are_index_plus_one_and_truth_ids_stay_unique_beyond_254():
    assert [identity.sysid(i) for i in range(3)] == [1, 2, 3]
    assert identity.sysid(253) == 254
    seen = {(identity.sysid(i), identity.truth_compid(i)) for i in range(600)}
    assert len(seen) == 600
    assert all(identity.truth_index(identity.sysid(i), identity.truth_compid(i)) == i for i in range(600))
    assert max(identity.sysid(i) for i in range(600)) <= 254


def test_tangent_plane_round_trips_and_scales():
    plane = geodesy.TangentPlane(geodesy.GeoPoint(-35.363261, 149.165230, 584.0))
    lat, lon, alt = plane.to_global(100.0, -50.0, -10.0)
    assert alt == pytest.approx(594.0)
    assert lat > -35.363261 and lon < 149.165230
    assert plane.to_local(lat, lon, alt) == pytest.approx((100.0, -50.0, -10.0), abs=1e-6)
    n = np.array([0.0, 500.0])
    out = plane.to_local(*plane.to_global(n, n, n))
    assert np.allclose(np.array(out), [n, n, n], atol=1e-6)
    # one degree of latitude is about 111.3 km on ArduPilot's sphere
    assert plane.to_local(-34.363261, 149.165230)[0] == pytest.approx(111318.8, rel=1e-4)


def test_geopoint_rejects_bad_coordinates():
    with pytest.raises(ParameterError, match="lat_deg"):
        geodesy.GeoPoint(95.0, 0.0, 0.0)
    with pytest.raises(ParameterError, match="alt_m"):
        geodesy.GeoPoint(0.0, 0.0, float("nan"))


def test_units():
    assert units.deg_to_e7(-35.3632611) == -353632611
    assert units.e7_to_deg(1491652300) == pytest.approx(149.16523)
    assert units.m_to_mm(1.2345) == 1234 or units.m_to_mm(1.2345) == 1235
    assert units.rad_to_cdeg(-math.pi / 2) == 27000


def test_copter_modes():
    assert CopterMode.GUIDED == 4 and CopterMode.LOITER == 5 and CopterMode.BRAKE == 17
    assert mode_name(9) == "LAND" and mode_name(99) == "MODE(99)"


def _wire(parts: np.ndarray) -> list:
    ch = codec.Channel(1, 1)
    mav = parser()
    return [
        mav.decode(bytearray(ch.pack_payload(snapshot.SNAPSHOT, p))) for p in codec.payloads(snapshot.SNAPSHOT, parts)
    ]


def _snap(n_robots: int, n_obstacles: int = 0, sid: int = 1) -> snapshot.WireSnapshot:
    rng = np.random.default_rng(n_robots)
    return snapshot.WireSnapshot(
        sid,
        1234,
        np.array([1.0, 2.0, -10.0]),
        rng.uniform(-50, 50, (n_robots, 3)),
        rng.uniform(-50, 50, (n_obstacles, 3)),
    )


@pytest.mark.parametrize(("robots", "obstacles", "parts"), [(0, 0, 1), (1, 0, 1), (18, 0, 1), (19, 0, 2), (40, 3, 3)])
def test_snapshot_split_and_assemble_round_trip(robots, obstacles, parts):
    snap = _snap(robots, obstacles)
    msgs = _wire(snapshot.split(snap))
    assert len(msgs) == parts
    a = snapshot.Assembler()
    done = [a.add(m) for m in msgs]
    assert all(d is None for d in done[:-1]) and done[-1] is not None
    out = done[-1]
    assert out.snapshot_id == 1 and out.time_boot_ms == 1234
    assert np.allclose(out.own_ned, snap.own_ned, atol=1e-5)
    assert np.allclose(out.robots_ned, snap.robots_ned, atol=1e-4)
    assert np.allclose(out.obstacles_ned, snap.obstacles_ned, atol=1e-4)


def test_assembler_accepts_parts_in_any_order():
    msgs = _wire(snapshot.split(_snap(50)))
    a = snapshot.Assembler()
    got = [a.add(m) for m in reversed(msgs)]
    assert got[-1] is not None and len(got[-1].robots_ned) == 50


def test_assembler_drops_partial_and_malformed_snapshots():
    a = snapshot.Assembler()
    first = _wire(snapshot.split(_snap(40, sid=1)))
    second = _wire(snapshot.split(_snap(5, sid=2)))
    assert a.add(first[0]) is None
    assert a.add(second[0]) is not None  # snapshot 1 never completes: dropped
    assert a.dropped == 1
    assert a.add(second[0]) is None and a.repeats == 1 and a.malformed == 0  # resent, already delivered
    bad = _wire(snapshot.split(_snap(5, sid=3)))[0]
    bad.count = 9  # says 9 entries where the totals say 5
    assert a.add(bad) is None and a.malformed == 1
    nan = _wire(snapshot.split(_snap(5, sid=4)))[0]
    nan.x[0] = float("nan")
    assert a.add(nan) is None and a.malformed == 2
    assert a.completed == 1


def test_assembler_reopened_assembles_a_resent_snapshot_again():
    a = snapshot.Assembler()
    parts = _wire(snapshot.split(_snap(40, sid=7)))
    assert [a.add(m) is not None for m in parts] == [False] * (len(parts) - 1) + [True]
    assert all(a.add(m) is None for m in parts) and a.repeats == len(parts)
    a.reopen()
    again = [a.add(m) for m in parts]
    assert again[-1] is not None and again[-1].snapshot_id == 7 and a.completed == 2


def test_tlog_records_read_back_and_survive_truncation(tmp_path):
    path = tmp_path / "t.tlog"
    w = tlog.TlogWriter(path)
    ch = codec.Channel(2, 1)
    for k in range(10):
        w.add(1_700_000_000_000_000 + k, ch.pack("LOCAL_POSITION_NED", time_boot_ms=k, x=float(k)))
    w.close()
    recs = list(tlog.read_records(path))
    assert [t for t, _ in recs] == [1_700_000_000_000_000 + k for k in range(10)]
    data = path.read_bytes()
    cut = tmp_path / "cut.tlog"
    cut.write_bytes(data[: len(data) - 7])
    msgs = list(tlog.read_messages(cut, parser()))
    assert [m.x for _, m in msgs] == [float(k) for k in range(9)]
    assert struct.unpack(">Q", data[:8])[0] == 1_700_000_000_000_000


def test_tlog_is_readable_with_stock_mavutil(tmp_path):
    from pymavlink import mavutil

    path = tmp_path / "t.tlog"
    w = tlog.TlogWriter(path)
    ch = codec.Channel(5, 1)
    w.add(1_700_000_000_000_000, ch.pack("HEARTBEAT", type=2, autopilot=3))
    w.add(1_700_000_000_500_000, ch.pack("GLOBAL_POSITION_INT", lat=10, lon=20, relative_alt=3000))
    w.close()
    log = mavutil.mavlink_connection(str(path))
    m1 = log.recv_match(type="HEARTBEAT")
    m2 = log.recv_match(type="GLOBAL_POSITION_INT")
    assert m1.get_srcSystem() == 5 and m2.relative_alt == 3000
    assert m2._timestamp == pytest.approx(1_700_000_000.5)
