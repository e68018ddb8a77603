"""Telemetry perception: the age of the fixes agents used at their Looks, and false suspicions after stale fixes.

Plain data in, figures out: the agents' `look` records (flock_mav/agent/core.py) and the fixes each
receiver heard (its swarm tlog), all in one clock (the review's record seconds).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from flock_mav.metrics.detection import Mistake


@dataclass(frozen=True)
class LookRecord:
    """One agent's Look as its log tells it: when, how long it waited for news, its freshest-fix figures."""

    observer: int
    t_s: float
    look_id: int
    waited_s: float
    age_s_max: float | None
    """Age of the oldest fix used that was not silent (None: every neighbour silent)."""
    silent: int = 0
    """Neighbours silent at this Look (unheard for silence_s: kept at their last fix)."""
    neighbours: int = 0


def spread(values: Iterable[float]) -> dict[str, float | int | None]:
    """Median, 99th percentile and max of `values` (None when there are none), with their count."""
    x = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=np.float64)
    if len(x) == 0:
        return {"count": 0, "median": None, "p99": None, "max": None}
    return {"count": int(len(x)), "median": float(np.median(x)), "p99": float(np.percentile(x, 99)),
            "max": float(x.max())}


def _figures(looks: Sequence[LookRecord]) -> dict[str, object]:
    return {"looks": len(looks), "looks_waited": sum(1 for lk in looks if lk.waited_s > 0),
            "looks_with_silent": sum(1 for lk in looks if lk.silent > 0),
            "fix_age_s": spread(lk.age_s_max for lk in looks if lk.age_s_max is not None),
            "wait_s": spread(lk.waited_s for lk in looks)}


def look_figures(looks: Iterable[LookRecord]) -> dict[str, object]:
    """Per observer and overall: Looks, Looks that waited, and the spread of fix age and wait at a Look."""
    per: dict[int, list[LookRecord]] = {}
    for lk in looks:
        per.setdefault(lk.observer, []).append(lk)
    every = [lk for lst in per.values() for lk in lst]
    return {"overall": _figures(every), "per_observer": {o: _figures(per[o]) for o in sorted(per)}}


def max_fix_age_s(fix_t_s: np.ndarray, t0_s: float, t1_s: float) -> float:
    """Largest age, over [t0_s, t1_s], of the latest fix heard (fix times sorted); inf if none by t0_s."""
    fix_t_s = np.asarray(fix_t_s, dtype=np.float64)
    i0 = int(np.searchsorted(fix_t_s, t0_s, side="right"))
    if i0 == 0:
        return math.inf
    inside = fix_t_s[i0:int(np.searchsorted(fix_t_s, t1_s, side="right"))]
    marks = np.concatenate([[fix_t_s[i0 - 1]], inside, [t1_s]])
    return float(np.diff(marks).max())


@dataclass(frozen=True)
class StaleCheck:
    """One false suspicion and whether the suspect's fixes at the observer were stale before it began."""

    observer: int
    suspect: int
    t_start: float
    t_end: float
    window_start: float
    """The window looked at: from the Look `looks_back` Looks before the suspicion's start, to that start."""
    max_fix_age_s: float | None
    """Largest age of the suspect's latest fix at the observer in the window (None: no fixes known)."""
    silent_looks: int
    """The observer's Looks in the window with a silent neighbour."""
    stale: bool | None
    """max_fix_age_s >= silence_s (None: no fixes known for this pair)."""


def stale_checks(mistakes: Iterable[Mistake], look_times: Mapping[int, Sequence[float]],
                 silent_at: Mapping[int, Sequence[int]], fixes: Mapping[tuple[int, int], np.ndarray],
                 silence_s: float, looks_back: int) -> list[StaleCheck]:
    """For each false suspicion: the suspect's fix ages at the observer
    over the `looks_back` Looks that led to it. `fixes[(observer, suspect)]`: sorted times the observer
    heard the suspect; `look_times`/`silent_at`: the observer's Look times and silent counts."""
    out = []
    for m in mistakes:
        p, q, t0, t1 = m.observer, m.suspect, m.t_start, m.t_end
        lt = np.asarray(look_times.get(p, ()), dtype=np.float64)
        i = int(np.searchsorted(lt, t0, side="right")) - 1
        ws = float(lt[max(0, i - looks_back)]) if i >= 0 else t0
        sil = silent_at.get(p, ())
        silent_looks = sum(1 for t, s in zip(lt, sil, strict=False) if ws <= t <= t0 and s > 0)
        f = fixes.get((p, q))
        age = None if f is None else max_fix_age_s(f, ws, t0)
        out.append(StaleCheck(p, q, t0, t1, ws, None if age is None or not math.isfinite(age) else age,
                              silent_looks, None if age is None else bool(age >= silence_s)))
    return out
