"""The random sweep a search is compared with: the engine's own seeded scheduler, same start and length.

Each run uses the engine's random scheduler of the same model and k (its seed varies, so do the
frames; ASYNC Moves stop early with its default probability), from the searched start, for as many
Looks as a searched schedule can have (`cli.sweep_looks`); crash figures crash one allowed robot
before a random Look.
The figure is measured from the trace by the search's own tracker.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flock_mav.lcm.config import CrashFault, EngineConfig
from flock_mav.search.model import Spec
from flock_mav.search.replay import replay


@dataclass
class RandomSweep:
    """The worst figure over `runs` random schedules, and how many reached `target` (the search's)."""

    runs: int
    looks: int
    worst: float | int
    reached: int
    false_suspicions: int


def random_sweep(spec: Spec, figure: str, looks: int, runs: int, target: float, seed: int = 0,
                 crash: bool = False) -> RandomSweep:
    """`runs` seeded random engine runs of `looks` Looks from spec's start (seeds seed .. seed + runs - 1)."""
    rng = np.random.default_rng(seed)
    worst: float | None = None
    shown: float | int = 0
    reached = fs = 0
    allowed = spec.crash_robots or tuple(range(spec.n))
    for i in range(runs):
        crashes: tuple[CrashFault, ...] = ()
        if crash:
            crashes = (CrashFault(int(rng.choice(allowed)), at_activation=int(rng.integers(1, max(looks, 1) + 1))),)
        cfg = EngineConfig(algorithm=spec.algorithm, params=spec.params, n=spec.n, model=spec.model, k=spec.k,
                           seed=seed + i, activations=max(looks, 1), start=spec.start, crashes=crashes,
                           delta_m=spec.delta_m)
        tr, _ = replay(cfg, figure)
        fs += tr.false_suspicions
        if worst is None or tr.value > worst:
            worst, shown = tr.value, tr.shown()
        if tr.value >= target - 1e-12:
            reached += 1
    return RandomSweep(runs, looks, shown, reached, fs)
