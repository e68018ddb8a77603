"""SETUP_SIGNING (MAVLink message 256) as ArduPilot takes it: from the ground station only, never while armed,
once signing is on only over a signed link; the key goes to every link at once and into the vehicle's storage
(owner-only), the vehicle starts with a stored key, and the all-zero key with timestamp 0 turns signing off."""

from __future__ import annotations

import math
import stat
import time

import pytest
from test_security_sim import gcs, hello_until_heartbeat

from flock_mav.protocol import codec
from flock_mav.protocol.dialect import mavlink as M
from flock_mav.protocol.dialect import parser
from flock_mav.protocol.link_security import (
    KeyFileError,
    LinkSecurity,
    StoredKey,
    SysidPolicy,
    load_stored_key,
    read_key,
    save_stored_key,
    timestamp_of,
    write_key,
)
from sim_vehicle.config import SimConfig
from sim_vehicle.links import KeyStore, LinkPort, SinkEndpoint, stored_key_path
from sim_vehicle.telemetry import LINK_COMPANION, LINK_GROUND
from sim_vehicle.testing import CoreHarness, SimProcess

KEY_B = bytes(range(32))


def statustexts(c, timeout_s: float = 3.0) -> list[str]:
    """The STATUSTEXTs a pymavlink connection receives within timeout_s."""
    out = []
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        m = c.recv_match(type="STATUSTEXT", blocking=True, timeout=0.2)
        if m is not None:
            out.append(m.text)
            if "igning" in m.text:
                return out
    return out


def setup_signing(c, key: bytes, timestamp: int | None = None) -> None:
    ts = timestamp_of(time.time()) if timestamp is None else timestamp
    c.mav.setup_signing_send(1, 1, list(key), ts)


def test_a_ground_station_rekeys_a_signed_vehicle_which_keeps_the_key_across_a_restart(tmp_path):
    key_file = write_key(tmp_path / "signing.key")
    key_a = read_key(key_file)
    args = ["--count", "1", "--speedup", "1", "--start", "ground", "--signing-key", str(key_file)]
    with SimProcess(args, tmp_path / "run1") as sim:
        port = sim.ground_port(0)
        owner = gcs(port, key_a)
        assert hello_until_heartbeat(owner) is not None
        setup_signing(owner, KEY_B)
        owner.setup_signing(KEY_B, sign_outgoing=True)  # as MAVProxy's `signing setup` does right after
        assert "Signing key set" in statustexts(owner)  # (the answer is signed with the new key already)
        stored = stored_key_path(tmp_path, 0)
        assert stat.S_IMODE(stored.stat().st_mode) == 0o600
        assert load_stored_key(stored).secret == KEY_B
        assert hello_until_heartbeat(gcs(port, key_a), timeout_s=2.0) is None  # the old key no longer flies it
        assert hello_until_heartbeat(gcs(port, KEY_B)) is not None
        # the companion link took the new key at the same time
        assert hello_until_heartbeat(gcs(sim.companion_port(0), KEY_B, sysid=1, compid=191)) is not None
        assert sim.alive(), sim.stderr()
    with SimProcess(args, tmp_path / "run2") as sim:  # same --signing-key: the stored key wins, as on ArduPilot
        port = sim.ground_port(0)
        assert hello_until_heartbeat(gcs(port, key_a), timeout_s=2.0) is None
        new_owner = gcs(port, KEY_B)
        assert hello_until_heartbeat(new_owner) is not None
        setup_signing(new_owner, bytes(32), 0)  # all zeros, timestamp 0: signing off
        new_owner.disable_signing()
        assert "Signing disabled" in statustexts(new_owner)
        assert hello_until_heartbeat(gcs(port, None)) is not None  # unsigned now flies it
        assert load_stored_key(stored_key_path(tmp_path, 0)).disables
        assert sim.alive(), sim.stderr()


def _harness(signed: bool, unsigned_ground: bool = False, storage=None) -> tuple[CoreHarness, KeyStore]:
    h = CoreHarness(SimConfig(count=2, start="ground", speedup=math.inf))
    key = bytes(31) + b"\x01" if signed else None
    ports = [LinkPort(SinkEndpoint(), codec.Channel(int(h.core.sysids[0]), 1), lambda: 0,
                      LinkSecurity(None if (unsigned_ground and link == LINK_GROUND) else key, link,
                                   SysidPolicy(), time.time))
             for link in (LINK_GROUND, LINK_COMPANION)]
    store = KeyStore(ports, storage, unsigned_ground)
    h.core.autopilot.key_stores = [store, store]
    return h, store


def _texts(h: CoreHarness, link: int = LINK_GROUND) -> list[str]:
    return [m.text for m in h.ports[0][link].of_type("STATUSTEXT")]


