"""Named scenarios: chapter 7's two simulations as engine configurations.

ch7-sim1: 20 robots, sensing range 2.0 m, F = (0.1, 0) per activation, d = 1.5 m, random start
(seeded), no obstacles. ch7-sim2: the same with 3 discs of different sizes on the group's way.
trap-disc and trap-gap: Algorithm 13's liveness traps (docs/adaptive.md): a lone robot heading
for the centre of a disc, and the ch7 flock heading for a 0.6 m gap between two discs.
The thesis gives neither the start region nor the obstacles' places and sizes, nor the safety
margin l; the choices below are ours (docs/adaptive.md, docs/thesis-notes.md chapter 7).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from flock_mav.algorithms.adaptive import AdaptiveParams
from flock_mav.algorithms.olfati_saber import OlfatiSaberParams
from flock_mav.algorithms.reynolds import ReynoldsParams
from flock_mav.errors import ParameterError
from flock_mav.lcm.config import EngineConfig
from flock_mav.obstacles import Disc, Obstacle

N_ROBOTS = 20
SENSING_RANGE_M = 2.0
DESIRED_DISTANCE_M = 1.5
FLOCKING_VECTOR_M = (0.1, 0.0)
START_SQUARE_M = 4.0
"""Side of the square (south-west corner at the origin) the robots start in, uniformly at random."""
START_MIN_GAP_M = 0.5
"""Random start points closer than this to an earlier one are drawn again (no collision at t = 0)."""

CH7_OBSTACLES: tuple[Obstacle, ...] = (
    Disc((10.0, 3.5), 1.5),
    Disc((14.0, 0.0), 1.0),
    Disc((17.0, 3.0), 0.5),
)


@dataclass(frozen=True)
class Scenario:
    """A named run: robots, sensing range, obstacles, length, and each algorithm's parameters."""

    name: str
    description: str
    obstacles: tuple[Obstacle, ...]
    rounds: int
    n: int = N_ROBOTS
    sensing_range_m: float = SENSING_RANGE_M
    desired_distance_m: float = DESIRED_DISTANCE_M
    flocking_vector_m: tuple[float, float] = FLOCKING_VECTOR_M
    fixed_start: tuple[tuple[float, float], ...] | None = None

    def start(self, seed: int) -> np.ndarray:
        """(n, 2) start positions: `fixed_start`, or uniform in the start square at least
        START_MIN_GAP_M apart, from `seed` alone."""
        if self.fixed_start is not None:
            return np.array(self.fixed_start, dtype=np.float64).reshape(self.n, 2)
        rng = np.random.default_rng(seed)
        pts = np.empty((self.n, 2))
        placed = 0
        while placed < self.n:
            p = rng.uniform(0.0, START_SQUARE_M, size=2)
            if placed == 0 or float(np.hypot(*(pts[:placed] - p).T).min()) >= START_MIN_GAP_M:
                pts[placed] = p
                placed += 1
        return pts

    def config(self, algorithm: str, seed: int, *, model: str = "fsync", k: int = 1,
               rounds: int | None = None, trace: str | None = None, params: Any = None) -> EngineConfig:
        """The engine run of this scenario: one shared frame (chapter 7), `rounds` rounds' worth of
        activations (n per round), the scenario's sensing range and obstacles; `params` replaces
        the scenario's parameters for `algorithm`."""
        return EngineConfig(
            algorithm=algorithm, params=self.params(algorithm) if params is None else params, n=self.n,
            model=model, k=k, seed=seed,
            activations=self.n * (self.rounds if rounds is None else rounds), start=self.start(seed),
            sensing_range_m=self.sensing_range_m, obstacles=self.obstacles, frame_offset_m=0.0,
            trace=trace, extra={"scenario": self.name},
        )

    def params(self, algorithm: str) -> Any:
        """The parameters `algorithm` runs this scenario with."""
        common = {"flocking_vector_m": self.flocking_vector_m}
        if algorithm == "adaptive":
            return AdaptiveParams(desired_distance_m=self.desired_distance_m, range_m=self.sensing_range_m,
                                  safety_margin_m=1.6, **common)
        if algorithm == "reynolds":
            return ReynoldsParams(range_m=self.sensing_range_m, separation_m=self.desired_distance_m,
                                  **common)
        if algorithm == "olfati-saber":
            return OlfatiSaberParams(desired_distance_m=self.desired_distance_m,
                                     interaction_range_m=1.2 * self.desired_distance_m,
                                     obstacle_distance_m=0.6 * self.desired_distance_m, **common)
        raise ParameterError("algorithm", f"scenario {self.name} has parameters for {', '.join(ALGORITHMS)}",
                             algorithm)


ALGORITHMS = ("adaptive", "reynolds", "olfati-saber")

GAP_M = 0.6
"""The gap between trap-gap's two discs."""
TRAP_GAP_OBSTACLES: tuple[Obstacle, ...] = (
    Disc((10.0, START_SQUARE_M / 2 + 1.5 + GAP_M / 2), 1.5),
    Disc((10.0, START_SQUARE_M / 2 - 1.5 - GAP_M / 2), 1.5),
)

SCENARIOS: dict[str, Scenario] = {
    "ch7-sim1": Scenario("ch7-sim1", "chapter 7 simulation 1: no obstacles", (), rounds=200),
    "ch7-sim2": Scenario("ch7-sim2", "chapter 7 simulation 2: three discs on the way", CH7_OBSTACLES,
                         rounds=350),
    "trap-disc": Scenario("trap-disc", "a lone robot heading for the centre of a 1.5 m disc 10 m east",
                          (Disc((10.0, 0.0), 1.5),), rounds=200, n=1, fixed_start=((0.0, 0.0),)),
    "trap-gap": Scenario("trap-gap", "the ch7 flock heading for a 0.6 m gap between two 1.5 m discs",
                         TRAP_GAP_OBSTACLES, rounds=600),
}


def get(name: str) -> Scenario:
    """The scenario called `name` (ParameterError naming the choices otherwise)."""
    try:
        return SCENARIOS[name]
    except KeyError:
        rule = f"unknown scenario; choose one of {', '.join(SCENARIOS)}"
        raise ParameterError("scenario", rule, name) from None
