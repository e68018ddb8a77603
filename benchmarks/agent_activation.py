"""Where one F_T agent's activation goes: in process (decode, core, F_T step, beliefs, encode) and live.

In process (CPU time, which a loaded machine barely changes): an AgentCore fed FLOCK_SNAPSHOT
frames of n robots (a 6 m grid, as mission_scale's fleet, drifting a little between Looks) through
the agent's own link object (its security check, its decoder, its packing; no socket read), each
phase timed. Live: one `flock-mav agent` process
driven by this script as its vehicle over UDP, each snapshot answered before the next is sent
(a lockstep frame's round trip), with the agent's CPU from procfs. The lockstep target (10 sim s
per wall s with 20 agents at 10 Hz) leaves about 2 cores / 1,818 activations = 1.1 ms of CPU per
activation for agents and simulator together.

    python benchmarks/agent_activation.py [--sizes 20,30,100] [--looks 300]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from flock_mav.agent import cli
from flock_mav.agent.companion_link import CompanionLink
from flock_mav.protocol import codec
from flock_mav.protocol.dialect import parser
from flock_mav.protocol.identity import AGENT_COMPID
from flock_mav.protocol.modes import CopterMode
from flock_mav.protocol.peek import ids_of
from flock_mav.protocol.snapshot import WireSnapshot, split
from sim_vehicle.scheduler import free_mean_interval_s

SPACING_M = 6.0
AGENT_ARGS = ["--algorithm", "ft", "--params-json", json.dumps({"d_m": 2 * SPACING_M, "eps_r_m": SPACING_M / 2,
                                                                "model": "async"}), "--altitude", "10", "--sysid", "1"]
PHASES = ("link security", "decode", "core", "F_T step", "beliefs", "encode")
WARM_UP = 20
"""Activations not timed first (lazy imports, caches, the F_T memory's first k Looks)."""


def vehicle_frames(ch: codec.Channel) -> bytes:
    """HEARTBEAT (armed, GUIDED) and LOCAL_POSITION_NED at 10 m: what makes the agent fly."""
    return (ch.pack("HEARTBEAT", type=2, autopilot=3, base_mode=129, custom_mode=int(CopterMode.GUIDED),
                    system_status=4, mavlink_version=3) + ch.pack("LOCAL_POSITION_NED", time_boot_ms=1000, z=-10.0))


def snapshots(n: int, looks: int) -> list[bytes]:
    """`looks` datagrams of FLOCK_SNAPSHOT frames: robot 0's view of an n-robot grid, drifting."""
    side = int(np.ceil(np.sqrt(n)))
    pos = np.array([(SPACING_M * (k // side), SPACING_M * (k % side)) for k in range(n)])
    rng = np.random.default_rng(0)
    ch, spec = codec.Channel(1, 1), codec.spec("FLOCK_SNAPSHOT")
    out = []
    for sid in range(1, looks + 1):
        pos = pos + rng.normal(0, 0.02, pos.shape)
        snap = WireSnapshot(sid, 1000 + 100 * sid, np.array([*pos[0], -10.0]), np.c_[pos[1:], np.full(n - 1, -10.0)],
                            np.zeros((0, 3)))
        out.append(b"".join(ch.pack_payload(spec, r.tobytes()) for r in split(snap)))
    return out


def task_cpu_s(pid: int) -> float:
    """CPU seconds of every thread of `pid` from /proc/PID/task/*/schedstat (nanoseconds on a CPU: finer
    than procfs's clock ticks, which a 20 s idle run at 0.1 % of a core would count in two)."""
    total = 0
    for task in Path(f"/proc/{pid}/task").iterdir():
        with contextlib.suppress(OSError):
            total += int((task / "schedstat").read_text().split()[0])
    return total / 1e9


def in_process(n: int, looks: int) -> dict[str, float]:
    """Milliseconds per activation of each phase, in this process."""
    p = argparse.ArgumentParser()
    cli.add_arguments(p)
    core = cli.build_core(p.parse_args(["--connect", "udpout:127.0.0.1:9", *AGENT_ARGS]))
    link = CompanionLink("udpout:127.0.0.1:9", 1, AGENT_COMPID, None, 1, reads=ids_of(core.reads()))
    for m in link.decode(vehicle_frames(codec.Channel(1, 1))):
        core.receive(m, 0.0)
    t = dict.fromkeys(PHASES, 0.0)

    def timed(phase: str, f: Any) -> Any:
        def run(*a: Any) -> Any:
            t0 = time.process_time()
            try:
                return f(*a)
            finally:
                t[phase] += time.process_time() - t0
        return run

    core.algorithm.step = timed("F_T step", core.algorithm.step)  # type: ignore[method-assign]
    core._beliefs = timed("beliefs", core._beliefs)  # type: ignore[method-assign]
    for k, data in enumerate(snapshots(n, WARM_UP + looks)):
        if k == WARM_UP:
            t = dict.fromkeys(PHASES, 0.0)
        t0 = time.process_time()
        passed = link.security.inbound(data).data
        t1 = time.process_time()
        msgs = link.decode(passed)
        t2 = time.process_time()
        out = [o for m in msgs for o in core.receive(m, 0.1 * k)]
        t3 = time.process_time()
        for o in out:
            link.pack(o.name, o.fields)
        t["link security"] += t1 - t0
        t["decode"] += t2 - t1
        t["core"] += t3 - t2
        t["encode"] += time.process_time() - t3
    link.close()
    t["core"] -= t["F_T step"] + t["beliefs"]
    return {k: 1000 * v / looks for k, v in t.items()}


def live(n: int, looks: int, gap_s: float = 0.0) -> dict[str, float]:
    """One agent process, each snapshot answered before the next (and `gap_s` after that answer): its CPU
    per activation and the round trip."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(10.0)
    agent = subprocess.Popen([sys.executable, "-m", "flock_mav.agent", "--connect",
                              f"udpout:127.0.0.1:{sock.getsockname()[1]}", *AGENT_ARGS], stdout=subprocess.DEVNULL)
    try:
        ch, dec = codec.Channel(1, 1), parser()
        _, peer = sock.recvfrom(65535)  # its first HEARTBEAT
        sock.sendto(vehicle_frames(ch), peer)
        rtts = []
        c0 = 0.0
        for k, d in enumerate(snapshots(n, WARM_UP + looks)):
            if k == WARM_UP:
                c0 = task_cpu_s(agent.pid)
            t0 = time.perf_counter()
            sock.sendto(d, peer)
            while not any(m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"
                          for m in codec.decode_datagram(dec, sock.recvfrom(65535)[0])[0]):
                pass
            if k >= WARM_UP:
                rtts.append(time.perf_counter() - t0)
            if gap_s:
                time.sleep(gap_s)
        cpu = task_cpu_s(agent.pid) - c0
    finally:
        agent.terminate()
        agent.wait(10)
        sock.close()
    r = 1000 * np.array(rtts)
    return {"cpu_ms": 1000 * cpu / looks, "rtt_median_ms": float(np.median(r)),
            "rtt_p90_ms": float(np.percentile(r, 90))}


IDLE_STREAMS = (("HEARTBEAT", 1.0), ("LOCAL_POSITION_NED", 4.0), ("SYSTEM_TIME", 1.0), ("HOME_POSITION", 0.2))
"""What the simulator's companion link still streams (Hz) once the agent turned the rest off
(sim_vehicle/telemetry.py): an agent that is never activated hears only these."""
FRAME_S = 0.02
"""The simulator's frame (50 Hz): the messages due in one frame leave in one datagram."""
ASKED_S = free_mean_interval_s(0.1, 0.1, FRAME_S)
"""The free schedule's mean Look interval at 10 Hz, jitter 0.1 (110 ms: mission_scale's)."""


def idle(seconds: float, extra: list[str] | None = None) -> dict[str, float]:
    """One agent process, flying but never activated, hearing IDLE_STREAMS: its CPU, as a share of a core."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(10.0)
    agent = subprocess.Popen([sys.executable, "-m", "flock_mav.agent", "--connect",
                              f"udpout:127.0.0.1:{sock.getsockname()[1]}", *AGENT_ARGS, *(extra or [])],
                             stdout=subprocess.DEVNULL)
    try:
        ch = codec.Channel(1, 1)
        _, peer = sock.recvfrom(65535)
        sock.setblocking(False)
        due = {name: 0.0 for name, _ in IDLE_STREAMS}
        t0 = time.monotonic()
        c0, frame, sent = task_cpu_s(agent.pid), 0, 0
        while time.monotonic() - t0 < seconds:
            now_ms = 1000 + round(1000 * frame * FRAME_S)
            out = b""
            for name, hz in IDLE_STREAMS:
                if frame * FRAME_S >= due[name]:
                    due[name] += 1.0 / hz
                    out += (vehicle_frames(ch) if name == "HEARTBEAT" else
                            ch.pack(name, time_boot_ms=now_ms, z=-10.0) if name == "LOCAL_POSITION_NED" else
                            ch.pack(name, time_boot_ms=now_ms) if name == "SYSTEM_TIME" else ch.pack(name))
                    sent += 1
            if out:
                sock.sendto(out, peer)
            with contextlib.suppress(BlockingIOError):
                while True:
                    sock.recvfrom(65535)  # its HEARTBEATs and stream commands
            frame += 1
            time.sleep(max(0.0, t0 + frame * FRAME_S - time.monotonic()))
        wall = time.monotonic() - t0
        cpu = task_cpu_s(agent.pid) - c0
    finally:
        agent.terminate()
        agent.wait(10)
        sock.close()
    return {"cpu_share": cpu / wall, "messages_per_s": sent / wall}


def main() -> None:
    """One line per size: the phases in process, then the live process's figures."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sizes", default="20,30,100")
    p.add_argument("--looks", type=int, default=300)
    p.add_argument("--idle-seconds", type=float, default=20.0, help="the idle agent's measurement (0: none)")
    p.add_argument("--spaced-looks", type=int, default=100, help="Looks of the live run spaced as a mission's "
                   "(one every ASKED_S, the agent asleep between them), at the first size (0: none)")
    args = p.parse_args()
    if args.idle_seconds > 0:
        r = idle(args.idle_seconds)
        print(f"idle agent (flying, never activated, {r['messages_per_s']:.1f} messages/s heard): CPU "
              f"{100 * r['cpu_share']:.3f} % of a core (the 1 % target leaves "
              f"{1000 * (0.01 - r['cpu_share']) * ASKED_S:.3f} ms per activation "
              "at 9.09 a second)", flush=True)
    sizes = [int(x) for x in args.sizes.split(",")]
    for n in sizes:
        ph = in_process(n, args.looks)
        lv = live(n, args.looks)
        print(f"n = {n:>3}: in process {sum(ph.values()):.3f} ms per activation ("
              + ", ".join(f"{k} {v:.3f}" for k, v in ph.items())
              + f"); live process: CPU {lv['cpu_ms']:.3f} ms per activation, round trip median "
              f"{lv['rtt_median_ms']:.3f} ms, p90 {lv['rtt_p90_ms']:.3f} ms", flush=True)
        if args.spaced_looks and n == sizes[0]:
            sp = live(n, args.spaced_looks, ASKED_S)
            print(f"n = {n:>3}, live, one snapshot every {1000 * ASKED_S:.0f} ms (a mission's pace, the agent asleep "
                  f"between): CPU {sp['cpu_ms']:.3f} ms per activation (back to back: {lv['cpu_ms']:.3f})", flush=True)


if __name__ == "__main__":
    main()
