"""How many agents with telemetry perception one machine flies in real time, Looking at 10 Hz.

Each of N vehicles broadcasts GLOBAL_POSITION_INT at 10 Hz to all others over the simulator's swarm
radio (N x (N - 1) fixes per broadcast round, no loss, no latency); each F_T agent keeps its
neighbour table from its swarm connection and Looks at the simulator's FLOCK_LOOK, sent by the `free`
schedule at 10 Hz per vehicle (so the simulator counts the activations). Real time (speed-up 1),
vehicles hovering in GUIDED. Prints the real-time factor held, activations per second against
asked, fixes delivered per second, and CPU and memory per agent and of the simulator.

    python benchmarks/telemetry_scale.py [--seconds 15] [--sizes 10,30]
"""

from __future__ import annotations

import argparse

from mission_scale import fly


def main() -> None:
    """Print one line per fleet size."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=15.0)
    p.add_argument("--sizes", default="10,30")
    args = p.parse_args()
    print(f"{'N':>4} {'real-time':>10} {'act/s':>8} {'asked/s':>8} {'fixes/s':>8} {'agent CPU':>10} "
          f"{'agent RSS':>10} {'sim CPU':>8} {'start-up':>9} {'resends':>8}")
    for n in (int(x) for x in args.sizes.split(",")):
        r = fly(n, args.seconds, telemetry=True)
        print(f"{n:>4} {r['realtime_factor']:>9.2f}x {r['activations_per_s']:>8.1f} {r['asked_per_s']:>8.1f} "
              f"{r['fixes_per_s']:>8.0f} {100 * r['agent_cpu_share']:>9.1f}% {r['agent_rss_mb']:>8.1f}MB "
              f"{100 * r['sim_cpu_share']:>7.1f}% {r['startup_s']:>8.1f}s {r['resends']:>8}", flush=True)


if __name__ == "__main__":
    main()
