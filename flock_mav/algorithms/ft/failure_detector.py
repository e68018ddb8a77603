"""Algorithm 1 (and chapter 5's Algorithm 11): suspect robots seen at the same point too long.

Robots are anonymous, so the stillness counter c of Algorithm 1 belongs to a *position*: a point
of the current snapshot inherits the counter of the previous snapshot's point it coincides with
(within EPS_M), plus one; a point that was not there restarts at 0. A point is suspected once its
counter reaches the threshold (Algorithm 1: c >= k; chapter 5: c > k; `params.suspicion_threshold`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from flock_mav.geometry import EPS_M

_NO_POINTS = np.zeros((0, 2))
_NO_POINTS.setflags(write=False)
_NO_COUNTS = np.zeros(0, dtype=np.int64)
_NO_COUNTS.setflags(write=False)
_COUNT_CAP = 2**62


@dataclass(frozen=True, slots=True, eq=False)
class StillnessRecord:
    """S_PosPrevObser with its counters: points (m, 2) sorted by x, and still_looks (m,) = c."""

    points: np.ndarray = field(default_factory=lambda: _NO_POINTS)
    still_looks: np.ndarray = field(default_factory=lambda: _NO_COUNTS)


EMPTY_RECORD = StillnessRecord()
"""The record before a robot's first Look (S_PosPrevObser = empty set)."""


def observe(
    record: StillnessRecord, points: np.ndarray, suspect_after: int, eps: float = EPS_M
) -> tuple[StillnessRecord, np.ndarray]:
    """One Failure_Detection call: the new record, and a boolean mask of suspected `points`.

    `points` is the current snapshot (any order); the mask is aligned with it. O(m log m).
    """
    pts = np.asarray(points, dtype=np.float64)
    fast = observe_list(record, pts, suspect_after, eps)
    if fast is not None:
        return fast[0], np.array(fast[1], dtype=bool)
    return _observe_arrays(record, pts, suspect_after, eps)


def observe_list(
    record: StillnessRecord, pts: np.ndarray, suspect_after: int, eps: float = EPS_M
) -> tuple[StillnessRecord, list[bool]] | None:
    """`observe` with the mask as a list, or None where it leaves the case to the array pass.

    numpy sorts, searches and checks the record's order as the array pass does; the candidates
    found (few) are compared in Python floats, the same subtraction and comparison (NaN included),
    so the same record to the bit. It takes exact positions only (no noise tolerance) and a
    well-formed record (else _usable repairs it): numpy's per-call cost dominates at small m, and
    this makes about 15 calls where the array pass makes dozens.
    """
    if eps > EPS_M or pts.ndim != 2 or pts.shape[1] != 2:
        return None
    prev, counts_arr = record.points, record.still_looks
    if not (isinstance(prev, np.ndarray) and isinstance(counts_arr, np.ndarray)
            and prev.ndim == 2 and prev.shape[1] == 2 and counts_arr.ndim == 1
            and prev.dtype == np.float64 and counts_arr.dtype == np.int64 and len(prev) == len(counts_arr)):
        return None
    m = len(pts)
    order = np.argsort(pts[:, 0], kind="stable")
    cur = pts[order]
    counts = [0] * m
    mask = [False] * m
    if len(prev) and m:
        px = prev[:, 0]
        prev_counts = counts_arr.tolist()
        if (len(prev) > 1 and bool((px[1:] < px[:-1]).any())) or min(prev_counts) < 0 or max(
            prev_counts
        ) >= _COUNT_CAP:
            return None  # unsorted or negative (repaired by _usable), or a count int64 could overflow
        cx = cur[:, 0]
        los = np.searchsorted(px, cx - eps, side="left")
        his = np.searchsorted(px, cx + eps, side="right")
        hits = np.flatnonzero(his > los).tolist()
        if hits:
            py = prev[:, 1].tolist()
            cy = cur[:, 1].tolist()
            los_l, his_l, order_l = los.tolist(), his.tolist(), order.tolist()
            for j in hits:
                for c in range(los_l[j], his_l[j]):
                    if abs(py[c] - cy[j]) <= eps:  # the first candidate within eps, as match_points
                        counts[j] = count = prev_counts[c] + 1
                        mask[order_l[j]] = count >= suspect_after
                        break
    if suspect_after <= 0:
        mask = [True] * m
    counts_out = np.array(counts, dtype=np.int64)
    cur.setflags(write=False)
    counts_out.setflags(write=False)
    return StillnessRecord(cur, counts_out), mask


