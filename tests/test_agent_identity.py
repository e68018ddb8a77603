"""A live agent process answers a scripted vehicle with the same frames as the code before issue 17's
second pass: every frame it sends (HEARTBEATs aside, whose count follows the wall clock) hashed by
message id, system and component ids, flags and payload as on the wire, and its last log record.

The digests were recorded before any change to the agent's shell, core or codec; never re-record them.
The script: a vehicle armed in GUIDED at 10 m, other streams it does not read, snapshots of a drifting
grid (some in two parts, some resent, one part malformed, a datagram with garbage and a bad CRC
before its frames), a memory-corruption fault, the home position, unsigned and signed links.
"""

from __future__ import annotations

import hashlib
import json
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from flock_mav.protocol import codec
from flock_mav.protocol import link_security as ls
from flock_mav.protocol.dialect import parser
from flock_mav.protocol.modes import CopterMode
from flock_mav.protocol.snapshot import WireSnapshot, split

SPACING_M = 6.0
LOOKS = 60
PARAMS = json.dumps({"d_m": 2 * SPACING_M, "eps_r_m": SPACING_M / 2, "model": "async"})
PATH = "47.39780,8.54560;47.39790,8.54580"
EXPECTED = {
    "unsigned": "591a682d51c6a5d7868180d52774c7589958c8229e3f9cee51b409ed7a53c0f9",
    "signed": "57b5ee95dadd10a9d1ce437edafb7492d02dadb01ab2d717f4c5c8e75d5caa48",
}


class Vehicle:
    """The test's side of the link: one UDP socket, our frames (signed when a key is given)."""

    def __init__(self, key: bytes | None) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(10.0)
        self.ch = codec.Channel(1, 1)
        self.signer = ls.Signer(key, 1, time.time) if key is not None else None
        self.peer: tuple[str, int] | None = None
        self.frames: list[bytes] = []
        """Every frame the agent sent, in order."""

    def pack(self, name: str, **fields: object) -> bytes:
        return self.ch.pack(name, **fields)

    def signed(self, frames: bytes) -> bytes:
        """The frames signed now (timestamps must increase in the order they are sent)."""
        return self.signer.sign_datagram(frames) if self.signer is not None else frames

    def send(self, frames: bytes, before: bytes = b"") -> None:
        """Our frames (signed at sending on a signed link), after `before` as it is."""
        assert self.peer is not None
        self.sock.sendto(before + self.signed(frames), self.peer)

    def recv(self) -> list[bytes]:
        data, self.peer = self.sock.recvfrom(65535)
        got = ls.split_frames(data)
        self.frames += got
        return got

    def until(self, msg_name: str) -> None:
        """Read datagrams until one holds a frame of `msg_name`."""
        mid = codec.spec(msg_name).msg_id
        while not any(ls.frame_ids(f)[2] == mid for f in self.recv()):
            pass


