"""Decoding only the messages a reader uses (flock_mav/protocol/peek.py)."""

from flock_mav.protocol import codec, peek
from flock_mav.protocol.dialect import mavlink, parser


def test_only_the_wanted_frames_are_decoded_and_the_others_are_counted_by_id():
    ch = codec.Channel(7, 1)
    data = (ch.pack("ATTITUDE", time_boot_ms=5, roll=0.5) + ch.pack("HEARTBEAT", type=2, custom_mode=4)
            + b"\x00junk" + ch.pack("SYS_STATUS") + ch.pack("FLOCK_LOOK", time_boot_ms=900, look_id=3))
    wanted = peek.ids_of(("HEARTBEAT", "FLOCK_LOOK"))
    msgs, bad, skipped = peek.decode_wanted(parser(), data, wanted)
    assert [m.get_type() for m in msgs] == ["HEARTBEAT", "FLOCK_LOOK"] and bad == 0
    assert msgs[0].custom_mode == 4 and msgs[1].look_id == 3 and msgs[1].get_srcSystem() == 7
    assert [peek.name_of(i) for i in skipped] == ["ATTITUDE", "SYS_STATUS"]
    every, _ = codec.decode_datagram(parser(), data)
    assert [m.get_type() for m in every] == ["ATTITUDE", "HEARTBEAT", "SYS_STATUS", "FLOCK_LOOK"]


def test_a_wanted_frame_with_a_bad_crc_is_counted_and_the_next_one_still_found():
    ch = codec.Channel(7, 1)
    broken = bytearray(ch.pack("HEARTBEAT", type=2))
    broken[-1] ^= 0xFF
    data = bytes(broken) + ch.pack("HEARTBEAT", type=3)
    msgs, bad, skipped = peek.decode_wanted(parser(), data, peek.ids_of(("HEARTBEAT",)))
    assert [m.type for m in msgs] == [3] and bad == 1 and skipped == []


def test_message_ids_are_read_from_mavlink_1_and_2_headers():
    v2 = codec.Channel(1, 1).pack("FLOCK_SNAPSHOT")
    assert peek.msg_id(v2, 0) == codec.spec("FLOCK_SNAPSHOT").msg_id > 255  # three id bytes
    enc = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    enc.WIRE_PROTOCOL_VERSION = "1.0"
    v1 = mavlink.MAVLink_heartbeat_message(2, 3, 0, 0, 4, 3).pack(enc, force_mavlink1=True)
    assert v1[0] == codec.STX_V1 and peek.msg_id(b"xx" + v1, 2) == 0
    assert peek.name_of(codec.spec("SYSTEM_TIME").msg_id) == "SYSTEM_TIME" and peek.name_of(99_999) == "UNKNOWN_99999"


def test_light_messages_hold_what_pymavlink_decodes_for_every_message_without_strings():
    import numpy as np

    from flock_mav.protocol import light

    rng = np.random.default_rng(3)
    checked = 0
    for mid, cls in sorted(mavlink.mavlink_map.items()):
        k = light.kind(mid)
        if k is None:
            continue
        spec = codec.spec(cls.msgname)
        for trial in range(4):
            raw = rng.integers(0, 256, spec.size, dtype=np.uint8)
            if trial == 1:
                raw[spec.size // 2:] = 0  # a payload cut short on the wire
            if trial == 2:
                raw[:] = 0
            incompat = codec.INCOMPAT_SIGNED if trial == 3 else 0
            f = codec.frame(spec, raw.tobytes(), trial, 9, 33, incompat) + (bytes(13) if incompat else b"")
            data = b"\x01" + f
            ours = peek.decode_wanted(parser(), data, {mid})[0]
            theirs = parser().decode(bytearray(f))
            assert len(ours) == 1 and ours[0].get_type() == theirs.get_type() == cls.msgname
            m = ours[0]
            assert (m.get_srcSystem(), m.get_srcComponent(), m.get_msgId()) == (9, 33, mid)
            for name in spec.wire_fields:
                a, b = getattr(m, name), getattr(theirs, name)
                assert type(a) is type(b) and np.array_equal(np.asarray(a), np.asarray(b), equal_nan=True), name
                assert np.asarray(a).tobytes() == np.asarray(b).tobytes(), name
            checked += 1
    assert checked > 400  # the common dialect's messages and ours


def test_a_light_message_with_a_bad_crc_is_bad_as_pymavlinks():
    ch = codec.Channel(7, 1)
    snap = bytearray(ch.pack("FLOCK_SNAPSHOT", time_boot_ms=5, count=1, part_count=1, x=[1.0] * 18))
    snap[12] ^= 0x40
    msgs, bad, _ = peek.decode_wanted(parser(), bytes(snap) + ch.pack("SYSTEM_TIME", time_boot_ms=9),
                                      peek.ids_of(("FLOCK_SNAPSHOT", "SYSTEM_TIME")))
    assert [m.get_type() for m in msgs] == ["SYSTEM_TIME"] and bad == 1 and msgs[0].time_boot_ms == 9
