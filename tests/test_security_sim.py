"""A signed, enforced simulator against stock pymavlink clients over real UDP (docs/security.md)."""

from __future__ import annotations

import socket
import time

import pytest

from flock_mav.errors import ParameterError
from flock_mav.protocol.dialect import mavlink as M
from flock_mav.protocol.dialect import mavutil_connection
from flock_mav.protocol.link_security import KeyFileError, read_key, read_secret, write_key
from sim_vehicle.__main__ import build_parser, config_from_args
from sim_vehicle.config import Security, world_from_mapping
from sim_vehicle.control_interface import request
from sim_vehicle.testing import SimProcess

FORCE_DISARM = 21196


def gcs(port: int, key: bytes | None, sysid: int = 255, compid: int = 190):
    """A pymavlink ground station (MAVLink 2) on a ground link, signing with `key` if given."""
    c = mavutil_connection(f"udpout:127.0.0.1:{port}", source_system=sysid, source_component=compid)
    if key is not None:
        c.setup_signing(key, sign_outgoing=True)
    return c


def hello_until_heartbeat(c, timeout_s: float = 5.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        c.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        m = c.recv_match(type="HEARTBEAT", blocking=True, timeout=0.3)
        if m is not None and m.get_srcComponent() == 1:
            return m
    return None


def ack_of(c, command: int, timeout_s: float = 3.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        m = c.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.2)
        if m is not None and m.command == command:
            return m
    return None


@pytest.fixture(scope="module")
def secrets(tmp_path_factory):
    d = tmp_path_factory.mktemp("secrets")
    return write_key(d / "signing.key"), write_key(d / "control.token")


@pytest.fixture(scope="module")
def sim(secrets, tmp_path_factory):
    key_file, token_file = secrets
    args = ["--count", "2", "--speedup", "5", "--signing-key", str(key_file), "--sysid-enforce",
            "--control-token", str(token_file)]
    with SimProcess(args, tmp_path_factory.mktemp("sim")) as s:
        yield s
        assert s.alive(), s.stderr()
    assert s.returncode == 0


def status(sim, token_file) -> dict:
    rep = request(int(sim.info["control_port"]), {"op": "status"}, token=read_secret(token_file))
    assert rep["ok"], rep
    return rep


def test_a_signed_station_flies_and_strangers_are_refused_and_counted(sim, secrets):
    key_file, token_file = secrets
    key = read_key(key_file)
    port = sim.ground_port(1)
    owner = gcs(port, key)
    unsigned = gcs(port, None)
    wrong_key = gcs(port, bytes(32))
    stranger = gcs(port, key, sysid=77, compid=1)  # has the key, but SYSID_ENFORCE: not the GCS
    noise = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        hb = hello_until_heartbeat(owner)
        assert hb is not None and hb.get_srcSystem() == 2
        assert owner.mav.signing.goodsig_count > 0 and owner.mav.signing.badsig_count == 0  # the vehicle signs
        owner.set_mode("GUIDED")
        owner.mav.command_long_send(2, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        assert ack_of(owner, M.MAV_CMD_COMPONENT_ARM_DISARM).result == M.MAV_RESULT_ACCEPTED
        owner.mav.command_long_send(2, 1, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 0, 10)
        assert ack_of(owner, M.MAV_CMD_NAV_TAKEOFF).result == M.MAV_RESULT_ACCEPTED

        # unsigned and wrongly signed senders are never peers: they hear nothing, their commands do nothing
        for c in (unsigned, wrong_key):
            assert hello_until_heartbeat(c, 0.6) is None
            c.mav.command_long_send(2, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, FORCE_DISARM, 0, 0, 0, 0, 0)
            assert ack_of(c, M.MAV_CMD_COMPONENT_ARM_DISARM, 0.5) is None
        for _ in range(20):  # fresh source ports of noise never evict the station
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.sendto(b"x", ("127.0.0.1", port))
            s.close()
        noise.sendto(b"\xfd" + bytes(40), ("127.0.0.1", port))
        noise.settimeout(0.5)
        with pytest.raises(TimeoutError):
            noise.recvfrom(2048)
        # a signed stranger's forced disarm in flight: DENIED (SYSID_ENFORCE), the vehicle stays armed
        stranger.mav.command_long_send(2, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, FORCE_DISARM, 0, 0, 0, 0, 0)
        ack = ack_of(stranger, M.MAV_CMD_COMPONENT_ARM_DISARM)
        assert ack is not None and ack.result == M.MAV_RESULT_DENIED
        time.sleep(0.5)
        st = status(sim, token_file)
        v = st["vehicles"][1]
        assert v["armed"] and v["alt_m"] > 0.5, v
        assert hello_until_heartbeat(owner) is not None  # still paired, still served
        ground = v["link_security"]["ground"]
        r = ground["refused"]
        assert r["unsigned"] >= 2 and r["bad_signature"] >= 2 and r["sysid"] >= 1, ground
        assert ground["noise"] >= 20 and r["malformed"] + r["unknown_message"] >= 1, ground
        assert ground["denied_commands"] == 1 and ground["signed_out"] > 0
        assert st["link_security"]["denied_commands"] == 1
    finally:
        for c in (owner, unsigned, wrong_key, stranger):
            c.close()
        noise.close()


def test_the_control_interface_needs_the_token(sim, secrets):
    _, token_file = secrets
    port = int(sim.info["control_port"])
    for bad in (None, "0" * 64):
        rep = request(port, {"op": "crash", "vehicle": 0}, token=bad)
        assert not rep["ok"] and "unauthenticated" in rep["error"]
    st = status(sim, token_file)
    assert not st["vehicles"][0]["crashed"] and st["control_refused"] >= 2


def test_the_simulator_says_how_its_links_are_secured(sim):
    assert "links signed; SYSID_ENFORCE 1 SYSID_MYGCS 255" in sim.stdout() and "token required" in sim.stdout()


def test_a_pinned_unsigned_ground_link_keeps_its_station(tmp_path):
    key_file = write_key(tmp_path / "k")
    args = ["--count", "1", "--speedup", "5", "--signing-key", str(key_file), "--unsigned-ground",
            "--sysid-enforce", "--sysid-mygcs", "245"]
    with SimProcess(args, tmp_path / "sim") as sim:
        station = gcs(sim.ground_port(0), None, sysid=245)
        spoof = gcs(sim.ground_port(0), None, sysid=245)  # the same ids from another address
        other = gcs(sim.ground_port(0), None, sysid=255)
        try:
            assert hello_until_heartbeat(station) is not None
            assert hello_until_heartbeat(spoof, 0.6) is None and hello_until_heartbeat(other, 0.6) is None
            spoof.mav.command_long_send(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
            assert ack_of(spoof, M.MAV_CMD_COMPONENT_ARM_DISARM, 0.5) is None
            rep = sim.control("status")
            station_port = station.port.getsockname()[1]
            assert rep["vehicles"][0]["peers"]["ground"] == [f"127.0.0.1:{station_port}"]
            r = rep["vehicles"][0]["link_security"]["ground"]["refused"]
            assert r["unpaired"] >= 2 and r["sysid"] >= 1, r
            assert not rep["vehicles"][0]["armed"]
            # the companion link stays signed: an unsigned agent is refused there
            agent = mavutil_connection(f"udpout:127.0.0.1:{sim.companion_port(0)}", source_system=1,
                                       source_component=191)
            assert hello_until_heartbeat(agent, 0.6) is None
            agent.close()
        finally:
            for c in (station, spoof, other):
                c.close()
    assert "refused" in sim.stdout()


def test_non_loopback_bind_without_signing_is_refused_unless_insecure():
    with pytest.raises(ValueError, match="--insecure"):
        world_from_mapping({}, bind="0.0.0.0")
    assert world_from_mapping({}, bind="0.0.0.0", security=Security(insecure=True)).bind == "0.0.0.0"
    assert world_from_mapping({}, bind="0.0.0.0", security=Security(signing_key=bytes(32))).bind == "0.0.0.0"
    assert world_from_mapping({}, bind="127.0.0.2").bind == "127.0.0.2"
    with pytest.raises(ParameterError, match="--insecure"):
        config_from_args(build_parser().parse_args(["--bind", "0.0.0.0"]))
    assert config_from_args(build_parser().parse_args(["--bind", "0.0.0.0", "--insecure"])).bind == "0.0.0.0"


def test_key_files_others_can_read_and_stray_flags_are_refused_by_the_simulator(tmp_path):
    key_file = write_key(tmp_path / "k")
    assert config_from_args(build_parser().parse_args(["--signing-key", str(key_file)])).security.signing_key
    key_file.chmod(0o644)
    with pytest.raises(KeyFileError, match="chmod 600"):
        config_from_args(build_parser().parse_args(["--signing-key", str(key_file)]))
    with pytest.raises(ParameterError, match="--unsigned-ground"):
        config_from_args(build_parser().parse_args(["--unsigned-ground"]))
    with pytest.raises(ParameterError, match="sysid_mygcs"):
        config_from_args(build_parser().parse_args(["--sysid-mygcs", "0"]))


def test_sysid_enforce_and_mygcs_are_parameters_a_station_can_read(sim, secrets):
    key_file, _ = secrets
    c = gcs(sim.ground_port(0), read_key(key_file))
    try:
        assert hello_until_heartbeat(c) is not None
        got = {}
        for name in ("SYSID_ENFORCE", "SYSID_MYGCS"):
            c.mav.param_request_read_send(1, 1, name.encode(), -1)
            deadline = time.monotonic() + 3
            while name not in got and time.monotonic() < deadline:
                m = c.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.3)
                if m is not None and m.param_id == name:
                    got[name] = m.param_value
        assert got == {"SYSID_ENFORCE": 1.0, "SYSID_MYGCS": 255.0}
    finally:
        c.close()


def test_the_swarm_radio_signs_its_fixes_and_streams_them_only_to_agents_that_paired_with_the_key(tmp_path):
    key_file = write_key(tmp_path / "k")
    key = read_key(key_file)
    args = ["--count", "2", "--speedup", "5", "--perception", "telemetry", "--signing-key", str(key_file)]
    with SimProcess(args, tmp_path / "sim") as sim:
        port = int(sim.info["vehicles"][0]["swarm_port"])
        keyed, unsigned = gcs(port, key, sysid=1, compid=191), gcs(port, None, sysid=1, compid=191)
        noise = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            noise.sendto(b"\x00" * 30, ("127.0.0.1", port))
            deadline, fixes = time.monotonic() + 3, []
            while not fixes and time.monotonic() < deadline:
                for c in (keyed, unsigned):
                    c.mav.heartbeat_send(18, 8, 0, 0, 3)
                m = keyed.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=0.3)
                if m is not None:
                    fixes.append(m)
            assert fixes and fixes[0].get_srcSystem() == 2  # the neighbour's fix, through the radio, signed
            assert keyed.mav.signing.goodsig_count >= 1 and keyed.mav.signing.badsig_count == 0
            assert unsigned.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=0.6) is None
            noise.settimeout(0.3)
            with pytest.raises(TimeoutError):
                noise.recvfrom(2048)
            assert sim.control("status")["link_security"]["refused"]["unsigned"] >= 1
        finally:
            keyed.close()
            unsigned.close()
            noise.close()
