"""The signing layer against pymavlink's own signing, and its refusals (flock_mav/protocol/link_security.py)."""

from __future__ import annotations

import os
import stat

import pytest

from flock_mav.protocol import codec
from flock_mav.protocol import link_security as ls
from flock_mav.protocol.dialect import parser

KEY = ls.key_from_passphrase("correct horse battery staple")
NOW_S = 1_800_000_000.0


class Clock:
    """A settable clock (seconds, Unix)."""

    def __init__(self, t: float = NOW_S) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


def pymavlink_signer(key: bytes, sysid: int = 255, compid: int = 190, link_id: int = 0, t: float = NOW_S):
    mav = parser(sysid, compid)
    mav.signing.secret_key = key
    mav.signing.link_id = link_id
    mav.signing.sign_outgoing = True
    mav.signing.timestamp = ls.timestamp_of(t)
    return mav


def heartbeat(mav) -> bytes:
    return bytes(mav.heartbeat_encode(6, 8, 0, 0, 4).pack(mav))


def unsigned(sysid: int = 255, compid: int = 190, name: str = "HEARTBEAT", **fields) -> bytes:
    return codec.Channel(sysid, compid).pack(name, **fields)


def guard(key: bytes | None = KEY, clock: Clock | None = None, **kw) -> ls.LinkSecurity:
    return ls.LinkSecurity(key, 1, ls.SysidPolicy(**kw.pop("policy", {})), clock or Clock(), **kw)


def test_pymavlink_signed_frames_verify_in_ours_and_ours_in_pymavlink():
    frame = heartbeat(pymavlink_signer(KEY))
    g = guard()
    assert g.inbound(frame, ("127.0.0.1", 5)).data == frame
    assert g.counters.signed_in == 1 and g.counters.accepted == 1

    ours = ls.Signer(KEY, 3, Clock()).sign(unsigned(7, 1))
    assert ours[2] & 0x01 and len(ours) == len(unsigned(7, 1)) + 13 and ours[-13] == 3
    rx = parser()
    rx.signing.secret_key = KEY
    msg = rx.decode(bytearray(ours))  # raises on a bad signature (no unsigned callback)
    assert msg.get_type() == "HEARTBEAT" and rx.signing.badsig_count == 0 and rx.signing.goodsig_count == 1


def test_our_signature_equals_pymavlinks_for_the_same_frame_and_timestamp():
    mav = pymavlink_signer(KEY, sysid=7, compid=1, link_id=2)
    ts = mav.signing.timestamp
    theirs = heartbeat(mav)
    s = ls.Signer(KEY, 2, Clock(0.0))
    s.timestamp = ts - 1
    mine = s.sign(unsigned(7, 1, "HEARTBEAT", type=6, autopilot=8, base_mode=0, custom_mode=0, system_status=4,
                                mavlink_version=3))
    assert mine == theirs


def test_bad_signature_unsigned_replayed_and_stale_are_refused_and_counted():
    clock = Clock()
    g = guard(clock=clock)
    src = ("127.0.0.1", 5)
    wrong = heartbeat(pymavlink_signer(ls.key_from_passphrase("a random key")))
    assert g.inbound(wrong, src).data == b""
    assert g.inbound(unsigned(), src).data == b""
    good = heartbeat(pymavlink_signer(KEY))
    assert g.inbound(good, src).data == good
    assert g.inbound(good, src).data == b""  # the same frame again: its timestamp is not newer
    stale = heartbeat(pymavlink_signer(KEY, sysid=9, t=NOW_S - 61))  # a new stream, a minute and more old
    assert g.inbound(stale, src).data == b""
    fresh = heartbeat(pymavlink_signer(KEY, sysid=9, t=NOW_S - 59))
    assert g.inbound(fresh, src).data == fresh
    r = g.counters.refused
    assert (r["bad_signature"], r["unsigned"], r["replayed"], r["stale"]) == (1, 1, 1, 1)
    assert g.counters.accepted == 2
    assert g.peer_list() == [src]


def test_a_forged_frame_does_not_advance_its_stream():
    """pymavlink stores a stream's timestamp before checking the signature; ours only after."""
    g = guard()
    mav = pymavlink_signer(KEY)
    good = heartbeat(mav)
    forged = bytearray(heartbeat(pymavlink_signer(KEY, t=NOW_S + 3600)))
    forged[-1] ^= 0xFF
    assert g.inbound(bytes(forged)).data == b""
    assert g.inbound(good).data == good


def test_radio_status_passes_unsigned_as_ardupilot_lets_it():
    g = guard()
    radio = unsigned(51, 68, "RADIO_STATUS", rssi=100)
    assert g.inbound(radio).data == radio