def _observe_arrays(
    record: StillnessRecord, pts: np.ndarray, suspect_after: int, eps: float
) -> tuple[StillnessRecord, np.ndarray]:
    """`observe` over numpy arrays: every case (noise tolerance, NaN, corrupted records)."""
    order = np.argsort(pts[:, 0], kind="stable")
    cur = pts[order]
    counts = np.zeros(len(cur), dtype=np.int64)
    prev, prev_counts = _usable(record)
    match = match_points(prev, cur, eps, euclidean=eps > EPS_M)
    found = match >= 0
    counts[found] = prev_counts[match[found]] + 1
    suspected_sorted = counts >= suspect_after
    mask = np.empty(len(cur), dtype=bool)
    mask[order] = suspected_sorted
    if eps > EPS_M and found.any():
        # with a noise tolerance a still point is kept at the mean of its still run, not at the last
        # observation: noise averages out, and a slow drift adds up until it reads as a move (exact
        # positions: the same point)
        kept = cur.copy()
        base = prev[match[found]]
        kept[found] = base + (cur[found] - base) / (counts[found, None] + 1)
        again = np.argsort(kept[:, 0], kind="stable")
        cur, counts = kept[again], counts[again]
    cur.setflags(write=False)
    counts.setflags(write=False)
    return StillnessRecord(cur, counts), mask


def _usable(record: StillnessRecord) -> tuple[np.ndarray, np.ndarray]:
    """The record's points (sorted by x) and counters, repaired if memory corruption (thesis ch. 6)
    left them unsorted, of different lengths, negative or of the wrong shape."""
    pts, counts = record.points, record.still_looks
    if not (isinstance(pts, np.ndarray) and isinstance(counts, np.ndarray)):
        pts, counts = np.asarray(pts, dtype=np.float64), np.asarray(counts)
    if pts.ndim != 2 or pts.shape[-1] != 2 or counts.ndim != 1 or counts.dtype.kind not in "iu":
        return _NO_POINTS, _NO_COUNTS
    m = len(pts)
    if m != len(counts):
        m = min(m, len(counts))
        pts, counts = pts[:m], counts[:m]
    if m and counts.min() < 0:
        counts = np.maximum(counts, 0)
    if m > 1 and (pts[1:, 0] < pts[:-1, 0]).any():
        order = np.argsort(pts[:, 0], kind="stable")
        pts, counts = pts[order], counts[order]
    return pts, counts


def match_points(prev: np.ndarray, cur: np.ndarray, eps: float = EPS_M, euclidean: bool = False) -> np.ndarray:
    """For each point of `cur`, the index of a point of `prev` (sorted by x) within eps in x and y
    (and, if `euclidean`, within eps in straight-line distance: a noise tolerance), or -1.

    Binary search on x, then a vectorised pass per candidate offset: O(m log m) unless many points
    share an x (a vertical column), where the passes grow with the column height.
    """
    out = np.full(len(cur), -1, dtype=np.int64)
    if len(prev) == 0 or len(cur) == 0:
        return out
    px = prev[:, 0]
    lo = np.searchsorted(px, cur[:, 0] - eps, side="left")
    hi = np.searchsorted(px, cur[:, 0] + eps, side="right")
    width = int((hi - lo).max())
    for off in range(width):
        cand = lo + off
        if off == 0:
            valid = cand < hi  # nothing matched yet
        else:
            valid = (cand < hi) & (out < 0)
            if not valid.any():
                continue
        c = np.minimum(cand, len(prev) - 1)
        close = valid & (np.abs(prev[c, 1] - cur[:, 1]) <= eps)
        if euclidean:
            close &= np.hypot(prev[c, 0] - cur[:, 0], prev[c, 1] - cur[:, 1]) <= eps
        out[close] = c[close]
    return out
