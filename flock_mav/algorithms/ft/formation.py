"""Definitions 14 and 15: the regular polygon formation and the eps_r-approximate check.

Definition 14 fixes neither the polygon's orientation nor how vertices are numbered. Ranks are
by decreasing y (Algorithm 2) and are never swapped (Lemma 7), so targets are numbered in the same
order: P_j is the vertex with the j-th highest y. The polygon is turned so that its top vertex sits
pi/2m past the vertical: then no two vertices share a y coordinate (two robots ranked by y can
never be brought to equal y, Lemma 7) and the smallest y gap between vertices, d*sin(pi/2m), is
the largest any orientation gives. See docs/thesis-notes.md.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from flock_mav.algorithms.ft.ranking import rank_order
from flock_mav.geometry import regular_polygon


def circumradius(m: int, d_m: float) -> float:
    """Radius of the regular m-gon with edge d."""
    return d_m / (2 * math.sin(math.pi / m))


def top_vertex_angle(m: int) -> float:
    """Direction from the centre to the leader's vertex: pi/2 + pi/2m (all vertex y distinct)."""
    return math.pi / 2 + math.pi / (2 * max(m, 2))


@lru_cache(maxsize=256)
def _rank_offsets(m: int) -> np.ndarray:
    verts = regular_polygon(m, 1.0, np.zeros(2), top_vertex_angle(m))
    out = verts[rank_order(verts)] - verts[0]
    out.setflags(write=False)
    return out


def rank_offsets(m: int, d_m: float) -> np.ndarray:
    """Offsets (m, 2) of P_1..P_m from P_1 (the leader), in rank order; row 0 is (0, 0)."""
    if m < 1:
        raise ValueError(f"a formation needs at least one robot, got {m}")
    return d_m * _rank_offsets(m)


@lru_cache(maxsize=256)
def _scaled_offsets(m: int, d_m: float) -> np.ndarray:
    out = rank_offsets(m, d_m)
    out.setflags(write=False)
    return out


def formation_targets(leader: np.ndarray, m: int, d_m: float) -> np.ndarray:
    """Targets P_1..P_m in rank order for m robots led from `leader` (P_1 = leader's position)."""
    return np.asarray(leader, dtype=np.float64) + _scaled_offsets(m, d_m)


def min_vertex_y_gap(m: int, d_m: float) -> float:
    """Smallest y difference between two vertices of our formation: d*sin(pi/2m)."""
    return d_m * math.sin(math.pi / (2 * max(m, 2)))


def target_errors(points: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """Distance of each robot (rank order) to its target (same order)."""
    return np.hypot(*(np.asarray(points) - np.asarray(targets)).T)


def is_approx_formation(points: np.ndarray, targets: np.ndarray, eps_r_m: float) -> bool:
    """Definition 15: every robot within eps_r of its target P_i."""
    return bool(np.all(target_errors(points, targets) <= eps_r_m))
