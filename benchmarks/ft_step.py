"""Microseconds per F_T activation (Algorithm 4 step alone), in two scenes, with a profile option.

Scene "formed": each robot's snapshot is a formed polygon in motion, with n//10 crashed robots
nearby; every robot is past its first k activations and carries a full memory, as in a long run.
Scene "forming": a live mission's start: robots on a grid (spacing d, whole rows on one horizontal
line), flown in lockstep for a few activations past the first k, so they are on their way to a
polygon that is not formed yet (each robot's memory is its own, as in the agents).
Target: < 200 us at n = 30 (issue 17), growth no faster than n log n (us / (n log2 n) column).
Usage: ft_step.py [--profile N] (cProfile the step in both scenes at n = N, top entries by tottime).
"""

from __future__ import annotations

import argparse
import cProfile
import io
import math
import pstats
import time

import numpy as np

from flock_mav.algorithms.base import Snapshot
from flock_mav.algorithms.ft import FaultTolerantTranslation, FTParams
from flock_mav.algorithms.ft.formation import formation_targets
from flock_mav.lcm.layouts import make_layout

TARGET_US_AT_30 = 200.0
"""Issue 17's budget for one F_T step at n = 30."""


def _snap(pos: np.ndarray, i: int) -> Snapshot:
    order = np.lexsort((pos[:, 1], pos[:, 0]))
    return Snapshot(points=pos[order], own=pos[i].copy())


def setup_formed(n: int, params: FTParams, rng: np.random.Generator) -> tuple[list[Snapshot], list[object]]:
    """Snapshots (one per robot) of a formed, moving polygon, and memories warmed up on them."""
    alg = FaultTolerantTranslation()
    crashed = n // 10
    pts = formation_targets(np.zeros(2), n - crashed, params.d_m)
    pts = pts + rng.normal(0, params.eps_r_m / 4, size=pts.shape)
    wreck = pts[1 : 1 + crashed] + np.array([params.d_m / 3, 0.0])
    world = np.concatenate([pts, wreck])
    snaps, mems = [], []
    for i in range(n - crashed):
        mem = alg.initial_memory(params)
        pos = world.copy()
        for _ in range(params.k + params.suspect_after + 2):
            res = alg.step(_snap(pos, i), mem, params)
            mem = res.memory
            pos = pos.copy()
            pos[: n - crashed] += np.array([params.leader_step(n), 0.0])  # the flock moves, wrecks stay
        snaps.append(_snap(pos, i))
        mems.append(mem)
    return snaps, mems


def setup_forming(n: int, params: FTParams, rounds: int = 12) -> tuple[list[Snapshot], list[object]]:
    """Snapshots and memories of every robot after `rounds` lockstep activations from a grid start."""
    alg = FaultTolerantTranslation()
    pos = make_layout("grid", n, params.d_m, np.random.default_rng(0))
    mems = [alg.initial_memory(params) for _ in range(n)]
    for _ in range(params.k + rounds):
        results = [alg.step(_snap(pos, i), mems[i], params) for i in range(n)]
        mems = [r.memory for r in results]
        pos = np.array([r.destination for r in results])
    return [_snap(pos, i) for i in range(n)], mems


SCENES = {"formed": lambda n, p: setup_formed(n, p, np.random.default_rng(n)), "forming": setup_forming}


def bench(scene: str, n: int, repeat: int = 5) -> float:
    """Best-of-`repeat` mean microseconds per step over all robots' snapshots."""
    params = FTParams(k=2, model="async")
    alg = FaultTolerantTranslation()
    snaps, mems = SCENES[scene](n, params)
    rounds = max(1, 3000 // len(snaps))
    best = math.inf
    for _ in range(repeat):
        t0 = time.process_time()
        for _ in range(rounds):
            for s, m in zip(snaps, mems, strict=True):
                alg.step(s, m, params)
        best = min(best, (time.process_time() - t0) / (rounds * len(snaps)))
    return best * 1e6


def profile(scene: str, n: int, top: int = 14) -> str:
    """cProfile of 3000 steps in `scene` at n robots: the top entries by own time."""
    params = FTParams(k=2, model="async")
    alg = FaultTolerantTranslation()
    snaps, mems = SCENES[scene](n, params)
    rounds = max(1, 3000 // len(snaps))
    prof = cProfile.Profile()
    prof.enable()
    for _ in range(rounds):
        for s, m in zip(snaps, mems, strict=True):
            alg.step(s, m, params)
    prof.disable()
    out = io.StringIO()
    pstats.Stats(prof, stream=out).sort_stats("tottime").print_stats(top)
    return out.getvalue()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profile", type=int, default=0, metavar="N", help="profile both scenes at n = N")
    args = ap.parse_args()
    if args.profile:
        for scene in SCENES:
            print(f"== {scene}, n = {args.profile}")
            print(profile(scene, args.profile))
        return
    print("CPU microseconds per F_T step (process time, best of 5)")
    print(f"{'scene':>8} {'n':>5} {'us/activation':>14} {'us/(n log2 n)':>14} {'target':>10}")
    for scene, sizes in (("formed", (10, 30, 100)), ("forming", (10, 20, 30, 100))):
        for n in sizes:
            us = bench(scene, n)
            target = f"< {TARGET_US_AT_30:.0f}" if n == 30 else ""
            print(f"{scene:>8} {n:>5} {us:>14.1f} {us / (n * math.log2(n)):>14.3f} {target:>10}")


if __name__ == "__main__":
    main()
