"""The k-bound of Definition 8, kept while scheduling and measured afterwards.

Reading used throughout (docs/thesis-notes.md, ch. 2): for every ordered pair of robots (i, j) and
consecutive Looks L_i^m < L_i^(m+1) of i, robot j Looks at most k times in (L_i^m, L_i^(m+1)];
the first interval is (start, L_i^1]. Crashed (retired) robots stop constraining the others.
"""

from __future__ import annotations

from bisect import bisect_right
from collections import OrderedDict, deque
from collections.abc import Iterable

from flock_mav.errors import ParameterError

NEG_INF = float("-inf")
POS_INF = float("inf")


class LookLedger:
    """Remembers recent Looks and answers "may robot j Look now without breaking the k-bound?"."""

    def __init__(self, n: int, k: int) -> None:
        if n < 1:
            raise ParameterError("n", "must be >= 1", n)
        if k < 1:
            raise ParameterError("k", "must be >= 1", k)
        self.k = k
        self._recent: list[deque[float]] = [deque(maxlen=k) for _ in range(n)]
        self.thr: list[float] = [NEG_INF] * n
        """Each robot's `threshold`, kept as a list (the ASYNC schedule reads it per Look)."""
        # live robots, oldest last-Look first; a robot that never looked counts as looking at -inf
        self._order: OrderedDict[int, float] = OrderedDict((i, NEG_INF) for i in range(n))

    def oldest_other(self, j: int) -> float:
        """Last-Look time of the live robot other than j that looked longest ago (inf if none)."""
        for i, t in self._order.items():
            if i != j:
                return t
        return POS_INF

    def oldest(self) -> float:
        """Last-Look time of the live robot that looked longest ago (-inf if one never looked)."""
        for t in self._order.values():
            return t
        return POS_INF

    def threshold(self, j: int) -> float:
        """j may Look once the oldest other robot's last Look is at or after this time."""
        return self.thr[j]

    def may_look(self, j: int) -> bool:
        """True when one more Look of j keeps every live robot's current interval at <= k Looks of j."""
        thr = self.thr[j]  # -inf while j has fewer than k Looks
        return thr == NEG_INF or thr <= self.oldest_other(j)

    def record(self, robots: Iterable[int], t: float) -> None:
        """Record that `robots` Looked at instant t (all of them together)."""
        for j in robots:
            self.record_one(j, t)

    def record_one(self, j: int, t: float) -> None:
        """Record that robot j Looked at instant t."""
        recent = self._recent[j]
        recent.append(t)
        if len(recent) == self.k:
            self.thr[j] = recent[0]
        order = self._order
        if j in order:
            order[j] = t
            order.move_to_end(j)

    def retire(self, j: int) -> None:
        """Robot j crashed: it no longer bounds the others."""
        self._order.pop(j, None)

    @property
    def live(self) -> list[int]:
        """Robots not retired, oldest last-Look first."""
        return list(self._order)


class RealizedK:
    """The realized k of a stream of Looks, kept up to date Look by Look (the simulator polls it).

    Looks at the same instant are one group; groups are numbered 1, 2, ... and `hist[j]` lists the
    groups of j's Looks. Robot j Looks at least c times in i's interval just closed, (L_i^prev, now],
    exactly when j's c-th latest group is after L_i^prev. So for c = realized k + 1 the engine keeps
    the largest such group over all robots, and the runner-up from another robot (values only grow):
    a Look that cannot raise the realized k costs O(1); one that does recounts, at most k times a run.
    """

    def __init__(self, n: int, first_intervals: bool = True) -> None:
        self._first = first_intervals
        """False: leave out each robot's first interval (start, L_i^1], where robots that start at
        different times (free-running agents) count their start spread, not their rates."""
        self._hist: list[list[int]] = [[] for _ in range(n)]
        self._groups = 0
        self._worst = 0
        self._top = (0, -1, 0)  # (largest c-th latest group, its robot, largest of the other robots)
        self._group: list[int] = []
        self._t: float | None = None

    def look(self, t: float, robot: int) -> None:
        """Robot `robot` Looked at instant t (nondecreasing)."""
        if t != self._t and self._t is not None:
            self._close(self._group)
            self._group = [int(robot)]
        else:
            self._group.append(int(robot))
        self._t = t

    def _level(self, j: int) -> int:
        """j's (worst + 1)-th latest group, 0 if it has fewer Looks."""
        h = self._hist[j]
        c = self._worst + 1
        return h[-c] if len(h) >= c else 0

    def _offer(self, v: int, j: int) -> None:
        b1, r1, b2 = self._top
        if j == r1:
            self._top = (v, r1, b2)
        elif v > b1:
            self._top = (v, j, b1)
        elif v > b2:
            self._top = (b1, r1, v)

    def _recount(self, i: int, prev: int, pending: list[int]) -> int:
        """Most Looks of one other robot in (group prev, now], counting the `pending` group's Looks."""
        best = 0
        for j, h in enumerate(self._hist):
            if j != i:
                best = max(best, len(h) - bisect_right(h, prev) + (j in pending))
        return best

    def _close(self, group: list[int]) -> None:
        self._groups += 1
        g = self._groups
        if len(group) == 1:  # the usual case in ASYNC: `_level` and `_offer` inlined
            j = group[0]
            h = self._hist[j]
            h.append(g)
            c = self._worst + 1
            v = h[-c] if len(h) >= c else 0
            b1, r1, b2 = self._top
            if j == r1:
                self._top = (v, r1, b2)
            elif v > b1:
                self._top = (v, j, b1)
            elif v > b2:
                self._top = (b1, r1, v)
            members = group
        else:
            members = list(dict.fromkeys(group))
            for j in members:
                self._hist[j].append(g)
                self._offer(self._level(j), j)
        for i in members:
            h = self._hist[i]
            if not self._first and len(h) == 1:
                continue
            prev = h[-2] if len(h) >= 2 else 0
            b1, r1, b2 = self._top
            if (b1 if r1 != i else b2) > prev:
                self._worst = max(self._worst, self._recount(i, prev, []))
                self._top = (0, -1, 0)
                for j in range(len(self._hist)):
                    self._offer(self._level(j), j)

    def value(self) -> int:
        """The realized k so far (the open group counted as closed)."""
        if not self._group:
            return self._worst
        worst = self._worst
        members = list(dict.fromkeys(self._group))
        b1, r1, b2 = self._top
        c = worst + 1
        # each member's c-th latest group counting its open Look; the largest two, by robot
        o1, q1, o2 = 0, -1, 0
        for j in members:
            hj = self._hist[j]
            v = self._groups + 1 if c == 1 else (hj[-(c - 1)] if len(hj) >= c - 1 else 0)
            if v > o1:
                o1, q1, o2 = v, j, o1
            elif v > o2:
                o2 = v
        for i in members:
            h = self._hist[i]
            if not self._first and not h:
                continue
            prev = h[-1] if h else 0
            # the largest c-th latest group of another robot, the open group's Looks included
            m = max(b1 if r1 != i else b2, o1 if q1 != i else o2)
            if m > prev:
                worst = max(worst, self._recount(i, prev, members))
        return worst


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
