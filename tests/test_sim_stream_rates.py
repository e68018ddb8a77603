"""StreamRates.due_all (every link and stream at once, what the telemetry sender asks each frame) gives what
StreamRates.due gives one (link, stream) at a time: the same vehicles due and the same next due times, with
rates changed, turned off and back to the default mid-run."""

from __future__ import annotations

import random

import numpy as np

from sim_vehicle.telemetry import STREAMS, StreamRates

FRAME_US = 20_000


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
            want_g, want_c = each.due(0, s, now_us), each.due(1, s, now_us)
            g, c = got.get(s, (np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)))
            assert g.tolist() == want_g.tolist() and c.tolist() == want_c.tolist(), (now_us, s)
            hits += len(want_g) + len(want_c)
        np.testing.assert_array_equal(bulk.next_due_us, each.next_due_us)
        np.testing.assert_array_equal(bulk.min_due_us, each.min_due_us)
        now_us += FRAME_US * rng.choice((1, 1, 1, 2, 7))  # a frame, or a few (a late frame catches up)
    assert hits > 5000
