"""The agent's vehicle link: an answer's frames in one datagram, and only the messages it reads decoded."""

from __future__ import annotations

import time

from test_security_agent import KEY, udp

from flock_mav.agent.companion_link import MAX_BATCH_BYTES, CompanionLink
from flock_mav.protocol import codec
from flock_mav.protocol import link_security as ls
from flock_mav.protocol.dialect import parser
from flock_mav.protocol.peek import ids_of


def test_frames_written_in_a_batch_leave_in_order_in_one_signed_datagram():
    vehicle = udp()
    link = CompanionLink(f"udpout:127.0.0.1:{vehicle.getsockname()[1]}", 2, 191, KEY, vehicle_sysid=2)
    try:
        with link.batch():
            link.mav.heartbeat_send(18, 8, 0, 0, 4)
            link.mav.system_time_send(0, 1234)
            vehicle.settimeout(0.1)
            try:
                vehicle.recvfrom(65535)
                raise AssertionError("a frame left before the batch ended")
            except TimeoutError:
                pass
        vehicle.settimeout(2.0)
        data, _ = vehicle.recvfrom(65535)
        msgs, bad = codec.decode_datagram(parser(), data)
        assert [m.get_type() for m in msgs] == ["HEARTBEAT", "SYSTEM_TIME"] and bad == 0
        check = ls.LinkSecurity(KEY, ls.COMPANION_LINK_ID, ls.SysidPolicy(False, 255, 1), time.time)
        assert len(ls.split_frames(check.inbound(data).data)) == 2 and check.counters.signed_in == 2
        link.mav.heartbeat_send(18, 8, 0, 0, 3)  # outside a batch: at once, alone
        data, _ = vehicle.recvfrom(65535)
        assert [m.get_type() for m in codec.decode_datagram(parser(), data)[0]] == ["HEARTBEAT"]
    finally:
        link.close()
        vehicle.close()


def test_a_batch_too_big_for_one_datagram_is_split_between_frames():
    vehicle = udp()
    link = CompanionLink(f"udpout:127.0.0.1:{vehicle.getsockname()[1]}", 2, 191, None, vehicle_sysid=2)
    try:
        with link.batch():
            for k in range(20):  # FLOCK_AGENT_SUSPECTED: about 180 bytes each
                link.mav.flock_agent_suspected_send(k, [1.0] * 20, [2.0] * 20, 0, 1, 20)
        sizes, ids = [], []
        vehicle.settimeout(0.5)
        while len(ids) < 20:
            data, _ = vehicle.recvfrom(65535)
            sizes.append(len(data))
            ids += [m.snapshot_id for m in codec.decode_datagram(parser(), data)[0]]
        assert ids == list(range(20)) and len(sizes) > 1 and max(sizes) <= MAX_BATCH_BYTES
    finally:
        link.close()
        vehicle.close()


def test_frames_of_messages_not_read_are_counted_by_id_and_never_decoded():
    vehicle = udp()
    link = CompanionLink(f"udpout:127.0.0.1:{vehicle.getsockname()[1]}", 2, 191, None, vehicle_sysid=2,
                         reads=ids_of(("HEARTBEAT",)))
    try:
        link.sock.send(b"\0")  # the vehicle learns the agent's address
        _, agent = vehicle.recvfrom(65535)
        ch = codec.Channel(2, 1)
        vehicle.sendto(ch.pack("ATTITUDE") + ch.pack("HEARTBEAT", type=2) + ch.pack("ATTITUDE"), agent)
        got, deadline = [], time.monotonic() + 2
        while not got and time.monotonic() < deadline:
            m = link.recv_msg()
            if m is not None:
                got.append(m)
        assert [m.get_type() for m in got] == ["HEARTBEAT"]
        assert link.skipped == {codec.spec("ATTITUDE").msg_id: 2}
    finally:
        link.close()
        vehicle.close()
