"""Parameters of F_R (thesis ch. 5, Algorithms 7-11; ch. 6, Algorithm 12) and the bounds derived
from them, defined once: the step bound of Algorithms 8-9, the search disc of Algorithm 10, and the
Theorem 12 bounds the metrics compare against.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from flock_mav.algorithms.fr.shared import check_counts, check_edge_and_k
from flock_mav.errors import ParameterError

MOTIONS: tuple[str, ...] = (
    "hold", "forward", "backward", "left", "right", "rotate-cw", "rotate-ccw", "wander", "path",
)
"""The leader's own wish (Figure 5.4). forward/backward/left/right: +y/-y/-x/+x; rotate-*: about
the formation's centre; wander: a deterministic meander; path: the waypoints in Snapshot.path;
hold: stay (with the tiny moves Assumption 3 needs)."""

STEP_RULES: tuple[str, ...] = ("sound", "thesis")
"""'thesis': step = min(d/2k(k+1), xi/nk), a k-th of the search radius, as printed. 'sound': a
(k+1)-th of it, because in SSYNC a robot can move k+1 times between two Looks of another one
(docs/thesis-notes.md, Algorithm 10)."""

ASSIGN_RULES: tuple[str, ...] = ("first", "thesis")
"""'thesis': Assign_Rank at each of the first k activations (Algorithm 10, line 2); 'first': only at
the first, then tracking (docs/thesis-notes.md, Lemma 10)."""

RESET_READINGS: tuple[str, ...] = ("thesis", "spread")
"""How Algorithm 12 sits in Algorithm 7. 'thesis': it is the rank step (Figure 6.3); after Reset and
Assign_Rank the robot makes its leader or follower move in the same activation, Reset() giving the
configuration Assign_Rank ranks. 'spread': our first reading, the activation's Move is Reset()'s move
to that configuration (with the grace period it needs; docs/thesis-notes.md, Algorithm 12)."""

DETECTOR_RULES: tuple[str, ...] = ("thesis", "tight")
"""Algorithm 11 suspects a point seen unchanged more than k times ('thesis'); 'tight' suspects at k
(Algorithm 1's c >= k), which SSYNC also allows."""


@dataclass(frozen=True, slots=True)
class FRParams:
    """Inputs of Algorithm 7 (names follow the thesis; metres and radians, the robot's own frame).

    d_m: polygon edge d. xi_m: xi of Definition 12, D(E, T) <= xi. k: scheduler bound.
    motion: the leader's wish (MOTIONS). heading_rad: for motion 'forward' etc. None; for
    'wander' the initial heading. leader_step_m: the leader's step when the formation holds
    (None: step/(k+1), so a follower activated once per k+1 leader moves keeps up; Algorithm 8
    allows anything up to the step bound). formed_margin: Algorithm 8's "S_correct satisfies
    Definition 3" is taken as D <= formed_margin * xi (1.0: as printed; the default 0.5 keeps the
    leader slow until re-formation is well under way, docs/thesis-notes.md, Lemma 17).
    step_rule, assign_rule, detector: see the tuples above.
    reset: Algorithm 12 (persistent rank with Reset, for memory corruption, ch. 6). reset_reading:
    RESET_READINGS. reset_grace: after a Reset, ignore "not an approximate formation" while the
    robots re-form (False: line 8 as printed; None, the default: on for 'spread', which without it
    resets at every activation and never flocks, off for 'thesis'; docs/thesis-notes.md, Algorithm 12).
    """

    d_m: float = 1.0
    xi_m: float = 0.5
    k: int = 1
    motion: str = "rotate-cw"
    heading_rad: float | None = None
    leader_step_m: float | None = None
    formed_margin: float = 0.5
    step_rule: str = "sound"
    assign_rule: str = "first"
    detector: str = "thesis"
    reset: bool = False
    reset_reading: str = "thesis"
    reset_grace: bool | None = None

    def __post_init__(self) -> None:
        validate(self)

    @property
    def suspect_after(self) -> int:
        """Algorithm 11's threshold on a point's stillness counter (suspect when counter >= this)."""
        return self.k + 1 if self.detector == "thesis" else self.k

    @property
    def grace_after_reset(self) -> bool:
        """Whether a Reset starts Algorithm 12's grace period (reset_grace, or its reading's default)."""
        return self.reset_reading == "spread" if self.reset_grace is None else self.reset_grace


def validate(p: FRParams) -> None:
    """Raise ParameterError naming the first parameter that breaks its rule."""
    check_edge_and_k(p.d_m, p.k)
    if not _finite(p.xi_m) or not 0 < p.xi_m <= p.d_m:
        raise ParameterError("xi_m", "must satisfy 0 < xi <= d (thesis 5.1.1: d >= xi)", p.xi_m)
    if p.motion not in MOTIONS:
        raise ParameterError("motion", f"must be one of {', '.join(MOTIONS)}", p.motion)
    if p.heading_rad is not None and not _finite(p.heading_rad):
        raise ParameterError("heading_rad", "must be a finite angle", p.heading_rad)
    if p.leader_step_m is not None and (not _finite(p.leader_step_m) or p.leader_step_m <= 0):
        raise ParameterError("leader_step_m", "must be a finite number > 0", p.leader_step_m)
    if not _finite(p.formed_margin) or not 0 < p.formed_margin <= 1:
        raise ParameterError("formed_margin", "must satisfy 0 < formed_margin <= 1", p.formed_margin)
    for name, value, allowed in (("step_rule", p.step_rule, STEP_RULES), ("assign_rule", p.assign_rule, ASSIGN_RULES),
                                 ("detector", p.detector, DETECTOR_RULES),
                                 ("reset_reading", p.reset_reading, RESET_READINGS)):
        if value not in allowed:
            raise ParameterError(name, f"must be one of {', '.join(allowed)}", value)
    for name, flag in (("reset", p.reset), ("reset_grace", p.reset_grace)):
        if not isinstance(flag, bool) and not (name == "reset_grace" and flag is None):
            raise ParameterError(name, "must be true or false", flag)


def check_run(p: FRParams, n_robots: int, n_crashes: int) -> None:
    """Rules tying params to a run: F_T's n >= 3 and <= n-3 crashes, and a leader step within bound."""
    validate(p)
    check_counts(n_robots, n_crashes)
    bound = step_bound(p, n_robots)
    if p.leader_step_m is not None and p.leader_step_m > bound * (1 + 1e-12):
        raise ParameterError("leader_step_m", f"must be <= the step bound {bound:.6g} m for n={n_robots} "
                             "(Algorithm 8)", p.leader_step_m)


def search_radius(p: FRParams, n: int) -> float:
    """Algorithm 10's search disc min(d/2(k+1), xi/n)."""
    return min(p.d_m / (2 * (p.k + 1)), p.xi_m / n)


def step_bound(p: FRParams, n: int) -> float:
    """Largest move per activation: the search disc over k (thesis) or over k+1 (sound)."""
    return search_radius(p, n) / (p.k if p.step_rule == "thesis" else p.k + 1)


def leader_step(p: FRParams, n: int) -> float:
    """The leader's step while the formation holds (m = 1 in Algorithm 8)."""
    return p.leader_step_m if p.leader_step_m is not None else step_bound(p, n) / (p.k + 1)


def theorem12_bounds(d_m: float, xi_m: float, k: int, n: int) -> tuple[float, float]:
    """Theorem 12: line speed min(d/2k(k+1), xi/nk) and angular velocity min(pi/nk(k+1), 2 pi xi/n^2 k d)
    per activation, n the number of correct robots."""
    v = min(d_m / (2 * k * (k + 1)), xi_m / (n * k))
    w = min(math.pi / (n * k * (k + 1)), 2 * math.pi * xi_m / (n * n * k * d_m))
    return v, w


def _finite(x: object) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)
