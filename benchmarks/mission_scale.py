"""How many agent processes one machine flies: N vehicles, each with its own F_T agent, 10 Hz.

For N = 10, 30, 100, 150 (free-running schedule at 10 Hz, real time), prints each figure beside its
target (issue 17): the real-time factor held, activations served (answered) against those the
schedule asked, CPU per agent process (and per activation, which survives a loaded machine), the
machine's CPU, memory per agent; then a lockstep run with 20 agents (sim seconds per wall second).
Vehicles start hovering in GUIDED (the simulator's `--start hover`), so the figures are about
flocking, not take-off. The free schedule restarts a vehicle's timer at each Look and Looks on the
simulator's 50 Hz frames, so at rate_hz 10 and jitter 0.1 it asks for a Look every 110 ms on
average (sim_vehicle.scheduler.free_mean_interval_s), 9.09 per second: that is what "asked" counts.

    python benchmarks/mission_scale.py [--seconds 15] [--sizes 10,30,100,150] [--profile DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

from flock_mav.mission.control import SimControl
from flock_mav.mission.processes import Supervisor
from flock_mav.procfs import cpu_s, rss_mb
from flock_mav.protocol.link_security import write_key
from sim_vehicle.config import SimConfig
from sim_vehicle.scheduler import free_mean_interval_s

RATE_HZ = 10.0
JITTER = 0.1
CORES = os.cpu_count() or 1
SERVED_TARGET = 0.99
"""Share of the activations the schedule asked that agents answered."""
AGENT_CPU_TARGET = 0.01
"""Of one core, per agent process, on average."""
REALTIME_TARGET = 0.99
MACHINE_CPU_TARGET = 0.9
"""Agents and simulator together, as a share of all cores: "both cores not saturated"."""
LOCKSTEP_AGENTS = 20
LOCKSTEP_TARGET = 10.0
"""Simulated seconds per wall second with LOCKSTEP_AGENTS agents."""


def pss_mb(pid: int) -> float:
    """Proportional set size of `pid`, MB: its resident pages, each shared page split among its sharers
    (what one more agent really costs the machine; RSS counts the shared libraries whole)."""
    for line in Path(f"/proc/{pid}/smaps_rollup").read_text().splitlines():
        if line.startswith("Pss:"):
            return int(line.split()[1]) * 1024 / 1e6
    return float("nan")


def machine_busy_s() -> float:
    """CPU seconds all cores have spent busy since boot (/proc/stat: everything but idle and iowait; guest
    time is left out, /proc/stat counts it in user time already)."""
    fields = [int(x) for x in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:9]]
    return (sum(fields) - fields[3] - fields[4]) / os.sysconf("SC_CLK_TCK")


def asked_interval_s() -> float:
    """The free schedule's mean Look interval at RATE_HZ, JITTER, on the simulator's frames."""
    return free_mean_interval_s(1.0 / RATE_HZ, JITTER, 1.0 / SimConfig.control_hz)


def fly(n: int, seconds: float, lockstep: bool = False, telemetry: bool = False,
        signed: bool = False, profile: Path | None = None) -> dict[str, float]:
    """Start a simulator and n agents, let them flock `seconds` of wall time, measure, stop all.

    `signed`: every link signed with one key, SYSID_ENFORCE on (docs/security.md), as a signing-cost check.

    `telemetry`: the agents see their neighbours through the swarm radio's GLOBAL_POSITION_INT (10 Hz)
    and Look at the simulator's FLOCK_LOOK (benchmarks/telemetry_scale.py).

    `profile`: a directory for cProfile statistics of the simulator and of agent 0 (written as they stop)."""
    sup = Supervisor()
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        world = d / "world.toml"
        spacing = 6.0
        world.write_text(f'[vehicles]\ncount = {n}\nlayout = "grid"\nspacing_m = {spacing}\nstart = "hover"\n'
                         f'[schedule]\nmodel = "free"\nrate_hz = {RATE_HZ}\njitter = {JITTER}\n'
                         + (f'[perception]\nsource = "telemetry"\nlook = "scheduler"\nrate_hz = {RATE_HZ}\n'
                            if telemetry else ""))
        tag = f"{'lockstep' if lockstep else 'realtime'}-{n}"
        prof = ([] if profile is None else ["-m", "cProfile", "-o", str(profile / f"sim-{tag}.prof")])
        argv = [sys.executable, *prof, "-m", "sim_vehicle", "--world", str(world), "--base-port", "0",
                "--ready-file", str(d / "ready.json")]
        argv += ["--lockstep"] if lockstep else ["--speedup", "1"]
        key = ["--signing-key", str(write_key(d / "signing.key"))] if signed else []
        argv += [*key, "--sysid-enforce"] if signed else []
        sim = sup.start("sim", argv, d / "sim.log")
        try:
            while not (d / "ready.json").exists():
                if not sim.alive:
                    raise RuntimeError((d / "sim.log").read_text())
                time.sleep(0.05)
            time.sleep(0.1)
            ready = json.loads((d / "ready.json").read_text())
            params = json.dumps({"d_m": spacing * 2, "eps_r_m": spacing / 2, "model": "async"})
            agents = [sup.start(f"agent{v['index']}", [
                sys.executable, "-m", "flock_mav.agent", "--connect", f"udpout:127.0.0.1:{v['companion_port']}",
                "--algorithm", "ft", "--params-json", params, "--altitude", "10", "--sysid", str(v["sysid"]),
                *(["--perception", "telemetry", "--swarm", f"udpout:127.0.0.1:{v['swarm_port']}"] if telemetry
                  else []), *key,
                *(["--profile", str(profile / f"agent-{tag}.prof")] if profile is not None and v["index"] == 0
                  else [])],
                d / f"agent{v['index']}.log") for v in ready["vehicles"]]
            control = SimControl(int(ready["control_port"]))
            t_start = time.monotonic()
            while time.monotonic() - t_start < 180:  # every agent started and active (imports take a while)
                if all(v["agent_active"] for v in control.request("status")["vehicles"]):
                    break
                time.sleep(0.5)
            startup_s = time.monotonic() - t_start
            time.sleep(2.0)
            s0, w0 = control.request("status"), time.monotonic()
            cpu0 = {a.popen.pid: cpu_s(a.popen.pid) for a in agents}
            sim_cpu0 = cpu_s(sim.popen.pid)
            busy0 = machine_busy_s()
            time.sleep(seconds)
            s1, w1 = control.request("status"), time.monotonic()
            busy = machine_busy_s() - busy0
            wall = w1 - w0
            cpu = [cpu_s(a.popen.pid) - cpu0[a.popen.pid] for a in agents]
            sim_cpu = cpu_s(sim.popen.pid) - sim_cpu0
            rss = [rss_mb(a.popen.pid) for a in agents]
            pss = [pss_mb(a.popen.pid) for a in agents]
            sim_t = s1["t_s"] - s0["t_s"]
            acts = s1["activations"] - s0["activations"]
            answers = s1["answers"] - s0["answers"]
            control.close()
            return {
                "n": n, "wall_s": wall, "startup_s": startup_s, "realtime_factor": sim_t / wall,
                "activations_per_s": acts / wall, "answers_per_s": answers / wall,
                "asked_per_s": n * sim_t / asked_interval_s() / wall, "nominal_per_s": n * RATE_HZ * sim_t / wall,
                "cpu_ms_per_answer": 1000 * sum(cpu) / answers if answers else float("nan"),
                "stragglers": s1["stragglers"] - s0["stragglers"],
                "frames": round((s1["t_s"] - s0["t_s"]) * SimConfig.control_hz),
                "lockstep_step_s": s1["lockstep_step_s"] - s0["lockstep_step_s"],
                "lockstep_wait_s": s1["lockstep_wait_s"] - s0["lockstep_wait_s"],
                "fixes_per_s": n * (n - 1) * RATE_HZ * sim_t / wall if telemetry else 0.0,
                "agent_cpu_share": sum(cpu) / len(cpu) / wall, "agent_rss_mb": sum(rss) / len(rss),
                "agent_pss_mb": sum(pss) / len(pss),
                "sim_cpu_share": sim_cpu / wall,
                "other_cpu_share": max(0.0, (busy - sum(cpu) - sim_cpu) / wall),  # clock ticks: about 1 % noise
                "resends": s1["resends"] - s0["resends"],
            }
        finally:
            sup.stop_all()


def verdict(ok: bool) -> str:
    """OK or MISS."""
    return "OK" if ok else "MISS"


def report(r: dict[str, float], label: str) -> None:
    """Each figure of one real-time run beside its target."""
    served = r["answers_per_s"] / r["asked_per_s"]
    machine = (r["agent_cpu_share"] * r["n"] + r["sim_cpu_share"]) / CORES
    rows = [
        ("real-time factor", f">= {REALTIME_TARGET:.2f}x", f"{r['realtime_factor']:.3f}x",
         r["realtime_factor"] >= REALTIME_TARGET),
        ("activations served / asked", f">= {100 * SERVED_TARGET:.0f} %",
         f"{100 * served:.1f} % ({r['answers_per_s']:.1f} of {r['asked_per_s']:.1f}/s; sent "
         f"{r['activations_per_s']:.1f}/s; n x rate_hz would be {r['nominal_per_s']:.1f}/s)",
         served >= SERVED_TARGET),
        ("CPU per agent process", f"<= {100 * AGENT_CPU_TARGET:.1f} % of a core",
         f"{100 * r['agent_cpu_share']:.2f} %", r["agent_cpu_share"] <= AGENT_CPU_TARGET),
        ("agent CPU per activation", f"<= {1000 * AGENT_CPU_TARGET * asked_interval_s():.2f} ms",
         f"{r['cpu_ms_per_answer']:.3f} ms", r["cpu_ms_per_answer"] <= 1000 * AGENT_CPU_TARGET * asked_interval_s()),
        ("machine CPU (agents + sim)", f"<= {100 * MACHINE_CPU_TARGET:.0f} % of {CORES} cores",
         f"{100 * machine:.0f} % (sim {100 * r['sim_cpu_share']:.0f} % of a core)", machine <= MACHINE_CPU_TARGET),
        ("memory per agent", "measured", f"RSS {r['agent_rss_mb']:.1f} MB, PSS {r['agent_pss_mb']:.1f} MB", True),
    ]
    print(f"N = {r['n']} ({label}; other processes used {100 * r['other_cpu_share']:.0f} % of a core meanwhile, "
          f"start-up {r['startup_s']:.1f} s, "
          f"stragglers {r['stragglers']}, resends {r['resends']})")
    for name, target, measured, ok in rows:
        print(f"  {name:<28} target {target:<22} measured {measured}  {verdict(ok) if target != 'measured' else ''}")
    sys.stdout.flush()


def main() -> None:
    """Print each run's figures beside their targets."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=15.0)
    p.add_argument("--sizes", default="10,30,100,150")
    p.add_argument("--signing", action="store_true", help="each size unsigned then signed (the signing cost); "
                   "no lockstep run")
    p.add_argument("--lockstep-only", action="store_true", help="only the lockstep run")
    p.add_argument("--profile", type=Path, metavar="DIR",
                   help="write cProfile statistics of the simulator and of agent 0 of each run into DIR")
    args = p.parse_args()
    if args.profile is not None:
        args.profile.mkdir(parents=True, exist_ok=True)
    modes = (False, True) if args.signing else (False,)
    sizes = [] if args.lockstep_only else [int(x) for x in args.sizes.split(",")]
    for n, signed in ((n, s) for n in sizes for s in modes):
        report(fly(n, args.seconds, signed=signed, profile=args.profile), "signed" if signed else "unsigned")
    if args.signing:
        return
    r = fly(LOCKSTEP_AGENTS, args.seconds, lockstep=True, profile=args.profile)
    print(f"lockstep, {LOCKSTEP_AGENTS} agents (other processes used {100 * r['other_cpu_share']:.0f} % of a core)\n"
          f"  {'sim s per wall s':<28} target >= {LOCKSTEP_TARGET:<19.1f} measured {r['realtime_factor']:.2f}  "
          f"{verdict(r['realtime_factor'] >= LOCKSTEP_TARGET)}\n"
          f"  {'activations served / sent':<28} target {'all':<22} measured {r['answers_per_s']:.1f} of "
          f"{r['activations_per_s']:.1f}/s (stragglers {r['stragglers']})\n"
          f"  {'agent CPU per activation':<28} target {'measured':<22} measured {r['cpu_ms_per_answer']:.3f} ms "
          f"({100 * r['agent_cpu_share']:.1f} % of a core each, sim {100 * r['sim_cpu_share']:.0f} %)\n"
          f"  {'a frame, wall':<28} target {'<= 2.0 ms':<22} measured {1000 * r['wall_s'] / r['frames']:.2f} ms: "
          f"its own work {1000 * r['lockstep_step_s'] / r['frames']:.2f} ms, waiting for answers "
          f"{1000 * r['lockstep_wait_s'] / r['frames']:.2f} ms, the rest (answers handled, events, control) "
          f"{1000 * (r['wall_s'] - r['lockstep_step_s'] - r['lockstep_wait_s']) / r['frames']:.2f} ms\n"
          f"  {'CPU per simulated second':<28} target {'<= ' + str(CORES / LOCKSTEP_TARGET) + ' s (cores / 10)':<22} "
          f"measured {(r['agent_cpu_share'] * LOCKSTEP_AGENTS + r['sim_cpu_share']) / r['realtime_factor']:.3f} s "
          f"(agents {r['agent_cpu_share'] * LOCKSTEP_AGENTS / r['realtime_factor']:.3f}, "
          f"sim {r['sim_cpu_share'] / r['realtime_factor']:.3f})", flush=True)


if __name__ == "__main__":
    main()
