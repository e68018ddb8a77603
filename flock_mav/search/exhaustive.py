"""Bounded exhaustive search over k-bounded SSYNC schedules for the worst "unchanged Looks" figure.

Sans-IO: robots are the algorithm's pure `step` on a shared frame (frames differ by translations
only; the engine's replay checks the figure in its own frames). A state is the robots' positions,
memories, the k-bound ledger and the figure's running counters; a round activates a non-empty
subset of the robots that the k-bound allows, every Move complete (no early stop: a restriction of
the search, stated in its report). Depth-first to `depth` rounds; a state met again at the same
depth with no better figure so far is not expanded twice (state hashing).

The figure: for an observer i and another robot j, the number of i's Looks in a row at which j
stood where i had last seen it (Algorithm 1's counter for j, in i's eyes), maximised over i, j and
the run; and the false suspicions (nobody crashes, so every suspicion is false).
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from flock_mav import algorithms
from flock_mav.algorithms.base import Snapshot
from flock_mav.errors import ParameterError
from flock_mav.geometry import EPS_M
from flock_mav.schedule.events import LOOK, MOVE, ScheduleEvent
from flock_mav.schedule.rounds import MOVE_SPAN


@dataclass
class SearchResult:
    """The worst schedule found (rounds of robot subsets) and what the search covered."""

    worst_unchanged_looks: int
    worst_rounds: list[tuple[int, ...]]
    false_suspicions: int
    nodes: int
    pruned: int
    depth: int
    exhaustive: bool = True
    first_false_suspicion: list[tuple[int, ...]] | None = None
    notes: list[str] = field(default_factory=list)


def allowed_subsets(counts: np.ndarray, k: int) -> list[tuple[int, ...]]:
    """Non-empty subsets S whose Looks keep Definition 8: for every i and j in S (j != i), j's Looks
    since i's last Look stay <= k after this round's."""
    n = len(counts)
    out = []
    for size in range(1, n + 1):
        for s in itertools.combinations(range(n), size):
            ok = all(counts[i, j] + 1 <= k for i in range(n) for j in s if j != i)
            if ok:
                out.append(s)
    return out


def _digest(value: Any, h: Any) -> None:
    if value is None:
        h.update(b"N")
    elif dataclasses.is_dataclass(value) and not isinstance(value, type):
        for f in dataclasses.fields(value):
            _digest(getattr(value, f.name), h)
    elif isinstance(value, tuple):
        h.update(b"T%d" % len(value))
        for x in value:
            _digest(x, h)
    elif isinstance(value, np.ndarray):
        h.update(repr(value.shape).encode())
        h.update(np.ascontiguousarray(value).tobytes())
    else:
        h.update(repr(value).encode())


def state_key(pos: np.ndarray, memories: list[Any], counts: np.ndarray, runs: np.ndarray) -> bytes:
    """A hash of everything the future of a run depends on."""
    h = hashlib.blake2b(digest_size=16)
    h.update(pos.tobytes())
    for m in memories:
        _digest(m, h)
    h.update(counts.tobytes())
    h.update(runs.tobytes())
    return h.digest()


def search(algorithm: str, start: np.ndarray, k: int, depth: int, params: Any = None,
           max_nodes: int = 200_000) -> SearchResult:
    """Every k-bounded SSYNC schedule of `depth` rounds from `start` (bounded by max_nodes)."""
    if depth < 1 or k < 1:
        raise ParameterError("depth/k", "need depth >= 1 and k >= 1", (depth, k))
    alg = algorithms.get(algorithm)
    if params is None:
        fields = alg.Params.__dataclass_fields__
        kw = {key: v for key, v in (("k", k), ("model", "ssync")) if key in fields}
        params = alg.Params(**kw)
    start = np.asarray(start, dtype=np.float64)
    n = len(start)
    alg.check(params, n, 0)
    res = SearchResult(0, [], 0, 0, 0, depth)
    seen: dict[tuple[bytes, int], int] = {}

    def visit(pos, mems, last_seen, counts, runs, best, suspicions, rounds) -> None:
        if res.nodes >= max_nodes:
            res.exhaustive = False
            return
        res.nodes += 1
        if best > res.worst_unchanged_looks:
            res.worst_unchanged_looks, res.worst_rounds = best, list(rounds)
        if suspicions > res.false_suspicions:
            res.false_suspicions = suspicions
            if res.first_false_suspicion is None:
                res.first_false_suspicion = list(rounds)
        left = depth - len(rounds)
        if left == 0:
            return
        key = (state_key(pos, mems, counts, runs), left)
        if seen.get(key, -1) >= best:
            res.pruned += 1
            return
        seen[key] = best
        for s in allowed_subsets(counts, k):
            new_pos, new_mems = pos.copy(), list(mems)
            new_seen, new_runs = list(last_seen), runs.copy()
            sus = suspicions
            for i in s:
                out = alg.step(Snapshot(pos, pos[i].copy()), mems[i], params)
                new_mems[i] = out.memory
                new_pos[i] = out.destination
                if out.report is not None and out.report.suspected is not None:
                    sus += len(out.report.suspected)
                prev = last_seen[i]
                for j in range(n):
                    if j == i:
                        continue
                    same = prev is not None and bool(np.all(np.abs(pos[j] - prev[j]) <= EPS_M))
                    new_runs[i, j] = new_runs[i, j] + 1 if same else 0
                new_seen[i] = pos.copy()
            new_counts = counts.copy()
            for i in range(n):
                for j in s:
                    if j != i:
                        new_counts[i, j] += 1
            for i in s:
                new_counts[i, :] = 0
            visit(new_pos, new_mems, new_seen, new_counts, new_runs, max(best, int(new_runs.max())), sus,
                  (*rounds, s))

    visit(start.copy(), [alg.initial_memory(params) for _ in range(n)], [None] * n,
          np.zeros((n, n), dtype=np.int64), np.zeros((n, n), dtype=np.int64), 0, 0, ())
    return res


def schedule_of(rounds: list[tuple[int, ...]]) -> list[ScheduleEvent]:
    """The engine schedule of a list of rounds (round r at t = r, as the SSYNC scheduler times it)."""
    events: list[ScheduleEvent] = []
    for r, s in enumerate(rounds):
        t = float(r)
        events += [ScheduleEvent(t, LOOK, i) for i in s]
        events += [ScheduleEvent(t, MOVE, i, t + MOVE_SPAN, 1.0) for i in s]
    return events


def unchanged_looks(events: list[dict[str, Any]], n: int) -> int:
    """The figure from an engine trace: the longest run of an observer's Looks at which another
    robot stood where the observer had last seen it (global positions)."""
    last: dict[int, np.ndarray] = {}
    runs = np.zeros((n, n), dtype=np.int64)
    best = 0
    for e in events:
        if e.get("event") != "look":
            continue
        i, pos = e["robot"], np.asarray(e["positions"], dtype=np.float64)
        prev = last.get(i)
        for j in range(n):
            if j != i:
                same = prev is not None and bool(np.all(np.abs(pos[j] - prev[j]) <= EPS_M))
                runs[i, j] = runs[i, j] + 1 if same else 0
        best = max(best, int(runs.max()))
        last[i] = pos
    return best
