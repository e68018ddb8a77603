"""Engine cost per activation with the trivial algorithm (move-right), for n = 10, 100, 1000.

Prints, for each model, activations per second and microseconds per activation (CPU time of this
process, and wall time), with events dropped and the continuous-time separation check off; then
the ASYNC run again with every event kept in memory and with the separation check, as ratios to
the plain run. Each figure with a target is printed beside it (target, measured, OK/MISS), judged
on CPU time. Targets (issue 17): ASYNC <= 20 us per activation at n = 100 and <= 60 us at n = 1000;
at n = 100, keep_events within 2x and the separation check within 3x of the plain run.
"""

from __future__ import annotations

import os
import time

import numpy as np

from flock_mav.algorithms.base import Snapshot
from flock_mav.algorithms.trivial import MoveRight, MoveRightParams
from flock_mav.lcm import EngineConfig, run

PLAIN_US = {100: 20.0, 1000: 60.0}
"""ASYNC per-activation targets, by n."""
FSYNC_1000_BEFORE_US = (67.9, 84.5)
"""FSYNC at n = 1000 before and after the first speed pass (a regression), for comparison only."""
KEEP_RATIO = 2.0
SEPARATION_RATIO = 3.0
RATIO_N = 100
"""The ratio targets are set at this n; at other n the ratios are printed without one."""


def step_cost_us(n: int, reps: int = 20000) -> float:
    """The trivial step's own cost, so the engine's share can be read off."""
    alg, params = MoveRight(), MoveRightParams()
    snap = Snapshot(np.zeros((n, 2)), np.zeros(2))
    t0 = time.process_time()
    for _ in range(reps):
        alg.step(snap, None, params)
    return 1e6 * (time.process_time() - t0) / reps


def bench(n: int, model: str, activations: int, keep_events: bool = False,
          separation: bool = False) -> tuple[float, float]:
    """(CPU, wall) seconds per activation of one seeded run."""
    cfg = EngineConfig(n=n, model=model, k=2, seed=1, activations=activations, keep_events=keep_events,
                       separation=separation)
    c0, w0 = time.process_time(), time.perf_counter()
    res = run(cfg)
    looks = res.summary["activations"]
    return (time.process_time() - c0) / looks, (time.perf_counter() - w0) / looks


def verdict(measured: float, target: float) -> str:
    """One figure beside its target."""
    return f"target <= {target:g}, measured {measured:.2f}: {'OK' if measured <= target else 'MISS'}"


def main() -> None:
    """Print the table, then each figure beside its target."""
    load = os.getloadavg()
    print(f"load average before the run: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} ({os.cpu_count()} CPUs)")
    bench(100, "async", 500)  # warm-up: imports, first-call costs
    print(f"{'n':>5} {'model':>6} {'activations/s':>14} {'CPU us/act':>11} {'wall us/act':>12} {'of which step':>14}")
    plain: dict[int, float] = {}
    checks: list[str] = []
    for n in (10, 100, 1000):
        acts = 20000 if n < 1000 else 10000
        step = step_cost_us(n)
        for model in ("fsync", "ssync", "async"):
            cpu, wall = bench(n, model, acts)
            print(f"{n:>5} {model:>6} {1 / cpu:>14,.0f} {1e6 * cpu:>11.1f} {1e6 * wall:>12.1f} {step:>14.1f}")
            if model == "async":
                plain[n] = cpu
                if n in PLAIN_US:
                    checks.append(f"ASYNC n={n} CPU us/activation: {verdict(1e6 * cpu, PLAIN_US[n])}")
            elif model == "fsync" and n == 1000:
                checks.append(f"FSYNC n={n} CPU us/activation: measured {1e6 * cpu:.2f} (no target; issue 17's "
                              f"quiet-machine figures: {FSYNC_1000_BEFORE_US[0]:g} before the first pass, "
                              f"{FSYNC_1000_BEFORE_US[1]:g} after it)")
    for n in (100, 1000):
        acts = 20000 if n < 1000 else 10000
        keep_cpu, keep_wall = bench(n, "async", acts, keep_events=True)
        sep_cpu, sep_wall = bench(n, "async", acts, separation=True)
        print(f"n={n} async keeping every event: {1e6 * keep_cpu:.1f} us CPU ({1e6 * keep_wall:.1f} wall) "
              "per activation; "
              f"with the continuous-time separation check: {1e6 * sep_cpu:.1f} us CPU ({1e6 * sep_wall:.1f} wall)")
        for what, cpu, target in (("keep_events", keep_cpu, KEEP_RATIO), ("separation", sep_cpu, SEPARATION_RATIO)):
            ratio = cpu / plain[n]
            if n == RATIO_N:
                checks.append(f"ASYNC n={n} {what} / plain (CPU): {verdict(ratio, target)}")
            else:
                checks.append(f"ASYNC n={n} {what} / plain (CPU): measured {ratio:.2f} (no target at this n)")
    print("\nfigures beside their targets (issue 17):")
    for line in checks:
        print("  " + line)
    load = os.getloadavg()
    print(f"load average after the run: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")


if __name__ == "__main__":
    main()
