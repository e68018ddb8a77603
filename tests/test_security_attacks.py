"""Issue 14's attacks, replayed from an unrelated local process against a live, signed, enforced mission
(`flock-mav run`: real simulator, agents and MAVSDK): each is refused and counted, and the mission still
meets its criteria with every vehicle landed where it flew."""

from __future__ import annotations

import contextlib
import json
import os
import socket
import time
from pathlib import Path

import pytest
from mission_proc import RunProc, write_mission
from pymavlink import mavutil

from flock_mav import procfs
from flock_mav.protocol import codec
from flock_mav.protocol.dialect import mavlink as M
from flock_mav.protocol.link_security import Signer, crc_ok, key_from_passphrase, split_frames
from flock_mav.protocol.tlog import read_records
from sim_vehicle.control_interface import request

FORCE_DISARM = 21196
SPOOF_NORTH_M = 25.0
POSITION_ONLY = 0x0DF8


def setpoint(sysid: int, compid: int, north_m: float) -> bytes:
    """SET_POSITION_TARGET_LOCAL_NED to vehicle `sysid` (LOCAL_NED, position only), unsigned."""
    return codec.Channel(sysid, compid).pack("SET_POSITION_TARGET_LOCAL_NED", target_system=sysid, target_component=1,
                                             coordinate_frame=M.MAV_FRAME_LOCAL_NED, type_mask=POSITION_ONLY,
                                             x=north_m, y=0.0, z=-5.0)


def force_disarm(sysid: int, target: int) -> bytes:
    return codec.Channel(sysid, 1).pack("COMMAND_LONG", target_system=target, target_component=1,
                                        command=M.MAV_CMD_COMPONENT_ARM_DISARM, param1=0, param2=FORCE_DISARM)


def snapshot(sysid: int, snapshot_id: int) -> bytes:
    return codec.Channel(sysid, 1).pack("FLOCK_SNAPSHOT", snapshot_id=snapshot_id, part_count=1, robot_count=1,
                                        count=1, x=[SPOOF_NORTH_M] + [0.0] * 17, y=[0.0] * 18)


def send(port: int, data: bytes, sock: socket.socket | None = None) -> socket.socket:
    s = sock or socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.sendto(data, ("127.0.0.1", port))
    return s


def answers(s: socket.socket, wait_s: float = 0.5, until_any: bool = False) -> list[bytes]:
    """Every frame that came back to socket `s` within wait_s (or as soon as one did, `until_any`)."""
    s.settimeout(0.05)
    out: list[bytes] = []
    deadline = time.monotonic() + wait_s
    while time.monotonic() < deadline and not (until_any and out):
        with contextlib.suppress(TimeoutError):
            out += split_frames(s.recv(65535))
    return out


def udp_ports_of(pid: int) -> list[int]:
    """The local UDP ports of process `pid`'s sockets (from /proc)."""
    inodes = set()
    for fd in os.listdir(f"/proc/{pid}/fd"):
        try:
            link = os.readlink(f"/proc/{pid}/fd/{fd}")
        except OSError:
            continue
        if link.startswith("socket:["):
            inodes.add(link[8:-1])
    ports = []
    for line in Path("/proc/net/udp").read_text().splitlines()[1:]:
        cols = line.split()
        if cols[9] in inodes:
            ports.append(int(cols[1].split(":")[1], 16))
    return ports


def recorded_agent_setpoints(tlog: Path) -> list[bytes]:
    """The agent's signed SET_POSITION_TARGET_LOCAL_NED frames as the vehicle's companion tlog holds them."""
    frames = []
    for _, data in read_records(tlog):
        for f in split_frames(data):
            if f[0] == 0xFD and f[2] & 1 and f[6] == 191 and f[7] == 84 and crc_ok(f):
                frames.append(f)
    return frames


