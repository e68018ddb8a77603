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
