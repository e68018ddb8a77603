"""Algorithms 2 and 3: the agreed rank sequence and the lateral move right.

Rank order is decreasing y; robots on the same horizontal line (y equal within EPS_M) are ordered
left to right, since r_i on Left(r_k) comes before r_k (Algorithm 2, lines 11-15). Frames differ
by translation only, so every robot computes the same order from its own snapshot, except when two
robots' y differ by EPS_M up to the rounding of a frame translation: there the tie is the frame's.
That band is part of the model (`tie_band_m`); the engine keeps starts out of it
(`ambiguous_ties`; docs/thesis-notes.md, Algorithm 2: ties at the EPS_M boundary).
"""

from __future__ import annotations

import numpy as np

from flock_mav.geometry import EPS_M


def rank_order(points: np.ndarray, eps: float = EPS_M) -> np.ndarray:
    """Indices of `points` in rank order (leader first). O(m log m).

    y values are grouped into lines by chaining neighbours closer than eps, so the grouping does not
    depend on where the frame's origin is.
    """
    m = len(points)
    if m == 0:
        return np.zeros(0, dtype=np.int64)
    by_y = np.argsort(-points[:, 1], kind="stable")
    sorted_pts = points[by_y]
    ys = sorted_pts[:, 1]
    line = np.zeros(m, dtype=np.int64)
    line[1:] = np.cumsum(ys[:-1] - ys[1:] > eps)
    return by_y[np.lexsort((sorted_pts[:, 0], line))]


LIST_RANK_MAX_M = 46
"""Up to this many points rank_order_list beats rank_order's numpy calls (measured, n = 10-100)."""


def rank_order_list(points: list[list[float]], eps: float = EPS_M) -> list[int]:
    """rank_order over Python floats (finite coordinates), with no numpy call: the same indices.

    A stable sort by decreasing y (as argsort of -y, stable), lines cut where the step between
    neighbours exceeds eps (the same subtraction and comparison), each line stably sorted by x
    (what lexsort does within a line).
    """
    if not points:
        return []
    ys = [q[1] for q in points]
    by_y = sorted(range(len(points)), key=ys.__getitem__, reverse=True)  # reverse keeps ties' order
    m = len(by_y)
    ys_s = [ys[i] for i in by_y]
    out: list[int] = []
    start = 0
    for t in range(1, m + 1):
        if t == m or ys_s[t - 1] - ys_s[t] > eps:  # a line ends
            if t - start == 1:
                out.append(by_y[start])
            else:
                line = by_y[start:t]
                xs = [points[i][0] for i in line]
                out.extend(line[u] for u in sorted(range(len(line)), key=xs.__getitem__))
            start = t
    return out


def tie_band_m(scale_m: float) -> float:
    """Half-width of the band around EPS_M in which a y difference may compare differently in two
    frames whose coordinates reach `scale_m` metres: 64 rounding units of that magnitude."""
    return 64.0 * float(np.spacing(max(abs(float(scale_m)), 1.0)))


def ambiguous_ties(points: np.ndarray, scale_m: float, eps: float = EPS_M) -> list[tuple[int, int]]:
    """Pairs of `points` whose |dy| lies within `tie_band_m(scale_m)` of eps: same line in one
    frame, different lines in another. O(m log m) plus the pairs found."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    band = tie_band_m(scale_m)
    order = np.argsort(pts[:, 1], kind="stable")
    ys = pts[order, 1]
    lo = np.searchsorted(ys, ys + eps - band, side="left")
    hi = np.searchsorted(ys, ys + eps + band, side="right")
    return [(int(min(order[i], order[j])), int(max(order[i], order[j])))
            for i in range(len(ys)) for j in range(lo[i], hi[i])]


def same_y(a: np.ndarray, b: np.ndarray, eps: float = EPS_M) -> bool:
    """True when a and b lie on one horizontal line (thesis: proj_b on a's y-axis equals a)."""
    return bool(abs(a[1] - b[1]) <= eps)


def lateral_move_right(own: np.ndarray, others: np.ndarray, eps_r_m: float, k: int) -> np.ndarray:
    """Algorithm 3: the destination on Right(r_i), by min(eps_r, dist(r_i, p))/(k+1)(k+2).

    p is the nearest robot on Right(r_i), crashed robots included (same y within EPS_M, larger x).
    """
    reach = eps_r_m
    if len(others):
        dx = others[:, 0] - own[0]
        on_right = (np.abs(others[:, 1] - own[1]) <= EPS_M) & (dx > EPS_M)
        if on_right.any():
            reach = min(reach, float(dx[on_right].min()))
    return own + np.array([reach / ((k + 1) * (k + 2)), 0.0])