def grid_snapshots(n: int, looks: int, vehicle: Vehicle) -> list[bytes]:
    """Robot 0's view of a drifting n-robot grid, one datagram per Look."""
    side = int(np.ceil(np.sqrt(n)))
    pos = np.array([(SPACING_M * (k // side), SPACING_M * (k % side)) for k in range(n)])
    rng = np.random.default_rng(7)
    spec = codec.spec("FLOCK_SNAPSHOT")
    out = []
    for sid in range(1, looks + 1):
        pos = pos + rng.normal(0, 0.05, pos.shape)
        snap = WireSnapshot(sid, 2000 + 110 * sid, np.array([*pos[0], -10.0]),
                            np.c_[pos[1:], np.full(n - 1, -10.0)], np.zeros((0, 3)))
        out.append(b"".join(vehicle.ch.pack_payload(spec, r.tobytes()) for r in split(snap)))
    return out


def fly(tmp: Path, key: bytes | None) -> tuple[list[bytes], dict]:
    """Run the script against one agent process; every frame it sent, and its last log record."""
    vehicle = Vehicle(key)
    log = tmp / "agent.jsonl"
    argv = [sys.executable, "-m", "flock_mav.agent", "--connect", f"udpout:127.0.0.1:{vehicle.sock.getsockname()[1]}",
            "--algorithm", "ft", "--params-json", PARAMS, "--altitude", "10", "--sysid", "1", "--path", PATH,
            "--log", str(log)]
    if key is not None:
        keyfile = tmp / "key"
        keyfile.write_text("identity test key\n")
        keyfile.chmod(0o600)
        argv += ["--signing-key", str(keyfile)]
    agent = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        vehicle.recv()  # its first HEARTBEAT: now we know its address
        v = vehicle
        v.send(v.pack("HEARTBEAT", type=2, autopilot=3, base_mode=129, custom_mode=int(CopterMode.GUIDED),
                      system_status=4, mavlink_version=3)
               + v.pack("ATTITUDE", time_boot_ms=1000, roll=0.1) + v.pack("VFR_HUD", alt=10.0)
               + v.pack("LOCAL_POSITION_NED", time_boot_ms=1000, x=0.5, y=-0.25, z=-10.0)
               + v.pack("HOME_POSITION", latitude=473978000, longitude=85456000, altitude=488000))
        v.until("COMMAND_LONG")  # the streams it does not read, turned off
        snaps = grid_snapshots(24, LOOKS, v)  # 23 neighbours: two parts of 18
        for k, data in enumerate(snaps):
            if k == 10:  # a memory corruption from the next Look on (case 2, seeded)
                v.send(v.pack("FLOCK_AGENT_FAULT", start_ms=2000 + 110 * 11, end_ms=2000 + 110 * 14, seed=5,
                              value=0.0, target_system=1, target_component=191, kind=1, variant=2))
            if k == 20:  # garbage and a frame with a bad CRC before the snapshot's frames
                bad = bytearray(v.signed(v.pack("SYSTEM_TIME", time_unix_usec=1, time_boot_ms=2000 + 110 * 21)))
                bad[codec.HEADER_LEN_V2 + bad[1]] ^= 0xFF
                garbage = b"\x00\x17garbage" + bytes(bad)
            if k == 30:  # a malformed part first: count beyond the entries (refused), then the real ones
                rec = split(WireSnapshot(999, 1, np.zeros(3), np.zeros((3, 3))))[0].copy()
                rec["count"] = 7
                v.send(v.pack("FLOCK_SNAPSHOT", **{f: rec[f].tolist() for f in rec.dtype.names}))
            v.send(data, garbage if k == 20 else b"")
            v.until("SET_POSITION_TARGET_LOCAL_NED")
            if k % 17 == 5:  # resent as if our answer was lost: the same answer again
                v.send(data)
                v.until("SET_POSITION_TARGET_LOCAL_NED")
            if k % 9 == 0:
                v.send(v.pack("SYSTEM_TIME", time_unix_usec=k, time_boot_ms=2000 + 110 * (k + 1) + 50)
                       + v.pack("GPS_RAW_INT", fix_type=3) + v.pack("MISSION_CURRENT", seq=k))
        agent.terminate()
        agent.wait(10)
        v.sock.settimeout(0.5)
        try:
            while True:
                v.recv()  # the streams put back at their defaults on the way out
        except TimeoutError:
            pass
    finally:
        if agent.poll() is None:
            agent.kill()
            agent.wait(10)
        vehicle.sock.close()
    last = json.loads(log.read_text().splitlines()[-1])
    return vehicle.frames, last


def digest(frames: list[bytes], last: dict) -> str:
    """SHA-256 of the frames (heartbeats left out) and the last log record (wall clock left out)."""
    h = hashlib.sha256()
    hb = codec.spec("HEARTBEAT").msg_id
    for f in frames:
        sysid, compid, mid = ls.frame_ids(f)
        if mid == hb:
            continue
        h.update(bytes((f[2], sysid, compid)) + mid.to_bytes(3, "little") + f[1].to_bytes(1, "little")
                 + f[codec.HEADER_LEN_V2:codec.HEADER_LEN_V2 + f[1]])
    rec = {k: v for k, v in last.items() if k != "wall_s"}
    h.update(json.dumps(rec, sort_keys=True).encode())
    return h.hexdigest()


@pytest.mark.parametrize("signed", [False, True], ids=["unsigned", "signed"])
def test_the_agent_sends_what_it_sent_before(tmp_path: Path, signed: bool) -> None:
    key = ls.key_from_passphrase("identity test key") if signed else None
    frames, last = fly(tmp_path, key)
    # sanity: the script did what it says (so a digest match means something)
    dec = parser()
    names = [dec.decode(bytearray(f)).get_type() for f in frames]
    assert names.count("SET_POSITION_TARGET_LOCAL_NED") == LOOKS + sum(1 for k in range(LOOKS) if k % 17 == 5)
    assert last["activations"] == LOOKS and last["answers_repeated"] == 4 and last["corruptions"] >= 1
    assert last["parts_malformed"] == 1 and last["link_security"]["refused"]["malformed"] == 1
    seqs = [f[4] for f in frames]
    assert all((b - a) % 256 == 1 for a, b in zip(seqs, seqs[1:], strict=False)), "a frame went missing"
    if signed:
        assert all(f[2] & codec.INCOMPAT_SIGNED for f in frames)
        assert last["link_security"]["signed_out"] == len(frames)
    assert digest(frames, last) == EXPECTED["signed" if signed else "unsigned"]
