"""The F_T step's Python-float paths against the numpy passes they stand in for, to the bit:
the detector's list pass (`observe_list`) against the array pass, `rank_order_list` against
`rank_order`, the own index against numpy's argmin (ties, -0.0, shared x and y, NaN records)."""

from __future__ import annotations

import numpy as np
import pytest

from flock_mav.algorithms.ft import failure_detector as fd
from flock_mav.algorithms.ft.flocking import _nearest_index
from flock_mav.algorithms.ft.ranking import rank_order, rank_order_list
from flock_mav.geometry import EPS_M


def _points(rng: np.random.Generator, m: int) -> np.ndarray:
    """Points with exact ties in x and y, ties within EPS_M, -0.0 and 0.0 side by side."""
    kind = int(rng.integers(0, 4))
    if kind == 0:
        pts = rng.uniform(-3, 3, size=(m, 2))
    elif kind == 1:  # a grid: whole rows on one line, whole columns on one x
        side = max(1, int(m**0.5))
        pts = np.array([[1.5 * (i % side), -1.5 * (i // side)] for i in range(m)], dtype=np.float64)
    elif kind == 2:  # y within EPS_M of each other, chained
        pts = np.column_stack([rng.uniform(-1, 1, m), rng.integers(0, 3, m) * 0.3 + rng.uniform(0, EPS_M, m)])
    else:  # signed zeros and repeats
        pts = rng.choice(np.array([-0.0, 0.0, 1.0, -1.0, EPS_M, -EPS_M]), size=(m, 2))
    return pts


@pytest.mark.parametrize("seed", range(6))
def test_rank_order_list_is_rank_order(seed: int) -> None:
    rng = np.random.default_rng(seed)
    for _ in range(300):
        pts = _points(rng, int(rng.integers(0, 60)))
        assert rank_order_list(pts.tolist()) == rank_order(pts).tolist()


def test_nearest_index_is_numpys_argmin() -> None:
    rng = np.random.default_rng(7)
    for j in range(2000):
        pts = _points(rng, int(rng.integers(1, 40)))
        own = pts[int(rng.integers(0, len(pts)))].copy() if j % 3 else rng.uniform(-3, 3, 2)
        want = int(np.argmin(np.abs(pts - own).max(axis=1)))
        assert _nearest_index(pts.tolist(), float(own[0]), float(own[1])) == want


def _same_record(a: fd.StillnessRecord, b: fd.StillnessRecord) -> bool:
    return all(x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes()
               for x, y in ((a.points, b.points), (a.still_looks, b.still_looks)))


@pytest.mark.parametrize("seed", range(4))
def test_observe_list_is_the_array_pass(seed: int) -> None:
    """Runs of Looks where some points stay (exactly or within EPS_M), some move, some vanish;
    records corrupted now and then (reversed, NaN, negative or mismatched counts)."""
    rng = np.random.default_rng(100 + seed)
    used = 0
    for _ in range(60):
        m = int(rng.integers(1, 50))
        pts = _points(rng, m)
        rec_list = rec_arr = fd.EMPTY_RECORD
        for look in range(8):
            still = rng.random(m) < 0.6
            pts = np.where(still[:, None], pts + rng.choice([0.0, EPS_M / 2, 2 * EPS_M], size=(m, 1)),
                           pts + rng.normal(0, 0.1, size=(m, 2)))
            if look == 5 and rng.random() < 0.5:
                pts[int(rng.integers(0, m))] = np.nan
            threshold = int(rng.integers(0, 4))
            fast = fd.observe_list(rec_list, pts, threshold)
            ref_rec, ref_mask = fd._observe_arrays(rec_arr, pts, threshold, EPS_M)
            assert fd.observe(rec_arr, pts, threshold)[1].tolist() == ref_mask.tolist()
            if fast is not None:
                used += 1
                assert fast[1] == ref_mask.tolist()
                assert _same_record(fast[0], ref_rec)
            rec_list = rec_arr = ref_rec
            if look == 3:  # corrupt the record (thesis ch. 6): reversed, negative or too few counts
                what = int(rng.integers(0, 3))
                pts_c, counts_c = ref_rec.points, ref_rec.still_looks
                if what == 0:
                    rec_list = rec_arr = fd.StillnessRecord(pts_c[::-1].copy(), counts_c)
                elif what == 1:
                    rec_list = rec_arr = fd.StillnessRecord(pts_c, counts_c - 2)
                else:
                    rec_list = rec_arr = fd.StillnessRecord(pts_c, counts_c[: len(counts_c) // 2])
    assert used > 300  # the list pass took most of the cases
