"""The figures a schedule search maximises, kept Look by Look (the search) or read from a trace (replay).

One Tracker serves both: the search feeds it its own Looks, reports, crashes and motions; `from_trace`
feeds it an engine trace's events, so a replayed schedule's figure is computed by the same code.

- `unchanged`: a live robot's unchanged Looks: the longest run of an observer's consecutive Looks at
  which another, live robot stood where the observer had last seen it (Algorithm 1's counter c + 1).
- `latency`: detection latency of a crash: the observer's Looks from its first Look after the crash
  up to the one whose Compute suspects the crashed robot (as `metrics/ft_claims.py` counts it). Computes
  since the crash that did not suspect it are kept too (`undetected`: the latency will exceed them;
  above the detector's threshold + 1 they would break completeness), and guide the beam.
- `d-distance`: Definition 10's D between the live robots and F_T's polygon led by the agreed leader
  (the live robot ranked first at the start, Algorithm 2), at each Look; the largest.
- `closest`: the closest approach of two robots over continuous time (maximised as its negative).
- `reform`: after a crash, the last Look (counted from the crash, all robots' Looks) at which some
  live robot is more than eps_r from its target: the formation has not re-formed before it
  (`ft_claims`' time_to_reform is this plus one, when the run ends formed).

False suspicions (a live robot suspected) are counted under every figure.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from flock_mav.algorithms.ft.formation import formation_targets
from flock_mav.algorithms.ft.ranking import rank_order
from flock_mav.geometry import EPS_M
from flock_mav.metrics.formation import d_distance

FIGURES = ("unchanged", "latency", "d-distance", "closest", "reform")
CRASH_FIGURES = ("latency", "reform")
"""Figures that need a crash: the search may crash one robot (n >= 4 for F_T's n - 3 bound)."""
NO_CRASH = -1


class Tracker:
    """Running state of one figure along a run (plus false suspicions); `value` is its worst so far."""

    def __init__(self, figure: str, n: int, d_m: float = 1.0, eps_r_m: float = 0.2) -> None:
        if figure not in FIGURES:
            raise ValueError(f"figure must be one of {', '.join(FIGURES)}, got {figure!r}")
        self.figure, self.n, self.d_m, self.eps_r_m = figure, n, d_m, eps_r_m
        self.best = 0.0
        self.false_suspicions = 0
        self.first_false: tuple[int, int, int] | None = None  # (observer, its Look, suspected)
        self.activations = np.zeros(n, dtype=np.int64)
        self.last_seen = np.full((n, n, 2), np.nan)
        self.runs = np.zeros((n, n), dtype=np.int64)
        self.crash_a0 = np.full((n, n), NO_CRASH, dtype=np.int64)  # [crashed, observer]: its Looks before
        self.latency = np.zeros((n, n), dtype=np.int64)  # 0: not detected yet
        self.missed = np.zeros((n, n), dtype=np.int64)  # Computes since the crash not suspecting it
        self.order: np.ndarray = np.arange(n)
        self.since_crash = NO_CRASH
        self.min_sep = math.inf
        self.sep_t = 0.0

    def copy(self) -> Tracker:
        """An independent copy."""
        c = Tracker.__new__(Tracker)
        c.__dict__.update(self.__dict__)
        for name in ("activations", "last_seen", "runs", "crash_a0", "latency", "missed"):
            setattr(c, name, getattr(self, name).copy())
        return c

    def key(self) -> bytes:
        """What the figure's future depends on (its worst-so-far excluded)."""
        if self.figure == "unchanged":
            return self.last_seen.tobytes() + self.runs.tobytes()
        if self.figure == "latency":
            return (self.activations.tobytes() + self.crash_a0.tobytes() + (self.latency > 0).tobytes()
                    + self.missed.tobytes())
        if self.figure == "reform":
            return b"%d" % self.since_crash
        return b""

    @property
    def value(self) -> float:
        """The worst figure so far (`closest`: minus the closest approach in metres)."""
        return self.best

    def potential(self) -> float:
        """The figure's current pressure, a tie-break for a guided search (the run in progress)."""
        if self.figure == "unchanged":
            return float(self.runs.max(initial=0))
        if self.figure == "latency":
            return float(self.undetected)
        return 0.0

    @property
    def undetected(self) -> int:
        """Most Computes of one observer since a crash that did not suspect the crashed robot (yet)."""
        return int(np.where(self.latency == 0, self.missed, 0).max(initial=0))

    def shown(self) -> float | int:
        """The figure in its own unit: Looks, metres."""
        if self.figure == "closest":
            return self.min_sep
        if self.figure == "d-distance":
            return self.best
        return int(self.best)

    # -- what happens along a run ----------------------------------------------------------------
    def start(self, start: np.ndarray) -> None:
        """The run's start: the agreed rank order, the start's closest pair."""
        self.order = rank_order(np.asarray(start, dtype=np.float64))
        if self.figure == "closest" and self.n > 1:
            d = np.hypot(*(start[:, None, :] - start[None, :, :]).transpose(2, 0, 1))
            np.fill_diagonal(d, np.inf)
            self._sep(float(d.min()))

    def look(self, i: int, now: np.ndarray, crashed: np.ndarray) -> int:
        """Robot i Looks and sees the true positions `now`; returns its activation number."""
        self.activations[i] += 1
        if self.figure == "unchanged":
            prev = self.last_seen[i]
            same = np.all(np.abs(now - prev) <= EPS_M, axis=1)  # nan (never seen) compares False
            self.runs[i] = np.where(same, self.runs[i] + 1, 0)
            self.runs[i, i] = 0
            self.last_seen[i] = now
            live = ~crashed
            self.best = max(self.best, float(self.runs[i, live].max(initial=0)))
        elif self.figure in ("d-distance", "reform"):
            order = [r for r in self.order if not crashed[r]]
            pts = now[order]
            targets = formation_targets(pts[0], len(order), self.d_m)
            if self.figure == "d-distance":
                self.best = max(self.best, d_distance(pts, targets))
            elif self.since_crash != NO_CRASH:
                self.since_crash += 1
                if float(np.hypot(*(pts - targets).T).max()) > self.eps_r_m:
                    self.best = max(self.best, float(self.since_crash))
        return int(self.activations[i])

    def report(self, i: int, activation: int, suspected: Iterable[int | None]) -> None:
        """Robot i's Compute for its Look number `activation` suspected these robots."""
        suspected = list(suspected)
        if self.figure == "latency":
            after = (self.crash_a0[:, i] != NO_CRASH) & (activation > self.crash_a0[:, i]) & (self.latency[:, i] == 0)
            for c in np.flatnonzero(after):
                if int(c) not in suspected:
                    self.missed[c, i] += 1
        for j in suspected:
            if j is None:
                continue
            a0 = self.crash_a0[j, i]
            if a0 == NO_CRASH or activation <= a0:  # j had not crashed at i's Look
                self.false_suspicions += 1
                if self.first_false is None:
                    self.first_false = (i, activation, j)
            elif self.figure == "latency" and self.latency[j, i] == 0:
                self.latency[j, i] = activation - a0
                self.best = max(self.best, float(self.latency[j, i]))

    def crash(self, c: int, looks: int) -> None:
        """Robot c crashes after `looks` Looks of all robots."""
        self.crash_a0[c] = self.activations
        self.crash_a0[c, c] = NO_CRASH
        self.since_crash = 0

    def separation(self, s: Any, t: float) -> None:
        """Closest approach over [self.sep_t, t], motions linear meanwhile (state `s`: pos, vel, phase)."""
        ta, self.sep_t = self.sep_t, max(self.sep_t, t)
        if self.figure != "closest" or t <= ta:
            return
        moving = s.phase == 2
        if not moving.any():
            return
        p = s.at(ta)
        v = np.where(moving[:, None], s.vel, 0.0)
        iu, ju = np.triu_indices(self.n, 1)
        rp, rv = p[ju] - p[iu], v[ju] - v[iu]
        vv = (rv**2).sum(axis=1)
        pv = (rp * rv).sum(axis=1)
        tau = np.clip(np.where(vv > 0, -pv / np.where(vv > 0, vv, 1.0), 0.0), 0.0, t - ta)
        d = np.hypot(*(rp + rv * tau[:, None]).T)
        self._sep(float(d.min()))

    def _sep(self, d: float) -> None:
        self.min_sep = min(self.min_sep, d)
        self.best = -self.min_sep


def from_trace(figure: str, events: list[Mapping[str, Any]], n: int, start: np.ndarray,
               summary: Mapping[str, Any] | None = None, d_m: float = 1.0, eps_r_m: float = 0.2) -> Tracker:
    """The tracker fed an engine trace (look, compute, crash events); `closest` takes the engine's own
    continuous-time figure from the summary."""
    tr = Tracker(figure, n, d_m, eps_r_m)
    tr.start(np.asarray(start, dtype=np.float64))
    crashed = np.zeros(n, dtype=bool)
    for e in events:
        kind = e.get("event")
        if kind == "look":
            tr.look(int(e["robot"]), np.asarray(e["positions"], dtype=np.float64), crashed)
        elif kind == "compute":
            sus = (e.get("report") or {}).get("suspected")
            if sus is not None:
                tr.report(int(e["robot"]), int(e["activation"]), sus)
        elif kind == "crash":
            crashed[int(e["robot"])] = True
            tr.crash(int(e["robot"]), 0)
    if figure == "closest" and summary is not None and summary.get("min_separation_m") is not None:
        tr.min_sep = float(summary["min_separation_m"])
        tr.best = -tr.min_sep
    return tr
