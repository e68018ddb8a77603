"""Algorithm 13's liveness traps (docs/adaptive.md), measured: who gets past the obstacles, and
whether anything touches, for Algorithm 13 ('thesis') and our 'slide' variant, with and without
alpha, in the models asked.

    python benchmarks/adaptive_traps.py                       # trap-disc, trap-gap; fsync; 3 seeds
    python benchmarks/adaptive_traps.py --models fsync,ssync,async --seeds 1
    python benchmarks/adaptive_traps.py --scenarios ch7-sim2 --seeds 3

"passed": the share of robots east of the obstacles' east edge at the end (the obstacles are all
east of the start; ch7-sim2's last disc ends at x = 17.5 m). "still": the share of robots that
moved less than 1 mm over the last 50 rounds while not past (stopped for good, as far as a finite
run shows). The scenarios replay with `flock-mav lcm --algorithm adaptive --scenario NAME
--model M --seed S --param obstacle_rule=slide --param alpha=false`.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from flock_mav.lcm import run, scenarios
from flock_mav.lcm.flocking_summary import flocking_summary
from flock_mav.obstacles import Disc


def east_edge(sc: scenarios.Scenario) -> float:
    """The largest x of any of the scenario's discs."""
    return max(o.center[0] + o.radius_m for o in sc.obstacles if isinstance(o, Disc))


def measure(name: str, rule: str, alpha: bool, model: str, seed: int) -> dict[str, float]:
    """One run's figures."""
    sc = scenarios.get(name)
    params = dataclasses.replace(sc.params("adaptive"), alpha=alpha, obstacle_rule=rule)
    cfg = sc.config("adaptive", seed, model=model, params=params)
    t0 = time.perf_counter()
    res = run(cfg)
    wall = time.perf_counter() - t0
    s = flocking_summary(res.events, cfg)
    edge = east_edge(sc)
    past = res.positions[:, 0] > edge
    looks = [e for e in res.events if e["event"] == "look"]
    late = looks[-min(len(looks), 50 * sc.n)]["positions"] if looks else res.positions.tolist()
    moved = np.hypot(*(res.positions - np.asarray(late)).T)
    still = (~past) & (moved < 1e-3)
    return {"passed": float(past.mean()), "still": float(still.mean()),
            "obstacle_collisions": s["obstacle_collisions"], "min_obstacle_clearance_m": s["min_obstacle_clearance_m"],
            "robot_collisions": s["robot_collisions"], "min_robot_distance_m": s["min_robot_distance_after_start_m"],
            "wall_s": wall}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenarios", default="trap-disc,trap-gap")
    ap.add_argument("--models", default="fsync")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--rules", default="thesis,slide")
    a = ap.parse_args()
    print(f"{'scenario':<10} {'rule':<7} {'alpha':<5} {'model':<6} {'seed':>4} {'passed':>7} {'still':>6} "
          f"{'r-o':>4} {'clear m':>8} {'r-r':>4} {'min d m':>8} {'wall s':>7}")
    for name in a.scenarios.split(","):
        seeds = range(1) if scenarios.get(name).fixed_start is not None else range(a.seeds)
        for rule in a.rules.split(","):
            for alpha in (True, False):
                for model in a.models.split(","):
                    for seed in seeds:
                        m = measure(name, rule, alpha, model, seed)
                        print(f"{name:<10} {rule:<7} {'yes' if alpha else 'no':<5} {model:<6} {seed:>4} "
                              f"{m['passed']:>7.2f} {m['still']:>6.2f} {m['obstacle_collisions']:>4} "
                              f"{m['min_obstacle_clearance_m']:>8.3f} {m['robot_collisions']:>4} "
                              f"{m['min_robot_distance_m']:>8.3f} {m['wall_s']:>7.1f}", flush=True)


if __name__ == "__main__":
    main()
