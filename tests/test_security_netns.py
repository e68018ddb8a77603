"""Off one host: the simulator in one network namespace, the agents in another, joined by a veth pair.

The vehicles fly their agents' setpoints over signed links on a non-loopback path, and an unsigned
sender on that network is refused. Needs root and `ip netns` (skipped, saying why, elsewhere).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time

import pytest

from flock_mav.protocol.link_security import write_key


def _netns_usable() -> str | None:
    """None if network namespaces can be made here, else why not."""
    if shutil.which("ip") is None:
        return "no `ip` command (iproute2)"
    if os.geteuid() != 0:
        return "network namespaces need root"
    probe = f"fmprobe{os.getpid()}"
    made = subprocess.run(["ip", "netns", "add", probe], capture_output=True, text=True, check=False)
    if made.returncode != 0:
        return f"`ip netns add` is not allowed here: {made.stderr.strip()}"
    subprocess.run(["ip", "netns", "del", probe], capture_output=True, check=False)
    return None


WHY_NOT = _netns_usable()
pytestmark = pytest.mark.skipif(WHY_NOT is not None, reason=WHY_NOT or "")

UNSIGNED_SENDER = r"""
import socket, sys
from flock_mav.protocol import codec
host, ports = sys.argv[1], [int(p) for p in sys.argv[2:]]
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
for port in ports:
    for sysid, compid in ((255, 190), (1, 191)):
        ch = codec.Channel(sysid, compid)
        s.sendto(ch.pack("HEARTBEAT", type=6, autopilot=8), (host, port))
        s.sendto(ch.pack("SET_POSITION_TARGET_LOCAL_NED", target_system=1, target_component=1, coordinate_frame=1,
                         type_mask=0x0DF8, x=25.0, z=-10.0), (host, port))
s.settimeout(1.0)
try:
    s.recvfrom(65535)
    print("answered")
except TimeoutError:
    print("silence")
"""


def _ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True)


@pytest.fixture
def namespaces():
    """(simulator's namespace, its address, agents' namespace), joined by a veth pair; removed after."""
    tag = f"{os.getpid() % 100000}"
    sim_ns, agent_ns = f"fmsim{tag}", f"fmagt{tag}"
    octet = 16 + os.getpid() % 200
    sim_ip, agent_ip = f"10.{octet}.77.1", f"10.{octet}.77.2"
    try:
        _ip("netns", "add", sim_ns)
        _ip("netns", "add", agent_ns)
        _ip("link", "add", f"vs{tag}", "type", "veth", "peer", "name", f"va{tag}")
        _ip("link", "set", f"vs{tag}", "netns", sim_ns)
        _ip("link", "set", f"va{tag}", "netns", agent_ns)
        for ns, dev, ip in ((sim_ns, f"vs{tag}", sim_ip), (agent_ns, f"va{tag}", agent_ip)):
            _ip("-n", ns, "addr", "add", f"{ip}/30", "dev", dev)
            _ip("-n", ns, "link", "set", dev, "up")
            _ip("-n", ns, "link", "set", "lo", "up")
        yield sim_ns, sim_ip, agent_ns
    finally:
        for ns in (sim_ns, agent_ns):  # the veth pair goes with them
            subprocess.run(["ip", "netns", "del", ns], capture_output=True, check=False)


def _stop(p: subprocess.Popen) -> None:
    if p.poll() is None:
        p.send_signal(signal.SIGTERM)
        try:
            p.wait(10)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def test_agents_in_another_namespace_fly_over_signed_links_and_an_unsigned_sender_is_refused(namespaces, tmp_path):
    sim_ns, sim_ip, agent_ns = namespaces
    key = write_key(tmp_path / "signing.key")
    ready = tmp_path / "ready.json"
    sim_out = (tmp_path / "sim.out").open("w")
    sim = subprocess.Popen(["ip", "netns", "exec", sim_ns, sys.executable, "-m", "sim_vehicle", "--count", "2",
                            "--bind", sim_ip, "--base-port", "0", "--ready-file", str(ready), "--start", "hover",
                            "--signing-key", str(key), "--sysid-enforce", "--speedup", "2", "--duration", "16"],
                           stdout=sim_out, stderr=subprocess.STDOUT)
    agents: list[subprocess.Popen] = []
    try:
        deadline = time.monotonic() + 20
        while not ready.exists():
            assert sim.poll() is None and time.monotonic() < deadline, (tmp_path / "sim.out").read_text()
            time.sleep(0.05)
        info = json.loads(ready.read_text())
        for v in info["vehicles"]:
            agents.append(subprocess.Popen(
                ["ip", "netns", "exec", agent_ns, sys.executable, "-m", "flock_mav.agent", "--connect",
                 f"udpout:{sim_ip}:{v['companion_port']}", "--algorithm", "move-right", "--altitude", "10",
                 "--sysid", str(v["sysid"]), "--signing-key", str(key),
                 "--log", str(tmp_path / f"agent{v['index']}.jsonl")],
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        v0 = info["vehicles"][0]
        sender = subprocess.run(["ip", "netns", "exec", agent_ns, sys.executable, "-c", UNSIGNED_SENDER, sim_ip,
                                 str(v0["ground_port"]), str(v0["companion_port"])],
                                capture_output=True, text=True, timeout=60, check=False)
        assert sender.stdout.strip() == "silence", sender.stdout + sender.stderr
        assert sim.wait(60) == 0
    finally:
        _stop(sim)
        for a in agents:
            _stop(a)
        sim_out.close()
    last = (tmp_path / "sim.out").read_text().strip().splitlines()[-1]
    activations = int(re.search(r"activations (\d+)", last).group(1))  # type: ignore[union-attr]
    causes = re.search(r"refused \d+ \(([^)]*)\)", last).group(1)  # type: ignore[union-attr]
    unsigned = re.search(r"unsigned (\d+)", causes)
    assert activations > 0 and unsigned is not None and int(unsigned.group(1)) >= 8, last  # 4 frames, 2 links
    for i in range(2):
        stop = json.loads((tmp_path / f"agent{i}.jsonl").read_text().splitlines()[-1])
        assert stop["setpoints"] > 0 and stop["link_security"]["signed_in"] > 0, stop
        assert sum(stop["link_security"]["refused"].values()) == 0
