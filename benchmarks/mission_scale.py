"""How many agent processes one machine flies: N vehicles, each with its own F_T agent, 10 Hz.

For N = 10, 30, 100 (free-running schedule at 10 Hz, real time), prints the real-time factor held,
activations per second achieved against asked, and CPU and memory per agent process; then a
lockstep run with 20 agents (sim seconds per wall second). Vehicles start hovering in GUIDED (the
simulator's `--start hover`), so the figures are about flocking, not take-off.

    python benchmarks/mission_scale.py [--seconds 15] [--sizes 10,30,100]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

from flock_mav.mission.control import SimControl
from flock_mav.mission.processes import Supervisor
from flock_mav.procfs import cpu_s, rss_mb
from flock_mav.protocol.link_security import write_key

RATE_HZ = 10.0
def fly(n: int, seconds: float, lockstep: bool = False, telemetry: bool = False,
        signed: bool = False) -> dict[str, float]:
    """Start a simulator and n agents, let them flock `seconds` of wall time, measure, stop all.

    `signed`: every link signed with one key, SYSID_ENFORCE on (docs/security.md), as a signing-cost check.

    `telemetry`: the agents see their neighbours through the swarm radio's GLOBAL_POSITION_INT (10 Hz)
    and Look at the simulator's FLOCK_LOOK (benchmarks/telemetry_scale.py)."""
    sup = Supervisor()
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        world = d / "world.toml"
        spacing = 6.0
        world.write_text(f'[vehicles]\ncount = {n}\nlayout = "grid"\nspacing_m = {spacing}\nstart = "hover"\n'
                         f'[schedule]\nmodel = "free"\nrate_hz = {RATE_HZ}\njitter = 0.1\n'
                         + (f'[perception]\nsource = "telemetry"\nlook = "scheduler"\nrate_hz = {RATE_HZ}\n'
                            if telemetry else ""))
        argv = [sys.executable, "-m", "sim_vehicle", "--world", str(world), "--base-port", "0",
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
                  else []), *key],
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
            time.sleep(seconds)
            s1, w1 = control.request("status"), time.monotonic()
            wall = w1 - w0
            cpu = [cpu_s(a.popen.pid) - cpu0[a.popen.pid] for a in agents]
            rss = [rss_mb(a.popen.pid) for a in agents]
            sim_t = s1["t_s"] - s0["t_s"]
            acts = s1["activations"] - s0["activations"]
            control.close()
            return {
                "n": n, "wall_s": wall, "startup_s": startup_s, "realtime_factor": sim_t / wall,
                "activations_per_s": acts / wall, "asked_per_s": n * RATE_HZ * sim_t / wall,
                "fixes_per_s": n * (n - 1) * RATE_HZ * sim_t / wall if telemetry else 0.0,
                "agent_cpu_share": sum(cpu) / len(cpu) / wall, "agent_rss_mb": sum(rss) / len(rss),
                "sim_cpu_share": (cpu_s(sim.popen.pid) - sim_cpu0) / wall, "resends": s1["resends"] - s0["resends"],
            }
        finally:
            sup.stop_all()


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=15.0)
    p.add_argument("--sizes", default="10,30,100")
    p.add_argument("--signing", action="store_true", help="each size unsigned then signed (the signing cost); "
                   "no lockstep run")
    args = p.parse_args()
    print(f"{'N':>4} {'links':>9} {'real-time':>10} {'act/s':>8} {'asked/s':>8} {'agent CPU':>10} {'agent RSS':>10} "
          f"{'sim CPU':>8} {'start-up':>9}")
    modes = (False, True) if args.signing else (False,)
    for n, signed in ((int(x), s) for x in args.sizes.split(",") for s in modes):
        r = fly(n, args.seconds, signed=signed)
        print(f"{n:>4} {'signed' if signed else 'unsigned':>9} {r['realtime_factor']:>9.2f}x "
              f"{r['activations_per_s']:>8.1f} {r['asked_per_s']:>8.1f} "
              f"{100 * r['agent_cpu_share']:>9.1f}% {r['agent_rss_mb']:>8.1f}MB {100 * r['sim_cpu_share']:>7.1f}% "
              f"{r['startup_s']:>8.1f}s",
              flush=True)
    if args.signing:
        return
    r = fly(20, args.seconds, lockstep=True)
    print(f"lockstep, 20 agents: {r['realtime_factor']:.2f} sim s per wall s, "
          f"{r['activations_per_s']:.1f} activations/s, agent CPU {100 * r['agent_cpu_share']:.1f}% each")


if __name__ == "__main__":
    main()
