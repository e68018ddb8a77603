"""Guided search beyond the exhaustive reach: beam search with the figure as heuristic, random restarts.

Each restart runs a beam of `width` states level by level to `depth` choices: every state of the
beam is expanded, children met before (state hash plus worst-so-far) are dropped, and the `width`
best by (worst so far, the figure's current pressure, a seeded random draw) are kept. Restart 0
ranks by the figure alone (ties by the draw); later restarts keep only part of the beam that way and
fill the rest at random from the children, to leave the first restart's basin. The budget is in
states (`max_nodes`, all restarts together); the same seed gives the same search.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from flock_mav.errors import ParameterError
from flock_mav.search.exhaustive import PROGRESS_EVERY, Best, SearchResult, tracker_for
from flock_mav.search.model import Spec, State, apply, choices, initial_state

EXPLORE_SHARE = 0.5
"""Restarts after the first fill this share of the beam with random children."""


def beam_search(spec: Spec, figure: str, depth: int, width: int = 64, restarts: int = 4, seed: int = 0,
                max_nodes: int = 200_000, progress: Callable[[int], None] | None = None) -> SearchResult:
    """The worst schedule of up to `depth` choices that the beam finds (not a proof: a lower bound);
    `progress(states)` is called every PROGRESS_EVERY states."""
    if depth < 1 or width < 1 or restarts < 1 or max_nodes < 1:
        raise ParameterError("depth/width/restarts/max_nodes", "each must be >= 1", (depth, width, restarts, max_nodes))
    rng = np.random.default_rng(seed)
    best = Best(spec, figure)
    nodes = pruned = 0
    root = initial_state(spec, tracker_for(spec, figure))
    best.offer(root)
    budget_hit = False
    for restart in range(restarts):
        beam: list[State] = [root]
        seen: set[tuple[bytes, float]] = set()
        for _level in range(depth):
            children: list[State] = []
            for s in beam:
                for c in choices(spec, s):
                    if nodes >= max_nodes:
                        budget_hit = True
                        break
                    child = apply(spec, s, c)
                    nodes += 1
                    if progress is not None and nodes % PROGRESS_EVERY == 0:
                        progress(nodes)
                    best.offer(child)
                    key = (child.key(), child.tracker.value)
                    if key in seen:
                        pruned += 1
                        continue
                    seen.add(key)
                    children.append(child)
            if not children or budget_hit:
                break
            beam = _select(children, width, restart, rng)
        if budget_hit:
            break
    res = best.result(nodes, pruned, depth, False, f"beam (width {width}, {restarts} restarts, seed {seed})")
    if budget_hit:
        res.notes.append(f"stopped at the state budget {max_nodes}")
    return res


def _select(children: list[State], width: int, restart: int, rng: np.random.Generator) -> list[State]:
    draw = rng.random(len(children))
    ranked = sorted(range(len(children)), key=lambda i: (-children[i].tracker.value,
                                                         -children[i].tracker.potential(), draw[i]))
    if restart == 0 or len(children) <= width:
        return [children[i] for i in ranked[:width]]
    greedy = max(1, int(width * (1.0 - EXPLORE_SHARE)))
    keep = ranked[:greedy]
    rest = ranked[greedy:]
    extra = rng.choice(len(rest), size=min(width - greedy, len(rest)), replace=False)
    return [children[i] for i in keep] + [children[rest[int(j)]] for j in sorted(extra)]
