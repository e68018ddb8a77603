"""The agent's companion link: a connected socket through the link-security layer (real UDP, one process)."""

from __future__ import annotations

import socket
import time

import pytest

from flock_mav.agent.companion_link import CompanionLink, parse_address
from flock_mav.errors import ParameterError
from flock_mav.protocol import codec
from flock_mav.protocol import link_security as ls

KEY = ls.key_from_passphrase("mission key")


def udp() -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.settimeout(2.0)
    return s


def heartbeat(sysid: int = 2, compid: int = 1) -> bytes:
    return codec.Channel(sysid, compid).pack("HEARTBEAT", type=2, autopilot=3)


def drain(link: CompanionLink, wait_s: float = 0.3) -> list:
    out, deadline = [], time.monotonic() + wait_s
    while time.monotonic() < deadline:
        m = link.recv_msg()
        if m is not None:
            out.append(m)
        else:
            time.sleep(0.01)
    return out


def test_only_the_vehicle_signed_frames_of_its_own_system_reach_the_agent():
    vehicle, other = udp(), udp()
    link = CompanionLink(f"udpout:127.0.0.1:{vehicle.getsockname()[1]}", 2, 191, KEY, vehicle_sysid=2)
    try:
        link.mav.heartbeat_send(18, 8, 0, 0, 3)  # the agent says hello: the vehicle learns its address
        hello, agent_addr = vehicle.recvfrom(65535)
        assert ls.Verifier(KEY, time.time).check(hello) is None and hello[5:7] == bytes((2, 191))
        signer = ls.Signer(KEY, 1, time.time)
        vehicle.sendto(signer.sign(heartbeat()), agent_addr)
        got = drain(link)
        assert [m.get_type() for m in got] == ["HEARTBEAT"] and got[0].get_srcSystem() == 2
        # signed with the key, but from another address than the vehicle: the kernel drops it
        other.sendto(ls.Signer(KEY, 1, time.time).sign(heartbeat(2, 1)), agent_addr)
        vehicle.sendto(heartbeat(), agent_addr)  # unsigned
        vehicle.sendto(signer.sign(heartbeat(3, 1)), agent_addr)  # another vehicle's system id
        vehicle.sendto(ls.Signer(bytes(32), 1, time.time).sign(heartbeat()), agent_addr)  # another key
        assert drain(link) == []
        r = link.security.counters.refused
        assert (r["unsigned"], r["sysid"], r["bad_signature"]) == (1, 1, 1)
        assert link.security.counters.accepted == 1 and link.security.counters.signed_out == 1
    finally:
        link.close()
        vehicle.close()
        other.close()


def test_udpin_pairs_with_the_first_valid_sender_and_then_hears_no_one_else():
    probe = udp()
    port = probe.getsockname()[1]
    probe.close()
    link = CompanionLink(f"udpin:127.0.0.1:{port}", 2, 191, None, vehicle_sysid=2)
    vehicle, noise = udp(), udp()
    try:
        noise.sendto(b"garbage", ("127.0.0.1", port))
        vehicle.sendto(heartbeat(), ("127.0.0.1", port))
        assert [m.get_type() for m in drain(link)] == ["HEARTBEAT"]
        link.mav.heartbeat_send(18, 8, 0, 0, 3)
        assert vehicle.recvfrom(65535)[0][5:7] == bytes((2, 191))
        noise.sendto(heartbeat(), ("127.0.0.1", port))
        assert drain(link) == []
        assert link.security.counters.noise == 1
    finally:
        link.close()
        vehicle.close()
        noise.close()


def test_bad_connection_strings_are_refused_clearly():
    with pytest.raises(ParameterError, match="udpout:HOST:PORT"):
        parse_address("tcp:127.0.0.1:5760")
    with pytest.raises(ParameterError, match="udpout:HOST:PORT"):
        parse_address("udpout:127.0.0.1")
    import argparse

    from flock_mav.agent.cli import add_arguments, build_core
    from flock_mav.agent.shell import AgentProcess

    p = argparse.ArgumentParser()
    add_arguments(p)
    core = build_core(p.parse_args(["--connect", "tcp:127.0.0.1:1", "--algorithm", "ft", "--altitude", "10"]))
    with pytest.raises(ParameterError, match="--signing-key"):
        AgentProcess(core, "tcp:127.0.0.1:1", signing_key=KEY)


def test_the_swarm_link_takes_signed_fixes_of_any_neighbour_and_refuses_unsigned_ones():
    radio = udp()
    link = CompanionLink(f"udpout:127.0.0.1:{radio.getsockname()[1]}", 2, 191, KEY, None, ls.SWARM_LINK_ID)
    try:
        link.mav.heartbeat_send(18, 8, 0, 0, 3)
        hello, agent_addr = radio.recvfrom(65535)
        assert hello[-13] == ls.SWARM_LINK_ID and ls.Verifier(KEY, time.time).check(hello) is None
        fix = codec.Channel(5, 1).pack("GLOBAL_POSITION_INT", lat=1, lon=2)
        radio.sendto(ls.Signer(KEY, ls.SWARM_LINK_ID, time.time).sign(fix), agent_addr)
        radio.sendto(fix, agent_addr)  # a forged, unsigned fix
        got = drain(link)
        assert [(m.get_type(), m.get_srcSystem()) for m in got] == [("GLOBAL_POSITION_INT", 5)]
        assert link.security.counters.refused["unsigned"] == 1
    finally:
        link.close()
        radio.close()
