"""The frame conversions (flock_mav/protocol/frames.py): the same arrays as the np.stack they replaced."""

from __future__ import annotations

import numpy as np

from flock_mav.protocol import frames


def _stacked(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    return np.stack((a[..., 1], a[..., 0]), axis=-1)


def test_conversions_give_the_stacked_arrays_bit_for_bit():
    rng = np.random.default_rng(2)
    for shape in [(3,), (2,), (5, 3), (0, 3), (4, 2), (2, 3, 3), (0, 2), (1, 2), (6, 2, 2)]:
        for dtype in (np.float64, np.float32, np.int64):
            a = (rng.normal(size=shape) * 100).astype(dtype)
            a.flat[:1] = -0.0 if dtype != np.int64 else 0
            want = _stacked(a)
            for got in [frames.ned_to_thesis(a)] + ([frames.thesis_to_ned(a)] if shape[-1] == 2 else []):
                assert got.shape == want.shape and got.dtype == want.dtype and got.flags.c_contiguous
                assert got.tobytes() == want.tobytes()
    view = np.arange(12.0).reshape(4, 3)[::-1]  # a view with negative strides
    assert frames.ned_to_thesis(view).tobytes() == _stacked(view).tobytes()
    assert frames.thesis_to_ned(np.array([1.0, 2.0]), 5.0).tolist() == [2.0, 1.0, 5.0]