def test_noise_and_bad_crc_never_make_a_peer():
    g = guard(key=None)
    assert g.inbound(b"x", ("127.0.0.1", 1)).data == b""
    bad = bytearray(unsigned())
    bad[-1] ^= 1
    assert g.inbound(bytes(bad), ("127.0.0.1", 2)).data == b""
    assert g.peer_list() == []
    assert g.counters.noise == 1 and g.counters.refused["malformed"] == 1
    hb = unsigned()
    assert g.inbound(b"junk" + hb, ("127.0.0.1", 3)).data == hb  # a valid frame after garbage still counts
    assert g.peer_list() == [("127.0.0.1", 3)]


def test_unsigned_link_takes_signed_frames_of_any_key():
    g = guard(key=None)
    frame = heartbeat(pymavlink_signer(ls.key_from_passphrase("whatever")))
    assert g.inbound(frame).data == frame


def test_sysid_enforce_accepts_the_ground_station_and_own_components_only():
    g = guard(key=None, policy={"enforce": True, "my_gcs": 245, "own_sysid": 3})
    for ok in (unsigned(245, 190), unsigned(3, 191)):
        assert g.inbound(ok).data == ok
    cmd = unsigned(77, 1, "COMMAND_LONG", target_system=3, target_component=1, command=400, param1=0, param2=21196)
    verdict = g.inbound(cmd + unsigned(77, 1))
    assert verdict.data == b"" and verdict.denied == [cmd]
    assert g.counters.refused["sysid"] == 2 and g.counters.denied_commands == 1
    off = guard(key=None, policy={"enforce": False, "own_sysid": 3})
    assert off.inbound(cmd).data == cmd


def test_a_pinned_link_keeps_its_station_until_it_falls_silent():
    clock = Clock()
    g = guard(key=None, clock=clock, pin=True)
    a, b = ("127.0.0.1", 1000), ("127.0.0.1", 2000)
    hb = unsigned()
    assert g.inbound(hb, a).data == hb
    assert g.inbound(hb, b).data == b""
    assert g.counters.refused["unpaired"] == 1 and g.peer_list() == [a]
    clock.t += ls.PEER_SILENCE_S + 0.1
    assert g.inbound(hb, b).data == hb
    assert g.peer_list() == [b]


def test_peers_are_bounded_and_the_least_recently_heard_goes():
    g = guard(key=None, max_peers=2)
    hb = unsigned()
    for port in (1, 2, 1, 3):
        g.inbound(hb, ("127.0.0.1", port))
    assert g.peer_list() == [("127.0.0.1", 1), ("127.0.0.1", 3)]


def test_signed_out_timestamps_increase_even_when_the_clock_stands_still():
    s = ls.Signer(KEY, 0, Clock())
    stamps = [int.from_bytes(s.sign(unsigned())[-12:-6], "little") for _ in range(3)]
    assert stamps[0] == ls.timestamp_of(NOW_S) and stamps == sorted(set(stamps))


def test_a_signed_datagram_of_several_frames_keeps_them_all():
    s = ls.Signer(KEY, 0, Clock())
    data = s.sign_datagram(unsigned() + unsigned(1, 1))
    g = guard()
    assert g.inbound(data).data == data and g.counters.accepted == 2


def test_key_file_is_owner_only_and_matches_mavproxys_passphrase_hash(tmp_path):
    p = ls.write_key(tmp_path / "signing.key")
    assert stat.S_IMODE(p.stat().st_mode) == 0o600
    passphrase = p.read_text(encoding="ascii").strip()
    assert len(passphrase) == 64
    import hashlib

    assert ls.read_key(p) == hashlib.sha256(passphrase.encode("ascii")).digest()
    with pytest.raises(FileExistsError):
        ls.write_key(p)
    os.chmod(p, 0o644)
    with pytest.raises(ls.KeyFileError, match="readable or writable by others"):
        ls.read_key(p)
    empty = tmp_path / "empty.key"
    empty.write_text("\n")
    empty.chmod(0o600)
    with pytest.raises(ls.KeyFileError, match="one non-empty line"):
        ls.read_key(empty)
    with pytest.raises(ls.KeyFileError, match="cannot read"):
        ls.read_key(tmp_path / "missing.key")


def test_bad_keys_and_frames_are_refused_clearly():
    with pytest.raises(ValueError, match="32 bytes"):
        ls.Signer(b"short", 0, Clock())
    with pytest.raises(ValueError, match="link id"):
        ls.Signer(KEY, 256, Clock())
    s = ls.Signer(KEY, 0, Clock())
    with pytest.raises(ValueError, match="unsigned MAVLink 2"):
        s.sign(s.sign(unsigned()))


