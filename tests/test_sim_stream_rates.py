"""StreamRates.due_all (every link and stream at once, what the telemetry sender asks each frame) gives what
the schedule gave one (link, stream) at a time before it (`_due_one`, kept here as the reference): the same
vehicles due and the same next due times, with rates changed, turned off and back to the default mid-run."""

from __future__ import annotations

import random

import numpy as np

from sim_vehicle.telemetry import STREAMS, StreamRates

FRAME_US = 20_000


def _due_one(rates: StreamRates, link: int, stream: int, now_us: int) -> np.ndarray:
    """The telemetry schedule of one (link, stream) as first written: vehicles due, next due times advanced."""
    if now_us < rates.min_due_us[link, stream]:
        return np.zeros(0, dtype=np.int64)
    iv = rates.interval_us[link, stream]
    nd = rates.next_due_us[link, stream]
    idx = np.flatnonzero((iv > 0) & (nd <= now_us))
    if len(idx):
        step = iv[idx]
        nxt = nd[idx] + step
        nd[idx] = np.where(nxt <= now_us, now_us + step, nxt)
    live = iv > 0
    rates.min_due_us[link, stream] = nd[live].min() if live.any() else np.iinfo(np.int64).max
    return idx


def test_due_all_is_due_one_by_one():
    n = 7
    bulk, each = StreamRates(n, FRAME_US), StreamRates(n, FRAME_US)
    rng = random.Random(3)
    now_us = 0
    hits = 0
    for _ in range(3000):
        if rng.random() < 0.05:
            link, stream, vehicle = rng.randrange(2), rng.randrange(len(STREAMS)), rng.randrange(n)
            interval = rng.choice((-1, 0, 1, FRAME_US, 30_000, 250_000, 1_000_000, 90_000_000))
            for rates in (bulk, each):
                rates.set(link, stream, vehicle, interval, now_us)
        got = bulk.due_all(now_us)
        for s in range(len(STREAMS)):
            want_g, want_c = _due_one(each, 0, s, now_us), _due_one(each, 1, s, now_us)
            g, c = got.get(s, (np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)))
            assert g.tolist() == want_g.tolist() and c.tolist() == want_c.tolist(), (now_us, s)
            hits += len(want_g) + len(want_c)
        np.testing.assert_array_equal(bulk.next_due_us, each.next_due_us)
        np.testing.assert_array_equal(bulk.min_due_us, each.min_due_us)
        now_us += FRAME_US * rng.choice((1, 1, 1, 2, 7))  # a frame, or a few (a late frame catches up)
    assert hits > 5000
