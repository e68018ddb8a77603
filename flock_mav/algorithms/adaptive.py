"""Adaptive flocking with obstacle avoidance (thesis ch. 7, Algorithm 13), oblivious robots.

Robots share one coordinate system and the flocking vector F. One activation: attract to / repel
from every neighbour towards the desired distance d (Equation 2, with the sign of Eq. 2, not of
Algorithm 13 line 1), add F, cap at the sensing range r (Eq. 5), then, if obstacles are seen, add
the obstacle repulsion within the safety margin l (Eqs. 3-4, with the sign of Algorithm 13 line 8),
scaled by alpha = max(1, |V_i| / |V_obs|), and move at most d_min (Eq. 6). docs/thesis-notes.md,
"Chapter 7", derives these choices.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from flock_mav.algorithms.base import Report, Snapshot, StepResult
from flock_mav.errors import ParameterError
from flock_mav.geometry import EPS_M


@dataclass(frozen=True, slots=True)
class AdaptiveParams:
    """Algorithm 13's constants, in the shared frame (x east, y north, metres).

    desired_distance_m: d, the distance each robot keeps to its neighbours (chapter 7: 1.5 m).
    range_m: r, neighbours and obstacles count when strictly closer than r (Eq. 1); also the cap
        on |V_i| (Eq. 5). Must exceed d (the thesis assumes d < r). Chapter 7: 2.0 m.
    flocking_vector_m: F, the shared displacement per activation (chapter 7: (0.1, 0)).
    safety_margin_m: l, obstacles closer than l repel (Eq. 3). The thesis gives no value; 1.6 m is
        the contact-free bound max_pre_obstacle_step_m for the other defaults (thesis notes, 7.1).
    alpha: scale V_obs by section 7.1's alpha (True) or add it as Algorithm 13 line 8 prints (False).
    obstacle_rule: OBSTACLE_RULES. 'thesis': Algorithm 13. 'slide' (ours, beyond the thesis): when
        the obstacle term cancels the wish to move or turns it into the obstacle, move along the
        nearest obstacle's tangent instead, still at most d_min (docs/adaptive.md, the traps).
    """

    desired_distance_m: float = 1.5
    range_m: float = 2.0
    flocking_vector_m: tuple[float, float] = (0.1, 0.0)
    safety_margin_m: float = 1.6
    alpha: bool = True
    obstacle_rule: str = "thesis"

    def __post_init__(self) -> None:
        if not (math.isfinite(self.desired_distance_m) and self.desired_distance_m > 0):
            raise ParameterError("desired_distance_m", "must be a finite number > 0", self.desired_distance_m)
        if not (math.isfinite(self.range_m) and self.range_m > self.desired_distance_m):
            raise ParameterError("range_m", "must be finite and > desired_distance_m (d < r)", self.range_m)
        f = self.flocking_vector_m
        if len(f) != 2 or not all(math.isfinite(x) for x in f):
            raise ParameterError("flocking_vector_m", "must be two finite numbers (x east, y north)", f)
        if not (math.isfinite(self.safety_margin_m) and self.safety_margin_m >= 0):
            raise ParameterError("safety_margin_m", "must be a finite number >= 0", self.safety_margin_m)
        if not isinstance(self.alpha, bool):
            raise ParameterError("alpha", "must be true or false", self.alpha)
        if self.obstacle_rule not in OBSTACLE_RULES:
            raise ParameterError("obstacle_rule", f"must be one of {', '.join(OBSTACLE_RULES)}", self.obstacle_rule)


OBSTACLE_RULES: tuple[str, ...] = ("thesis", "slide")


def max_pre_obstacle_step_m(params: AdaptiveParams) -> float:
    """A bound B on |V_i| after line 4: min(r, max(d, r - d) + |F|).

    With l >= B a robot that starts outside every obstacle never reaches one (thesis notes, 7.1).
    """
    d, r = params.desired_distance_m, params.range_m
    return min(r, max(d, r - d) + float(np.hypot(*params.flocking_vector_m)))


def neighbour_vector(own: np.ndarray, others: np.ndarray, d: float, r: float) -> tuple[np.ndarray, int]:
    """Equation 2 (attraction beyond d, repulsion within d) over the neighbours strictly within r.

    Returns (V_nbs, N_i). A robot at the very same position as `own` gives no direction; it counts
    as a neighbour (it is within r) but contributes nothing.
    """
    if len(others) == 0:
        return np.zeros(2), 0
    diff = others - own
    dist = np.hypot(diff[:, 0], diff[:, 1])
    near = dist < r
    n = int(near.sum())
    usable = near & (dist > EPS_M)
    if not usable.any():
        return np.zeros(2), n
    unit = diff[usable] / dist[usable, None]
    v = (unit * (dist[usable] - d)[:, None]).sum(axis=0) / (n + 1)
    return v, n


def obstacle_vector(own: np.ndarray, obstacle_points: np.ndarray, l_m: float) -> np.ndarray:
    """Equations 3-4 with Algorithm 13's sign: sum of (q_i - O_k)/|q_i - O_k| * Sat(l - |q_i - O_k|)."""
    if len(obstacle_points) == 0:
        return np.zeros(2)
    diff = own - obstacle_points
    dist = np.hypot(diff[:, 0], diff[:, 1])
    ok = dist > EPS_M
    sat = np.maximum(0.0, l_m - dist[ok])
    return (diff[ok] / dist[ok, None] * sat[:, None]).sum(axis=0)