@pytest.mark.slow
def test_every_attack_of_issue_14_is_refused_and_counted_and_the_mission_still_passes(tmp_path):
    run = RunProc(write_mission(tmp_path, 60), tmp_path / "run", "--speedup", "10")  # 6 s of wall time to attack in
    sockets: list[socket.socket] = []
    try:
        run.wait_line("handover to the agents")
        ready = run.ready()
        v1, v0 = ready["vehicles"][1], ready["vehicles"][0]
        sid, ground, companion = v1["sysid"], v1["ground_port"], v1["companion_port"]
        # a setpoint spoofing the agent's ids, unsigned, on the companion link
        sockets.append(send(companion, setpoint(sid, 191, SPOOF_NORTH_M)))
        # spoofing the ground station on the ground link: MAVSDK's ids (another address) and 255/190
        sockets.append(send(ground, codec.Channel(245, 190).pack(
            "SET_POSITION_TARGET_LOCAL_NED", target_system=sid, target_component=1,
            coordinate_frame=M.MAV_FRAME_LOCAL_NED, type_mask=POSITION_ONLY, x=SPOOF_NORTH_M, z=-5.0)))
        sockets.append(send(ground, codec.Channel(255, 190).pack(
            "SET_POSITION_TARGET_LOCAL_NED", target_system=sid, target_component=1,
            coordinate_frame=M.MAV_FRAME_LOCAL_NED, type_mask=POSITION_ONLY, x=SPOOF_NORTH_M, z=-5.0)))
        # a frame signed with a random key, on the companion link
        random_signer = Signer(key_from_passphrase("a key nobody set up"), 1, time.time)
        sockets.append(send(companion, random_signer.sign(setpoint(sid, 191, SPOOF_NORTH_M))))
        # a forced disarm in flight from sysid 77 on the ground link: answered DENIED
        denier = send(ground, force_disarm(77, sid))
        sockets.append(denier)
        acks = [f for f in answers(denier, 5.0, until_any=True) if f[7] == 77]  # COMMAND_ACK is message 77
        assert acks, "no COMMAND_ACK to the stranger's forced disarm"
        ack = M.MAVLink(None).decode(bytearray(acks[0]))
        assert ack.command == M.MAV_CMD_COMPONENT_ARM_DISARM and ack.result == M.MAV_RESULT_DENIED
        # replay: the agent's own signed setpoints, as recorded in the run's companion tlog
        deadline = time.monotonic() + 10
        while not (replayed := recorded_agent_setpoints(run.out / "links" / "vehicle001-companion.tlog")[:5]):
            assert time.monotonic() < deadline, "no signed agent setpoint recorded to replay"
            time.sleep(0.1)
        for f in replayed:
            sockets.append(send(companion, f))
        # the control interface without the run's token
        for op in ({"op": "pause"}, {"op": "crash", "vehicle": 1}):
            rep = request(int(ready["control_port"]), op)
            assert not rep["ok"] and "unauthenticated" in rep["error"]
        # forged FLOCK_SNAPSHOTs to the agents' own sockets: connected to their vehicles, the kernel drops them
        agents = [p for p in run.children() if "flock_mav.agent" in procfs.cmdline(p)]
        assert len(agents) == 3
        forged_to = [port for p in agents for port in udp_ports_of(p)]
        assert forged_to
        for k in range(6):
            for port in forged_to:
                sockets.append(send(port, snapshot(sid, 900_000 + k)))
        # noise from fresh source ports on both of vehicle 0's links: no peer, no eviction, nothing streamed back
        for port in (v0["ground_port"], v0["companion_port"]):
            for _ in range(25):
                noise = send(port, b"x")
                sockets.append(noise)
        assert answers(sockets[-1], 0.5) == []
        assert run.wait(120) == 0, run.output()
    finally:
        for s in sockets:
            s.close()
        run.cleanup()
    summary = json.loads((run.out / "summary.json").read_text())
    assert summary["ok"] and summary["landed"] == [0, 1, 2], run.output()
    final = summary["final_status"]
    sec, r = final["link_security"], final["link_security"]["refused"]
    assert r["unsigned"] >= 1 and r["bad_signature"] >= 1 and r["replayed"] >= len(replayed), sec
    assert r["sysid"] >= 2 and r["unpaired"] >= 1 and sec["noise"] >= 50 and sec["denied_commands"] >= 1, sec
    assert final["control_refused"] >= 2
    fig = summary["figures"]
    assert fig["frames_refused"] == sum(r.values()) and fig["control_requests_refused"] == final["control_refused"]
    assert set(fig["frames_refused_by_cause"]) == {k for k, v in r.items() if v}
    for i in range(3):
        stop = json.loads((run.out / "agents" / f"agent{i:03d}.jsonl").read_text().splitlines()[-1])
        assert stop["link_security"]["refused"] == dict.fromkeys(stop["link_security"]["refused"], 0)
        assert stop["setpoints"] == stop["activations"] > 0
    # review's link health: companion links all signed, ground links (MAVSDK) all unsigned
    links = json.loads((run.out / "metrics.json").read_text())["runs"][0]["links"]
    assert len(links) == 6
    for link in links:
        expected = link["messages"] if "companion" in link["path"] else 0
        assert link["messages"] > 0 and link["signed"] == expected, link["path"]
    # no vehicle ever went 25 m north: the spoofed setpoints and snapshots moved nothing
    conn = mavutil.mavlink_connection(str(run.out / "world.tlog"), dialect="ardupilotmega")
    first: dict[int, int] = {}
    worst = 0.0
    while (m := conn.recv_match(type="GLOBAL_POSITION_INT")) is not None:
        lat0 = first.setdefault(m.get_srcSystem(), m.lat)
        worst = max(worst, abs(m.lat - lat0) * 1e-7 * 111_320.0)
    assert worst < 5.0, f"a vehicle moved {worst:.1f} m north"