def test_a_busy_signer_reads_its_clock_every_few_frames_and_never_goes_back():
    clock = Clock()
    s = ls.Signer(KEY, 0, clock, clock_every=4)
    stamps = []
    for _ in range(8):
        stamps.append(int.from_bytes(s.sign(unsigned())[-12:-6], "little"))
        clock.t += 1.0
    base = ls.timestamp_of(NOW_S)
    assert stamps[:4] == [base, base + 1, base + 2, base + 3]
    assert stamps[4] == ls.timestamp_of(NOW_S + 4.0) and stamps == sorted(set(stamps))
    clock.t = NOW_S - 3600  # a clock stepped back: timestamps still increase
    assert int.from_bytes(s.sign(unsigned())[-12:-6], "little") > stamps[-1]


def test_the_fast_path_equals_signing_a_whole_frame():
    a, b = ls.Signer(KEY, 1, Clock()), ls.Signer(KEY, 1, Clock())
    msg = codec.spec("HEARTBEAT")
    body = codec.payload(msg, {"type": 2, "autopilot": 3})
    assert a.append(codec.frame(msg, body, 7, 3, 1, codec.INCOMPAT_SIGNED)) == b.sign(codec.frame(msg, body, 7, 3, 1))


def test_signing_a_batch_equals_signing_frame_by_frame_and_pymavlink_verifies_it():
    clock_a, clock_b = Clock(), Clock()
    a, b = ls.Signer(KEY, 1, clock_a, clock_every=4), ls.Signer(KEY, 1, clock_b, clock_every=4)
    msg = codec.spec("ATTITUDE")
    frames = [codec.frame(msg, codec.payload(msg, {"time_boot_ms": k, "roll": 0.1 * k}), k, 3, 1,
                          codec.INCOMPAT_SIGNED) for k in range(11)]
    one_by_one = []
    for batch in (frames[:3], frames[3:10], frames[10:]):
        one_by_one += [a.append(f) for f in batch]
        clock_a.t += 2.0
        assert b.append_all(batch) == one_by_one[-len(batch):]
        clock_b.t += 2.0
    mav = parser(255, 190)
    mav.signing.secret_key = KEY
    mav.signing.link_id = 0
    mav.signing.timestamp = ls.timestamp_of(NOW_S)
    for f in one_by_one:  # pymavlink checks our signatures (and their timestamps' order)
        m = mav.decode(bytearray(f))
        assert m.get_type() == "ATTITUDE" and mav.signing.badsig_count == 0


def test_review_counts_signed_frames_and_reads_the_runs_refusals():
    import numpy as np

    from flock_mav.review.link_security import run_refusals, signed_mask

    frames = [unsigned(), ls.Signer(KEY, 0, Clock()).sign(unsigned())]
    data = b"".join(frames)
    mask = signed_mask(data, np.array([10, len(frames[0]) + 10]), np.array([2, 2]))
    assert mask.tolist() == [False, True]
    summary = {"final_status": {"link_security": ls.LinkCounters(refused={**dict.fromkeys(ls.CAUSES, 0),
                                                                           "replayed": 2, "sysid": 1}).as_dict(),
                                "control_refused": 3}}
    got = run_refusals(summary)
    assert got is not None and got["refused_total"] == 3 and got["control_requests_refused"] == 3
    assert run_refusals({"final_status": {}}) is None and run_refusals(None) is None


def test_a_new_key_never_takes_a_links_timestamps_back():
    """SETUP_SIGNING mid-stream: a peer keeps its replay state per (sysid, compid, link id) whatever the key
    (pymavlink does), so the link's first frame under the new key must still be stamped after its last."""
    clock = Clock()
    g = guard(clock=clock, clock_every=16)
    burst = [g.outbound(unsigned(1, 1)) for _ in range(20)]  # a bundle in one instant: stamps run ahead
    assert int.from_bytes(burst[-1][-12:-6], "little") > ls.timestamp_of(clock.t)
    mav = parser(255, 190)  # the ground station
    mav.signing.secret_key = KEY
    for f in burst:
        assert mav.decode(bytearray(f)).get_type() == "HEARTBEAT"
    new_key = ls.key_from_passphrase("another")
    g.set_key(new_key, 0)
    mav.signing.secret_key = new_key  # it took the new key too (MAVProxy's `signing setup`)
    first = g.outbound(unsigned(1, 1))
    assert mav.decode(bytearray(first)).get_type() == "HEARTBEAT"  # not refused as a replay
    g.set_key(None)  # signing off, then on again: still after
    g.set_key(KEY, 0)
    assert int.from_bytes(g.outbound(unsigned(1, 1))[-12:-6], "little") > int.from_bytes(first[-12:-6], "little")
