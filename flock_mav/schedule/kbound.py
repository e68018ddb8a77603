"""The k-bound of Definition 8, kept while scheduling and measured afterwards.

Reading used throughout (docs/thesis-notes.md, ch. 2): for every ordered pair of robots (i, j) and
consecutive Looks L_i^m < L_i^(m+1) of i, robot j Looks at most k times in (L_i^m, L_i^(m+1)];
the first interval is (start, L_i^1]. Crashed (retired) robots stop constraining the others.
"""

from __future__ import annotations

from collections import OrderedDict, deque
from collections.abc import Iterable

import numpy as np

from flock_mav.errors import ParameterError


class LookLedger:
    """Remembers recent Looks and answers "may robot j Look now without breaking the k-bound?"."""

    def __init__(self, n: int, k: int) -> None:
        if n < 1:
            raise ParameterError("n", "must be >= 1", n)
        if k < 1:
            raise ParameterError("k", "must be >= 1", k)
        self.k = k
        self._recent: list[deque[float]] = [deque(maxlen=k) for _ in range(n)]
        # live robots, oldest last-Look first; a robot that never looked counts as looking at -inf
        self._order: OrderedDict[int, float] = OrderedDict((i, float("-inf")) for i in range(n))

    def _oldest_other(self, j: int) -> float:
        it = iter(self._order.items())
        for i, t in it:
            if i != j:
                return t
        return float("inf")

    def oldest(self) -> float:
        """Last-Look time of the live robot that looked longest ago (-inf if one never looked)."""
        for t in self._order.values():
            return t
        return float("inf")

    def threshold(self, j: int) -> float:
        """j may Look once the oldest other robot's last Look is at or after this time."""
        recent = self._recent[j]
        return recent[0] if len(recent) == self.k else float("-inf")

    def may_look(self, j: int) -> bool:
        """True when one more Look of j keeps every live robot's current interval at <= k Looks of j."""
        recent = self._recent[j]
        return len(recent) < self.k or recent[0] <= self._oldest_other(j)

    def record(self, robots: Iterable[int], t: float) -> None:
        """Record that `robots` Looked at instant t (all of them together)."""
        for j in robots:
            self._recent[j].append(t)
            if j in self._order:
                self._order[j] = t
                self._order.move_to_end(j)

    def retire(self, j: int) -> None:
        """Robot j crashed: it no longer bounds the others."""
        self._order.pop(j, None)

    @property
    def live(self) -> list[int]:
        """Robots not retired, oldest last-Look first."""
        return list(self._order)


class RealizedK:
    """The realized k of a stream of Looks, kept up to date Look by Look (the simulator polls it).

    Looks at the same instant are one group. `total[j]` counts j's Looks so far and `mark[i]` is
    `total` as it was when i last Looked, so when i Looks again `total - mark[i]` are the Looks of
    every other robot in i's interval just closed: one vector difference per Look.
    """

    def __init__(self, n: int, first_intervals: bool = True) -> None:
        self._first = first_intervals
        """False: leave out each robot's first interval (start, L_i^1], where robots that start at
        different times (free-running agents) count their start spread, not their rates."""
        self._total = np.zeros(n, dtype=np.int64)
        self._mark = np.zeros((n, n), dtype=np.int64)  # mark[i]: total at i's last Look
        self._worst = 0
        self._group: list[int] = []
        self._t: float | None = None

    def look(self, t: float, robot: int) -> None:
        """Robot `robot` Looked at instant t (nondecreasing)."""
        if self._t is not None and t != self._t:
            self._worst = max(self._worst, self._close(self._group, commit=True))
            self._group = []
        self._group.append(int(robot))
        self._t = t

    def _close(self, group: list[int], commit: bool) -> int:
        total, mark = self._total, self._mark
        if len(group) == 1:
            i = group[0]
            total[i] += 1
            seen = total - mark[i]
            seen[i] = 0  # a robot's own Looks do not bound itself
            worst = int(seen.max()) if self._first or total[i] > 1 else 0
            if commit:
                mark[i] = total
            else:
                total[i] -= 1
            return worst
        idx = np.unique(np.asarray(group, dtype=np.int64))
        total[idx] += 1
        seen = total[None, :] - mark[idx]
        seen[np.arange(len(idx)), idx] = 0
        if not self._first:
            seen[total[idx] == 1] = 0
        worst = int(seen.max())
        if commit:
            mark[idx] = total
        else:
            total[idx] -= 1
        return worst

    def value(self) -> int:
        """The realized k so far (the open group counted as closed)."""
        if not self._group:
            return self._worst
        return max(self._worst, self._close(self._group, commit=False))


def realized_k(looks: Iterable[tuple[float, int]], n: int, first_intervals: bool = True) -> int:
    """Largest number of Looks of any robot j in an interval (L_i^m, L_i^(m+1)] of another robot i.

    `looks` are (t, robot) pairs in nondecreasing t. Only closed intervals count (plus the first,
    (start, L_i^1], unless first_intervals is False); the open trailing interval after a robot's
    last Look does not.
    """
    tracker = RealizedK(n, first_intervals)
    for t, r in looks:
        tracker.look(t, r)
    return tracker.value()
