"""The destination search's direction-by-direction first try (zones._nearest_feasible, taken when
`fast`) picks the very destination, to the bit, that the full numpy search (fast=False) picks.

The straight-move shortcut is switched off here: it is the best move only when max_len does not
exceed the distance to the goal (as every caller passes it), and these searches draw max_len freely.
"""

from __future__ import annotations

import numpy as np
import pytest

from flock_mav.algorithms.ft import zones


def _history(rng: np.random.Generator, own: np.ndarray, step: float, k: int, kind: int) -> np.ndarray:
    """A path ending at `own`: a random walk, a straight run along x (parallel and collinear with the
    horizontal directions), or a there-and-back (the robot's last move reversed)."""
    h = int(rng.integers(0, k + 2))
    if kind == 0:
        walk = own - np.cumsum(rng.normal(0, step, size=(h, 2)), axis=0)[::-1]
    elif kind == 1:
        walk = own - np.outer(np.arange(h, 0, -1), [step, 0.0])
    else:
        walk = own + np.array([[step, step * 0.3], [0.0, 0.0]] * ((h + 1) // 2))[:h] if h else own[None][:0]
    corners = np.concatenate([walk, own[None]]) if len(walk) else own[None]
    return np.stack([corners[:-1], corners[1:]], axis=1) if len(corners) > 1 else zones.EMPTY_HISTORY


def test_first_try_picks_what_the_full_search_picks(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(zones, "_straight_ok", lambda *args: False)
    rng = np.random.default_rng(17)
    first_try = 0
    for j in range(2500):
        k = int(rng.integers(1, 4))
        own = rng.uniform(-50, 50, size=2)
        prev = None if j % 5 == 0 else own + rng.normal(0, 0.3, size=2) * [1, 0.0 if j % 3 == 0 else 1]
        nxt = None if j % 7 == 0 else own + rng.normal(0, 0.3, size=2) * [1, 0.0 if j % 4 == 0 else 1]
        zone = zones.movement_zone(own, prev, nxt, 0.2, k, rule="thesis" if j % 6 == 0 else "directional")
        history = _history(rng, own, zone.reach_m * rng.uniform(0.2, 1.5), k, j % 3)
        crashed = own + rng.normal(0, 0.03, size=(int(rng.integers(0, 4)), 2))
        goal = own.copy() if j % 11 == 0 else own + rng.normal(0, 0.3 if j % 2 else 1e-4, size=2)
        kwargs = {"max_len": float(rng.uniform(0, 0.1)), "floor": float(rng.uniform(0, 0.01)), "crashed": crashed,
                  "clearance": float(rng.uniform(0.001, 0.05)), "history": history,
                  "rest_direction": float(rng.uniform(-3, 3))}
        fast = zones.choose_destination(own, zone, goal, **kwargs)
        full = zones.choose_destination(own, zone, goal, fast=False, **kwargs)
        assert fast.fallback == full.fallback, j
        assert fast.destination.dtype == full.destination.dtype and fast.destination.shape == (2,)
        assert fast.destination.tobytes() == full.destination.tobytes(), j
        first_try += fast.fallback == 0
    assert first_try > 1000  # the first try decided most searches


@pytest.mark.parametrize("where", ["neighbour", "crashed", "goal"])
def test_a_nan_anywhere_gives_the_full_searchs_choice(where: str) -> None:
    """A NaN in the zone (a neighbour at NaN gives a NaN bound), a crashed point or the goal: NaN comparisons are
    False, so the first try would wave through what numpy's minimum refuses; it leaves such a search to numpy."""
    own = np.array([0.0, 0.0])
    nan = np.array([np.nan, np.nan])
    neighbour = nan if where == "neighbour" else np.array([0.3, 0.0])
    goal = np.array([np.nan, 0.05]) if where == "goal" else np.array([0.0, 0.05])
    crashed = np.array([[np.nan, 0.004]]) if where == "crashed" else np.array([[0.0, 0.004]])
    zone = zones.movement_zone(own, neighbour, None, 0.2, 1)
    kw = {"max_len": 0.05, "floor": 0.0, "crashed": crashed, "clearance": 0.002, "history": np.zeros((0, 2, 2))}
    fast = zones.choose_destination(own, zone, goal, **kw)
    full = zones.choose_destination(own, zone, goal, fast=False, **kw)
    assert np.array_equal(fast.destination, full.destination, equal_nan=True) and fast.fallback == full.fallback
