"""Bounded exhaustive search: every schedule of up to `depth` choices, worst figure, state hashing.

Depth-first over `model.choices`; the figure is read at every node (a prefix of a schedule is a
schedule), so the worst is over all schedules of at most `depth` choices. A state met again with
as many choices left and a worst-so-far no better is not expanded again (its futures were seen).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from flock_mav.errors import ParameterError
from flock_mav.search.figures import Tracker
from flock_mav.search.model import Spec, State, apply, choices, finished, initial_state


@dataclass
class SearchResult:
    """The worst schedule found and what the search covered."""

    figure: str
    worst: float | int
    worst_state: State | None
    false_suspicions: int
    first_false_suspicion: State | None
    nodes: int
    pruned: int
    depth: int
    exhaustive: bool = True
    method: str = "exhaustive"
    undetected: int = 0
    """latency: most Computes of an observer since a crash that did not suspect the crashed robot."""
    notes: list[str] = field(default_factory=list)

    def describe(self) -> dict[str, Any]:
        """Plain figures for printing and JSON."""
        w = self.worst_state
        f = self.first_false_suspicion
        return {"figure": self.figure, "worst": self.worst, "method": self.method, "exhaustive": self.exhaustive,
                "nodes": self.nodes, "pruned": self.pruned, "depth": self.depth,
                "false_suspicions": self.false_suspicions, "undetected": self.undetected,
                "first_false_suspicion": None if f is None else f.tracker.first_false,
                "worst_choices": [] if w is None else [list(c) if len(c) > 1 else [c[0]] for c in w.choices],
                "notes": self.notes}


class Best:
    """The worst node so far, and the first one with a false suspicion."""

    def __init__(self, spec: Spec, figure: str) -> None:
        self.spec, self.figure = spec, figure
        self.state: State | None = None
        self.value = float("-inf")
        self.shown: float | int = 0
        self.false_state: State | None = None
        self.false_suspicions = 0
        self.undetected = 0

    def offer(self, s: State) -> None:
        """Keep s if it is worse than the worst so far (ties: the shorter schedule, met first)."""
        done = finished(self.spec, s) if self.figure == "closest" else s
        if self.state is None or done.tracker.value > self.value:
            self.state, self.value, self.shown = s, done.tracker.value, done.tracker.shown()
        self.undetected = max(self.undetected, s.tracker.undetected)
        if s.tracker.false_suspicions > self.false_suspicions:
            self.false_suspicions = s.tracker.false_suspicions
            if self.false_state is None:
                self.false_state = s

    def result(self, nodes: int, pruned: int, depth: int, exhaustive: bool, method: str) -> SearchResult:
        """The search's result."""
        w = self.state
        return SearchResult(self.figure, self.shown, w, self.false_suspicions, self.false_state,
                            nodes, pruned, depth, exhaustive, method, undetected=self.undetected)


PROGRESS_EVERY = 256
"""States between two calls of a search's progress callback."""


def search(spec: Spec, figure: str, depth: int, max_nodes: int = 200_000,
           progress: Callable[[int], None] | None = None) -> SearchResult:
    """Every schedule of up to `depth` choices from the spec's start (stops after max_nodes states);
    `progress(states)` is called every PROGRESS_EVERY states (a long search's sign of life)."""
    if depth < 1 or max_nodes < 1:
        raise ParameterError("depth/max_nodes", "need depth >= 1 and max_nodes >= 1", (depth, max_nodes))
    best = Best(spec, figure)
    seen: dict[tuple[bytes, int], float] = {}
    nodes = pruned = 0
    complete = True
    root = initial_state(spec, tracker_for(spec, figure))
    stack: list[State] = [root]
    while stack:
        s = stack.pop()
        if nodes >= max_nodes:
            complete = False
            break
        nodes += 1
        if progress is not None and nodes % PROGRESS_EVERY == 0:
            progress(nodes)
        best.offer(s)
        left = depth - len(s.choices)
        if left == 0:
            continue
        key = (s.key(), left)
        if seen.get(key, float("-inf")) >= s.tracker.value:
            pruned += 1
            continue
        seen[key] = s.tracker.value
        stack.extend(apply(spec, s, c) for c in reversed(choices(spec, s)))
    return best.result(nodes, pruned, depth, complete, "exhaustive")


def tracker_for(spec: Spec, figure: str) -> Tracker:
    """A fresh tracker of `figure` for the spec's robots and formation."""
    return Tracker(figure, spec.n, float(getattr(spec.params, "d_m", 1.0)), float(getattr(spec.params, "eps_r_m", 0.2)))