def alpha_coefficient(v_i: np.ndarray, v_obs: np.ndarray) -> float:
    """alpha = |V_i| / |V_obs| when |V_obs| < |V_i|, else 1 (section 7.1's text); 1 when V_obs = 0."""
    n_obs = float(np.hypot(*v_obs))
    n_i = float(np.hypot(*v_i))
    if n_obs <= 0.0 or n_obs >= n_i:
        return 1.0
    return n_i / n_obs


def slide_along(own: np.ndarray, seen: np.ndarray, v: np.ndarray, w: np.ndarray) -> np.ndarray:
    """The 'slide' rule: when w (V with the obstacle term) keeps less than half of V's progress,
    move V's length along the nearest obstacle's tangent instead; the side
    is V's own tangential side, or the left of the inward normal when V is head-on (every robot
    turns the same way round, so neighbours do not split on a tie). The caller still caps the step
    at d_min, which is all Lemma 23's no-contact argument uses."""
    v_size = float(np.hypot(*v))
    if v_size <= 0.0:
        return w
    near = seen[int(np.argmin(np.hypot(*(own - seen).T)))]
    normal = own - near
    n_size = float(np.hypot(*normal))
    if n_size <= EPS_M:
        return w
    normal = normal / n_size  # away from the obstacle
    progress = float(w @ v) / v_size
    if progress >= 0.5 * v_size:
        return w
    tangent = np.array([-normal[1], normal[0]])
    side = float(v @ tangent)
    if abs(side) <= 1e-12 * v_size:
        side = 1.0
    return tangent * math.copysign(v_size, side)


class AdaptiveFlocking:
    """Algorithm 13 as one oblivious Compute step."""

    name: ClassVar[str] = "adaptive"
    oblivious: ClassVar[bool] = True
    Params: ClassVar[type] = AdaptiveParams

    def check(self, params: AdaptiveParams, n_robots: int, n_crashes: int) -> None:
        if n_robots < 1:
            raise ParameterError("n", "must be >= 1", n_robots)
        if n_crashes < 0 or n_crashes > n_robots:
            raise ParameterError("crashes", "must be between 0 and n", n_crashes)

    def initial_memory(self, params: AdaptiveParams) -> None:
        return None

    def step(self, snapshot: Snapshot, memory: None, params: AdaptiveParams) -> StepResult:
        own = np.asarray(snapshot.own, dtype=np.float64)
        d, r, l_m = params.desired_distance_m, params.range_m, params.safety_margin_m
        v_nbs, n_nbs = neighbour_vector(own, snapshot.others, d, r)
        v = v_nbs + np.asarray(params.flocking_vector_m, dtype=np.float64)
        size = float(np.hypot(*v))
        capped = size > r
        if capped:
            v = v / size * r
        values: dict[str, float | int | str | bool] = {"neighbours": n_nbs, "capped": capped}
        obstacles = np.asarray(snapshot.obstacle_points, dtype=np.float64).reshape(-1, 2)
        if len(obstacles):
            dist = np.hypot(*(own - obstacles).T)
            seen = obstacles[dist < r]
            if len(seen):
                d_min = float(np.hypot(*(own - seen).T).min())
                v_obs = obstacle_vector(own, seen, l_m)
                alpha = alpha_coefficient(v, v_obs) if params.alpha else 1.0
                w = v + alpha * v_obs
                if params.obstacle_rule == "slide":
                    w = slide_along(own, seen, v, w)
                w_size = float(np.hypot(*w))
                d_t = min(w_size, d_min)
                v = w / w_size * d_t if w_size > 0.0 else np.zeros(2)
                values.update(d_min_m=d_min, alpha=alpha, d_t_m=d_t, obstacles=len(seen))
        values["step_m"] = float(np.hypot(*v))
        dest = own + v
        return StepResult(destination=dest, memory=None, report=Report(target=dest, values=values))
