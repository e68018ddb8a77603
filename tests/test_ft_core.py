"""F_T building blocks on hand-made data: Algorithm 1, Algorithms 2-3, Definitions 14-15, the zones."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from flock_mav.algorithms.ft import zones
from flock_mav.algorithms.ft.failure_detector import EMPTY_RECORD, StillnessRecord, match_points, observe
from flock_mav.algorithms.ft.formation import (
    formation_targets,
    is_approx_formation,
    min_vertex_y_gap,
    rank_offsets,
)
from flock_mav.algorithms.ft.ranking import ambiguous_ties, lateral_move_right, rank_order
from flock_mav.geometry import EPS_M
from flock_mav.metrics.ft_claims import _segment_distances

coord = st.floats(-50, 50, allow_nan=False, allow_infinity=False)


# -- Algorithm 1 -------------------------------------------------------------------------------


def _observe_n(frames, threshold):
    rec, mask = EMPTY_RECORD, None
    for pts in frames:
        rec, mask = observe(rec, np.asarray(pts, float), threshold)
    return rec, mask


def test_a_still_point_is_suspected_after_threshold_plus_one_looks():
    moving = [[float(i), 5.0] for i in range(6)]
    for threshold in (1, 2, 4):
        for looks in range(1, 7):
            frames = [[[0.0, 0.0], moving[i]] for i in range(looks)]
            _, mask = _observe_n(frames, threshold)
            assert mask[0] == (looks >= threshold + 1)  # c = looks - 1 >= threshold
            assert not mask[1]


def test_a_move_resets_the_counter_and_order_of_points_does_not_matter():
    frames = [[[0, 0], [3, 3]], [[3, 3], [0, 0]], [[0, 0.5], [3, 3]], [[3, 3], [0, 0.5]]]
    rec, mask = _observe_n(frames, 2)
    assert list(mask) == [True, False]  # (3,3) seen 4 times; (0, .5) twice
    assert sorted(rec.still_looks.tolist()) == [1, 3]


def test_same_point_means_within_eps():
    _, mask = _observe_n([[[1.0, 1.0]], [[1.0 + EPS_M / 2, 1.0]]], 1)
    assert mask[0]
    _, mask = _observe_n([[[1.0, 1.0]], [[1.0 + 20 * EPS_M, 1.0]]], 1)
    assert not mask[0]


def test_columns_of_equal_x_are_matched_point_by_point():
    col = np.array([[0.0, y] for y in range(6)] + [[1.0, 0.0]])
    moved = col.copy()
    moved[2, 1] += 0.5
    moved[4, 1] -= 0.25
    rec, _ = observe(EMPTY_RECORD, col, 1)
    _, mask = observe(rec, moved, 1)
    assert mask.tolist() == [True, True, False, True, False, True, True]


@given(st.lists(st.tuples(st.integers(0, 4), st.integers(0, 4)), min_size=1, max_size=12),
       st.lists(st.tuples(st.integers(0, 4), st.integers(0, 4)), min_size=1, max_size=12))
def test_matching_agrees_with_brute_force(prev, cur):
    prev = np.unique(np.array(prev, float), axis=0)
    prev = prev[np.argsort(prev[:, 0], kind="stable")]
    cur = np.array(cur, float)
    got = match_points(prev, cur)
    for i, p in enumerate(cur):
        hit = np.flatnonzero(np.abs(prev - p).max(axis=1) <= EPS_M)
        assert (got[i] in hit) if len(hit) else got[i] == -1


def test_corrupted_record_is_tolerated():
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    for rec in (
        StillnessRecord(pts[::-1], np.array([5, 0, 1])),  # unsorted
        StillnessRecord(pts[:2], np.array([1, 2, 3])),  # lengths differ
        StillnessRecord(pts, np.array([-4, 0, 0])),  # negative counter
        StillnessRecord(np.zeros((3, 3)), np.zeros(3, dtype=int)),  # wrong shape
    ):
        _, mask = observe(rec, pts, 2)
        assert mask.shape == (3,)


# -- Algorithms 2 and 3 ------------------------------------------------------------------------


def test_rank_is_decreasing_y_then_left_to_right():
    # Figure 4.2: a above b above c, then e and d on one line with e on the left -> a, b, c, e, d
    a, b, c, d, e = (1.0, 5.0), (3.0, 4.0), (0.0, 3.0), (4.0, 1.0), (2.0, 1.0)
    pts = np.array([a, b, c, d, e])
    assert rank_order(pts).tolist() == [0, 1, 2, 4, 3]


_NEAR_EPS = (0.0, 0.5, 0.99, 1.01, 2.0)  # y offsets in units of EPS_M: on both sides of the tie boundary


@given(st.lists(st.tuples(st.integers(-5, 5), st.integers(-3, 3), st.sampled_from(_NEAR_EPS)), min_size=1,
                max_size=15, unique_by=lambda p: p[:2]),
       st.tuples(coord, coord), st.tuples(coord, coord))
def test_every_frame_computes_the_same_ranking(pts, off_a, off_b):
    """Frames differ by translation only; robots sharing a y line (ties) are the hard part, and
    the hardest are y differences just either side of EPS_M (frames up to 100 m apart)."""
    raw = np.array(pts, float)
    pts = np.c_[raw[:, 0] * 0.37, raw[:, 1] * 0.37 + raw[:, 2] * EPS_M]
    off_a, off_b = np.array(off_a) * 2, np.array(off_b) * 2
    assert not ambiguous_ties(pts, 300.0)  # the starts the engine accepts
    ra = rank_order(pts - off_a)
    rb = rank_order(pts - off_b)
    assert ra.tolist() == rb.tolist() == rank_order(pts).tolist()
    ranked = pts[ra]
    for p, q in zip(ranked[:-1], ranked[1:], strict=True):
        assert p[1] > q[1] + EPS_M or p[0] < q[0]  # a line lower down, or the same line further right


def test_a_y_difference_of_exactly_eps_is_the_frames_tie_and_is_flagged():
    """dy = EPS_M: one frame's rounding puts the pair on one line, another's on two."""
    pts = np.array([[0.0, 0.0], [0.7, EPS_M]])
    orders = {tuple(rank_order(pts - np.array([0.0, o])).tolist()) for o in np.linspace(-100, 100, 41)}
    assert len(orders) == 2  # both orders happen
    assert ambiguous_ties(pts, 200.0) == [(0, 1)]
    assert not ambiguous_ties(pts + np.array([[0.0, 0.0], [0.0, 0.01 * EPS_M]]), 200.0)


def test_lateral_move_right():
    own = np.array([0.0, 0.0])
    k, eps = 2, 0.2
    assert lateral_move_right(own, np.zeros((0, 2)), eps, k).tolist() == [eps / 12, 0.0]
    others = np.array([[0.6, 0.0], [0.06, 0.0 + 1e-3], [-0.01, 0.0], [0.3, 0.0]])
    # nearest robot on Right(r_i) is at 0.3 (the one at 0.06 is not on the ray, the one at -0.01 is left)
    assert lateral_move_right(own, others, eps, k).tolist() == [min(eps, 0.3) / 12, 0.0]
    close = np.array([[0.1, 0.0]])
    assert lateral_move_right(own, close, eps, k).tolist() == [0.1 / 12, 0.0]


# -- Definitions 14 and 15 ---------------------------------------------------------------------


@pytest.mark.parametrize("m", [3, 4, 5, 6, 7, 8, 12, 30])
def test_formation_is_a_regular_polygon_in_rank_order_with_distinct_y(m):
    d = 1.7
    off = rank_offsets(m, d)
    assert off.shape == (m, 2) and off[0].tolist() == [0.0, 0.0]
    # regular polygon with edge d: around the centroid, consecutive vertices are d apart
    c = off.mean(axis=0)
    ring = off[np.argsort(np.arctan2(off[:, 1] - c[1], off[:, 0] - c[0]))]
    edges = np.hypot(*(ring - np.roll(ring, 1, axis=0)).T)
    assert edges == pytest.approx(np.full(m, d))
    # targets are numbered like ranks: P_1 on top, no two at the same y
    assert rank_order(off).tolist() == list(range(m))
    gaps = -np.diff(off[:, 1])
    assert gaps.min() == pytest.approx(min_vertex_y_gap(m, d))
    assert gaps.min() > 0.1 * d / m


def test_approximate_formation():
    t = formation_targets(np.array([3.0, 4.0]), 5, 1.0)
    assert t[0].tolist() == [3.0, 4.0]
    assert is_approx_formation(t, t, 0.1)
    shaken = t + np.array([0.0, 0.099])
    assert is_approx_formation(shaken, t, 0.1)
    shaken[3] += np.array([0.05, 0.0])
    assert not is_approx_formation(shaken, t, 0.1)


# -- Zones (Algorithms 5 and 6) -----------------------------------------------------------------


K, EPS = 2, 0.2
DEN = (K + 1) * (K + 2)


@pytest.mark.parametrize(
    ("prev", "nxt", "kind", "reach"),
    [
        (None, (1.0, 0.0), zones.HALF_ABOVE, 1.0),  # leader, next on its line (Fig. 4.3a)
        (None, (1.0, -0.1), zones.CIRCLE, 0.1),  # leader, next below (Fig. 4.3b): dist to proj
        (None, (1.0, -3.0), zones.CIRCLE, EPS),
        ((-1.0, 0.0), (0.05, 0.0), zones.SEGMENT, 0.05),  # all three on one line (Fig. 4.4a)
        ((-1.0, 0.5), (1.0, -0.3), zones.CIRCLE, 0.3),  # Fig. 4.4b
        ((-1.0, 0.5), (0.1, 0.0), zones.HALF_ABOVE, 0.1),
        ((-0.15, 0.0), (1.0, -0.3), zones.HALF_BELOW, 0.15),  # Fig. 4.4c
        ((-1.0, 0.0), None, zones.HALF_BELOW, 1.0),  # last robot on its previous one's line
        ((-1.0, 0.04), None, zones.CIRCLE, 0.04),
    ],
)
def test_zone_cases_and_radii(prev, nxt, kind, reach):
    own = np.array([0.0, 0.0])
    z = zones.movement_zone(own, None if prev is None else np.array(prev), None if nxt is None else np.array(nxt),
                            EPS, K, rule="thesis")
    assert z.kind == kind
    assert z.radius_m == pytest.approx(min(reach, EPS) / DEN)


def test_a_sub_observable_y_gap_counts_as_the_same_line():
    own = np.array([0.0, 0.0])
    z = zones.movement_zone(own, None, np.array([1.0, -1e-6]), EPS, K)
    assert z.kind == zones.HALF_ABOVE and z.radius_m == pytest.approx(EPS / DEN)


neighbour = st.one_of(st.none(), st.tuples(st.floats(-2, 2), st.floats(-1, 1)))


@given(prev=neighbour, nxt=neighbour, r=st.floats(0, 1), a=st.floats(0, 2 * math.pi))
def test_directional_zone_contains_the_thesis_zone(prev, nxt, r, a):
    own = np.array([0.3, 0.2])
    p = None if prev is None else own + np.array(prev) + np.array([0, 1.5])
    q = None if nxt is None else own + np.array(nxt) - np.array([0, 1.5])
    thesis = zones.movement_zone(own, p, q, EPS, K, rule="thesis")
    ours = zones.movement_zone(own, p, q, EPS, K)
    point = own + r * thesis.radius_m * np.array([math.cos(a), math.sin(a)])
    if zones.zone_contains(thesis, own, point):
        assert zones.zone_contains(ours, own, point, tol=1e-12)


def _planner_case(draw_goal, crashed, history, zone):
    own = np.array([0.0, 0.0])
    return zones.choose_destination(own, zone, np.array(draw_goal), max_len=float(np.hypot(*draw_goal)),
                                    floor=zone.radius_m / 8, crashed=np.array(crashed).reshape(-1, 2),
                                    clearance=0.01, history=np.array(history).reshape(-1, 2, 2))


pts_small = st.tuples(st.floats(-0.05, 0.05), st.floats(-0.05, 0.05))


@given(goal=st.tuples(st.floats(-1, 1), st.floats(-1, 1)),
       crashed=st.lists(pts_small, max_size=3),
       hist=st.lists(pts_small, min_size=1, max_size=4),
       prev=neighbour, nxt=neighbour)
def test_planner_moves_inside_the_zone_clear_of_wrecks_and_of_its_own_path(goal, crashed, hist, prev, nxt):
    own = np.array([0.0, 0.0])
    p = None if prev is None else np.array(prev) + np.array([0, 0.5])
    q = None if nxt is None else np.array(nxt) - np.array([0, 0.5])
    zone = zones.movement_zone(own, p, q, EPS, K)
    crashed = [c for c in crashed if np.hypot(*c) > 0.011]  # wrecks the robot is not already next to
    chain = [*hist, (0.0, 0.0)]  # the robot's last moves ended where it stands
    history = [[chain[i], chain[i + 1]] for i in range(len(chain) - 1)]
    fast = _planner_case(goal, crashed, history, zone)
    full = zones.choose_destination(own, zone, np.array(goal), max_len=float(np.hypot(*goal)),
                                    floor=zone.radius_m / 8, crashed=np.array(crashed).reshape(-1, 2),
                                    clearance=0.01, history=np.array(history).reshape(-1, 2, 2), fast=False)
    # the straight move, when feasible at full length, is the zone's unique point nearest the goal:
    # the full search can only tie with it, to rounding (a direction a few 1e-8 rad away)
    g = np.array(goal)
    assert np.hypot(*(fast.destination - g)) == pytest.approx(np.hypot(*(full.destination - g)), abs=1e-12)
    assert fast.destination == pytest.approx(full.destination, abs=1e-7)
    dest = fast.destination
    step = float(np.hypot(*dest))
    assert step >= zones.MIN_MOVE_M * (1 - 1e-9)
    if fast.fallback < 3:
        assert zones.zone_contains(zone, own, dest, tol=1e-12)
        trimmed = dest * min(1e-7, step / 2) / step
        hist_arr = np.array(history, float).reshape(-1, 2, 2)
        assert (_segment_distances(trimmed, dest, hist_arr) > EPS_M).all()
    if fast.fallback < 2:
        for c in crashed:
            assert _segment_distances(own, dest, np.array([[c, c]], float))[0] >= 0.01 * (1 - 1e-9)


def test_a_robot_on_its_goal_still_moves_and_never_straight_back():
    own = np.array([0.0, 0.0])
    zone = zones.movement_zone(own, None, None, EPS, K)
    first = zones.choose_destination(own, zone, own, max_len=0.0, floor=zone.radius_m / 8,
                                     crashed=np.zeros((0, 2)), clearance=0.05, history=zones.EMPTY_HISTORY)
    assert float(np.hypot(*first.destination)) == pytest.approx(zone.radius_m / 8)
    history = zones.history_push(zones.EMPTY_HISTORY, own, first.destination, K + 1)
    back = zones.choose_destination(first.destination, zone, own, max_len=float(np.hypot(*first.destination)),
                                    floor=zone.radius_m / 8, crashed=np.zeros((0, 2)), clearance=0.05,
                                    history=history)
    assert float(np.hypot(*back.destination)) > 1e-4  # not back onto the point it left


def test_a_wreck_on_the_straight_path_is_gone_round():
    own = np.array([0.0, 0.0])
    zone = zones.movement_zone(own, None, None, EPS, K)
    wreck = np.array([[0.01, 0.0]])
    c = zones.choose_destination(own, zone, np.array([1.0, 0.0]), max_len=1.0, floor=zone.radius_m / 8,
                                 crashed=wreck, clearance=0.005, history=zones.EMPTY_HISTORY)
    assert c.fallback == 0
    assert c.destination[0] > 0  # progress towards the goal
    assert _segment_distances(own, c.destination, np.array([[wreck[0], wreck[0]]]))[0] >= 0.005 * (1 - 1e-9)


def test_history_keeps_the_last_k_plus_one_moves_and_ends_where_the_robot_stopped():
    h = zones.EMPTY_HISTORY
    for i in range(5):
        h = zones.history_push(h, np.array([i, 0.0]), np.array([i + 1.0, 0.0]), 3)
    assert h.shape == (3, 2, 2) and h[-1, 1].tolist() == [5.0, 0.0]
    cut = zones.history_after_look(h, np.array([4.5, 0.0]))  # the last Move stopped early
    assert cut[-1, 1].tolist() == [4.5, 0.0] and h[-1, 1].tolist() == [5.0, 0.0]
    assert zones.history_after_look(np.zeros((2, 3)), np.zeros(2)).shape == (0, 2, 2)