def test_setup_signing_is_refused_while_armed_from_a_stranger_and_over_an_unsigned_link(tmp_path):
    h, store = _harness(signed=False, storage=tmp_path / "v0.key")
    stranger = parser(77, 1)
    h.send(0, stranger.setup_signing_encode(1, 1, list(KEY_B), 5), source=stranger)
    assert _texts(h)[-1] == "ERROR: Signing setup only from the GCS" and not store.signing()
    h.core.fleet.armed[0] = True
    h.send(0, h.gcs.setup_signing_encode(1, 1, list(KEY_B), 5))
    assert _texts(h)[-1] == "ERROR: Won't setup signing when armed" and not store.signing()
    h.core.fleet.armed[0] = False
    h.send(0, h.gcs.setup_signing_encode(2, 1, list(KEY_B), 5))  # for another vehicle: not ours to take
    assert not store.signing() and not (tmp_path / "v0.key").exists()
    h.send(0, h.gcs.setup_signing_encode(1, 1, list(KEY_B), 5))
    assert _texts(h)[-1] == "Signing key set" and store.link_signed(LINK_GROUND) and store.link_signed(LINK_COMPANION)
    assert store.ports[0].signs and store.ports[0].security.signer.timestamp >= 4

    h, store = _harness(signed=True, unsigned_ground=True)  # a MAVSDK ground link stays unsigned...
    h.send(0, h.gcs.setup_signing_encode(1, 1, list(KEY_B), 5), link=LINK_GROUND)
    assert _texts(h)[-1] == "ERROR: Signing setup needs a signed link"  # ... and cannot re-key the vehicle
    h.send(0, h.gcs.setup_signing_encode(1, 1, list(KEY_B), 5), link=LINK_COMPANION)
    assert _texts(h, LINK_COMPANION)[-1] == "Signing key set (not saved: no storage)"
    assert not store.link_signed(LINK_GROUND) and store.link_signed(LINK_COMPANION)


def test_a_stored_key_file_is_owner_only_and_checked(tmp_path):
    p = save_stored_key(tmp_path / "k", StoredKey(KEY_B, 12345))
    assert stat.S_IMODE(p.stat().st_mode) == 0o600 and load_stored_key(p) == StoredKey(KEY_B, 12345)
    p.chmod(0o644)
    with pytest.raises(KeyFileError, match="readable or writable by others"):
        load_stored_key(p)
    p.chmod(0o600)
    p.write_text("abcd 1\n")
    with pytest.raises(KeyFileError, match="32-byte"):
        load_stored_key(p)
    assert load_stored_key(tmp_path / "none") is None
    assert M.MAVLINK_MSG_ID_SETUP_SIGNING == 256


def test_an_unsigned_ground_station_out_cannot_rekey_a_signed_vehicle():
    """What an out (gcs_out.py) brings is judged unsigned, so on a signed vehicle it must not carry
    SETUP_SIGNING: else any sender from the out's address could set the key, or turn signing off."""
    key = bytes(31) + b"\x01"
    port = LinkPort(SinkEndpoint(), codec.Channel(1, 1), lambda: 0,
                    LinkSecurity(key, LINK_GROUND, SysidPolicy(), time.time))
    out_judge = LinkSecurity(None, LINK_GROUND, SysidPolicy(), time.time)
    station = parser(255, 190)
    heartbeat = bytes(station.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0).pack(station))
    rekey = bytes(station.setup_signing_encode(1, 1, list(KEY_B), 5).pack(station))
    (got,) = port.deliver_from(heartbeat + rekey, out_judge, lambda _ack: None)
    msgs, bad = codec.decode_datagram(parser(), got)
    assert [m.get_type() for m in msgs] == ["HEARTBEAT"] and bad == 0  # the rest of the datagram still arrives
    assert out_judge.counters.refused["unsigned"] == 1
    # an unsigned vehicle takes it from the out as from any link (ArduPilot, signing off)
    port = LinkPort(SinkEndpoint(), codec.Channel(1, 1), lambda: 0, LinkSecurity(None, LINK_GROUND, SysidPolicy(),
                                                                                   time.time))
    (got,) = port.deliver_from(rekey, out_judge, lambda _ack: None)
    assert [m.get_type() for m in codec.decode_datagram(parser(), got)[0]] == ["SETUP_SIGNING"]


def test_a_stored_signing_off_is_refused_on_a_non_loopback_bind_without_insecure(tmp_path, capsys):
    """--bind 0.0.0.0 with --signing-key is allowed, but a stored "signing off" (SETUP_SIGNING all zeros)
    would start the vehicle unsigned on every address: refused, naming the file, unless --insecure."""
    from flock_mav.errors import ParameterError
    from sim_vehicle.config import Security
    from sim_vehicle.sim import Simulation

    save_stored_key(stored_key_path(tmp_path, 0), StoredKey(bytes(32), 0))

    def config(insecure: bool) -> SimConfig:
        return SimConfig(count=1, speedup=math.inf, bind="0.0.0.0",
                         security=Security(signing_key=KEY_B, storage=tmp_path, insecure=insecure))

    with pytest.raises(ParameterError, match="turning signing off") as exc:
        Simulation(config(insecure=False), sink=True)
    assert str(stored_key_path(tmp_path, 0)) in str(exc.value)
    sim = Simulation(config(insecure=True), sink=True)
    try:
        assert not sim.core.autopilot.key_stores[0].signing()
        assert "starts with signing off, stored by SETUP_SIGNING" in capsys.readouterr().err
    finally:
        sim.close()
