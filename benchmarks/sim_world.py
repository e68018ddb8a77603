"""sim-vehicle cost: real-time factor and CPU for N = 10 to 1,000 vehicles with scripted setpoints.

1. Into a sink: one process, clock flat out, every link encoding its telemetry at the default
   rates into a counting sink (the sink counts as a listener, so every stream is encoded); the
   scripted setpoints arrive as encoded MAVLink frames through the same decoder real datagrams
   take (each vehicle gets one every 0.5 s: a slow circle about its home; a frame's datagrams are handled
   together, as the shell handles what one poll of the sockets read). Also with 2 Hz snapshot
   activations (require_agent off) for comparison, and once with no listener on any link (what
   skipping unheard links saves: nothing is encoded then).
2. With real UDP clients: `sim-vehicle` as a subprocess at speedup 1 and one client process that
   registers on every vehicle's ground and companion link, decodes every datagram it gets and
   sends the scripted setpoints and its heartbeats. Real time is held when the simulator's clock
   keeps up with the wall clock (and it never had to drop a debt).

Targets (issue 17, one core of this 2-core machine): into a sink 100x / 40x / 20x real time at
N = 100 / 300 / 1,000, judged on simulated seconds per CPU second of the process (what one full
core gives, and what survives other load on the machine); real time held at N = 300 with clients.
Signing (issue 14, --signing): every link signed costs at most 10 % over unsigned at N = 100.
Each figure is printed beside its target with OK or MISS. Usage: python benchmarks/sim_world.py
[--quick] [--signing]
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import time

from flock_mav.lifeline import Lifeline
from flock_mav.procfs import cpu_s
from flock_mav.protocol import codec
from flock_mav.protocol.dialect import mavlink as M
from flock_mav.protocol.link_security import Signer, key_from_passphrase
from sim_vehicle.config import Schedule, Security, SimConfig
from sim_vehicle.sim import Simulation
from sim_vehicle.testing import SimProcess

SETPOINT_EVERY_S = 0.5
CIRCLE_RADIUS_M = 2.0
SINK_TARGETS = {100: 100.0, 300: 40.0, 1000: 20.0}
"""Sim seconds per CPU second into a sink, no activations (issue 17)."""
SIGNING_TARGET = 0.10
"""Every link signed: at most this much more CPU per sim second than unsigned (issue 14)."""


def verdict(ok: bool) -> str:
    """OK or MISS beside a figure."""
    return "OK" if ok else "MISS"


def _setpoint(ch: codec.Channel, sysid: int, t_s: float, i: int) -> bytes:
    a = 0.2 * t_s + i
    return ch.pack(
        "SET_POSITION_TARGET_LOCAL_NED", target_system=sysid, target_component=1,
        coordinate_frame=M.MAV_FRAME_LOCAL_NED, type_mask=0x0DF8,
        x=CIRCLE_RADIUS_M * math.cos(a), y=CIRCLE_RADIUS_M * math.sin(a), z=-10.0,
    )  # fmt: skip


def sink_run(n: int, sim_s: float, activations: bool, signed: str | None = None,
             listener: bool = True) -> tuple[float, float, int]:
    """(real-time factor, CPU share of one core, frames sent per sim second) into a sink.

    listener False: no link has a listener, so no telemetry is encoded (the saving of skipping it).

    signed None: setpoints go straight to the decoder (the figures in the README); "none", "companion" or
    "all": through each link's security first (link_security.py), with no link signed, the companion
    links only (what `flock-mav run` does: MAVSDK's ground links cannot sign) or every link.
    """
    sched = Schedule(rate_hz=2.0, require_agent=not activations)
    security = Security(signing_key=key_from_passphrase("benchmark") if signed in ("companion", "all") else None,
                        unsigned_ground=signed == "companion")
    cfg = SimConfig(count=n, start="hover", speedup=math.inf, schedule=sched, spacing_m=6.0, security=security)
    sim = Simulation(cfg, sink=True)
    for pair in sim.ports:
        for port in pair:
            port.endpoint.listener = listener
    gcs = codec.Channel(255, 190)
    signer = Signer(security.signing_key, 0, time.time) if signed == "all" else None
    core = sim.core
    frames = round(sim_s * 1e6 / core.frame_us)
    every = round(SETPOINT_EVERY_S * 1e6 / core.frame_us)
    # the ground station's side is encoded (and signed) before the clock starts: only the simulator is timed
    script = {k: [_setpoint(gcs, int(core.sysids[i]), k * core.frame_us / 1e6, i) for i in range(n)]
              for k in range(0, frames, every)}  # fmt: skip
    if signer is not None:
        script = {k: [signer.sign(d) for d in ds] for k, ds in script.items()}
    station = ("127.0.0.1", 14550)
    batches = {k: [(i, 0, d) for i, d in enumerate(ds)] for k, ds in script.items()}
    wall0, cpu0 = time.perf_counter(), time.process_time()
    for k in range(frames):
        batch = batches.get(k)
        if batch:  # a frame's datagrams handled together, as the shell handles what one poll read
            if signed is not None:
                batch = [(i, 0, d) for i, _, datagram in batch for d in sim.ports[i][0].deliver(datagram, station)]
            sim._datagrams(batch)
        sim.frame()
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    sent = sum(port.frames for pair in sim.ports for port in pair)
    collisions = sim.counts["collisions"]
    sim.close()
    assert collisions == 0, "the scripted setpoints should not make vehicles collide"
    return sim_s / wall, cpu / wall, round(sent / sim_s)


CLIENT = r"""
import math, selectors, socket, sys, time
from flock_mav.lifeline import watch_parent
watch_parent()  # ends with the benchmark, however it ends
from flock_mav.protocol import codec
from flock_mav.protocol.dialect import mavlink as M, parser
ports = [tuple(map(int, p.split(":"))) for p in sys.argv[2:]]
seconds = float(sys.argv[1])
sel = selectors.DefaultSelector()
socks = []
gcs = codec.Channel(255, 190)
for i, (g, c) in enumerate(ports):
    for port in (g, c):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        s.connect(("127.0.0.1", port))
        s.setblocking(False)
        sel.register(s, selectors.EVENT_READ)
        socks.append((i, port == g, s))
mav = parser()
got = bad = 0
start = time.monotonic()
next_hb = next_sp = start
while time.monotonic() - start < seconds:
    now = time.monotonic()
    if now >= next_hb:
        for i, ground, s in socks:
            s.send(gcs.pack("HEARTBEAT", type=M.MAV_TYPE_GCS, autopilot=M.MAV_AUTOPILOT_INVALID))
        next_hb += 1.0
    if now >= next_sp:
        t = now - start
        for i, ground, s in socks:
            if ground:
                a = 0.2 * t + i
                s.send(gcs.pack("SET_POSITION_TARGET_LOCAL_NED", target_system=i % 254 + 1, target_component=1,
                                coordinate_frame=1, type_mask=0x0DF8, x=2 * math.cos(a), y=2 * math.sin(a), z=-10.0))
        next_sp += 0.5
    for key, _ in sel.select(0.01):
        while True:
            try:
                data = key.fileobj.recv(65535)
            except BlockingIOError:
                break
            except OSError:
                break
            msgs, b = codec.decode_datagram(mav, data)
            got += len(msgs)
            bad += b
cpu = time.process_time()
print(got, bad, cpu, flush=True)
"""


def udp_run(n: int, wall_s: float) -> dict[str, float]:
    """Real time with a client process on every link: the sim's factor, CPU, messages delivered."""
    with SimProcess(["--count", str(n), "--speedup", "1", "--start", "hover", "--bind", "127.0.0.1"]) as sim:
        ports = [f"{sim.ground_port(i)}:{sim.companion_port(i)}" for i in range(n)]
        lifeline = Lifeline()
        client = subprocess.Popen([sys.executable, "-c", CLIENT, str(wall_s), *ports], stdout=subprocess.PIPE,
                                  text=True, pass_fds=lifeline.pass_fds, env=lifeline.env())  # fmt: skip
        time.sleep(1.0)  # let the client register everywhere
        s0 = sim.control("status")
        cpu0, t0 = cpu_s(sim.proc.pid), time.monotonic()
        time.sleep(wall_s - 2.0)
        s1 = sim.control("status")
        cpu1, t1 = cpu_s(sim.proc.pid), time.monotonic()
        out = client.communicate(timeout=wall_s + 30)[0].split()
        lifeline.close()
        assert sim.alive()
    got, bad, client_cpu = int(out[0]), int(out[1]), float(out[2])
    return {
        "rtf": (s1["t_s"] - s0["t_s"]) / (t1 - t0),
        "sim_cpu": (cpu1 - cpu0) / (t1 - t0),
        "client_cpu": client_cpu / wall_s,
        "msgs_per_s": got / wall_s,
        "bad": bad,
        "lag_resets": s1["lag_resets"],
        "collisions": s1["collisions"],
    }


def signing_cost(sim_s: float, n: int = 100, repeats: int = 3) -> None:
    """N vehicles into a sink, every link's security on, no link, the companion links or all signed in turn."""
    print(f"load average before: {os.getloadavg()[0]:.2f}; N = {n} into a sink, {sim_s:g} sim s per run")
    print(f"{'run':>4} {'signed':>10} {'real-time x':>12} {'CPU':>6} {'sim s/CPU s':>12} {'frames/sim s':>13}")
    best: dict[str, float] = {}
    fps_of: dict[str, int] = {}
    modes = ("none", "companion", "all")
    for r in range(repeats):
        for signed in modes:
            rtf, cpu, fps = sink_run(n, sim_s, False, signed)
            best[signed] = max(best.get(signed, 0.0), rtf / cpu)
            fps_of[signed] = fps
            print(f"{r + 1:>4} {signed:>10} {rtf:>12.1f} {cpu:>6.0%} {rtf / cpu:>12.1f} {fps:>13,}")
    print(f"load average after: {os.getloadavg()[0]:.2f}; best sim s per CPU s: "
          + ", ".join(f"{m} {best[m]:.1f} ({best[m] / best['none'] - 1:+.1%})" for m in modes))
    for m in ("companion", "all"):
        extra = 1 / best[m] - 1 / best["none"]  # CPU s per sim s that signing adds
        ratio = extra * best["none"]
        print(f"signing {m:>9}: target <= +{SIGNING_TARGET:.0%} CPU over unsigned, measured {ratio:+.1%} "
              f"({extra * 1e6 / fps_of[m]:.2f} us of CPU per frame sent, {extra * 1e3:.2f} ms per sim s) "
              f"{verdict(ratio <= SIGNING_TARGET)}")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="shorter runs (less precise)")
    p.add_argument("--signing", action="store_true", help="only the signing cost: N = 100 into a sink, unsigned "
                   "and signed links alternately, three runs each")
    p.add_argument("--sink-only", action="store_true", help="only part 1 (into a sink)")
    args = p.parse_args()
    if args.signing:
        signing_cost(10.0 if args.quick else 20.0)
        return
    print(f"machine: {os.cpu_count()} cores; python {sys.version.split()[0]}")
    print(f"load average before: {os.getloadavg()[0]:.2f} (other work on the machine slows every figure)")
    print("1) into a sink, clock flat out (CPU = share of one core the process got; the target is judged "
          "on sim s per CPU s)")
    print(f"{'N':>5} {'activations':>12} {'real-time x':>12} {'CPU':>6} {'sim s/CPU s':>12} {'frames/sim s':>13}"
          f" {'target':>7}")
    for n in (10, *SINK_TARGETS):
        for acts in (False, True):
            sim_s = (20.0 if n < 300 else 10.0) / (2 if args.quick else 1)
            rtf, cpu, fps = sink_run(n, sim_s, acts)
            label = "2 Hz" if acts else "none"
            target = SINK_TARGETS.get(n) if not acts else None
            mark = f" {target:>6.0f}x {verdict(rtf / cpu >= target)}" if target else ""
            print(f"{n:>5} {label:>12} {rtf:>12.1f} {cpu:>6.0%} {rtf / cpu:>12.1f} {fps:>13,}{mark}")
    print("   no listener on any link (nothing encoded: what skipping unheard links saves)")
    for n in SINK_TARGETS:
        sim_s = (20.0 if n < 300 else 10.0) / (2 if args.quick else 1)
        rtf, cpu, fps = sink_run(n, sim_s, False, listener=False)
        print(f"{n:>5} {'none':>12} {rtf:>12.1f} {cpu:>6.0%} {rtf / cpu:>12.1f} {fps:>13,}")
    if args.sink_only:
        return
    sizes = (10, 100, 300)
    print("2) real UDP clients on every link, speedup 1 (one client process decodes everything)")
    print(f"{'N':>5} {'real-time x':>12} {'sim CPU':>8} {'client CPU':>11} {'msgs/s in':>10} {'lag resets':>11}")
    for n in sizes:
        r = udp_run(n, 8.0 if args.quick else 15.0)
        held = r["rtf"] >= 0.98 and r["lag_resets"] == 0
        mark = f"  target: real time held (>= 0.98x, no lag reset) {verdict(held)}" if n == 300 else ""
        print(f"{n:>5} {r['rtf']:>12.3f} {r['sim_cpu']:>8.0%} {r['client_cpu']:>11.0%} {r['msgs_per_s']:>10,.0f} "
              f"{r['lag_resets']:>11.0f}{mark}")  # fmt: skip


if __name__ == "__main__":
    main()
