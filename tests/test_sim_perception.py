"""The neighbour sensor: anonymous, from one instant, in the observer's LOCAL_NED; and on the wire."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flock_mav.obstacles import Disc
from sim_vehicle.config import Schedule, SimConfig
from sim_vehicle.perception import sense
from sim_vehicle.testing import CoreHarness, InProcessAgents

RNG = np.random.default_rng(3)
POS = RNG.uniform(-40, 40, (12, 2))
ALT = RNG.uniform(5, 15, 12)
HOME = RNG.uniform(-40, 40, (12, 2))


def _sense(i=0, pos=POS, alt=ALT, home=HOME, obstacles=(), range_m=math.inf, noise_m=0.0, seed=0):
    return sense(i, 1, 0, pos, alt, home, obstacles, range_m, noise_m, np.random.default_rng(seed))


def test_points_are_the_others_in_the_observers_local_ned():
    s = _sense(i=4)
    want = np.column_stack((np.delete(POS, 4, axis=0) - HOME[4], -np.delete(ALT, 4)))
    assert len(s.robots_ned) == 11
    assert sorted(map(tuple, s.robots_ned.round(9))) == sorted(map(tuple, want.round(9)))
    assert s.own_ned.tolist() == pytest.approx([*(POS[4] - HOME[4]), -ALT[4]])


def test_no_identity_leaks_through_the_order():
    """Relabelling the other vehicles (same world, other indices) gives the same snapshot."""
    perm = np.concatenate(([0], 1 + RNG.permutation(11)))
    home = HOME.copy()
    a = _sense(i=0)
    b = _sense(i=0, pos=POS[perm], alt=ALT[perm], home=home[perm])
    assert np.array_equal(a.robots_ned, b.robots_ned)
    order = np.lexsort((a.robots_ned[:, 2], a.robots_ned[:, 1], a.robots_ned[:, 0]))
    assert np.array_equal(order, np.arange(11))  # sorted by position only


def test_sensing_range_keeps_only_vehicles_within_it():
    s = _sense(i=2, range_m=25.0)
    d = np.hypot(*(np.delete(POS, 2, axis=0) - POS[2]).T)
    assert len(s.robots_ned) == int((d <= 25.0).sum()) < 11


def test_noise_is_gaussian_seeded_and_spares_the_observer():
    draws = np.stack(
        [
            _sense(
                i=0,
                pos=np.array([[0.0, 0.0], [10.0, 0.0]]),
                alt=np.array([10.0, 10.0]),
                home=np.zeros((2, 2)),
                noise_m=0.5,
                seed=s,
            ).robots_ned[0]
            for s in range(2000)
        ]
    )
    err = draws - [10.0, 0.0, -10.0]
    assert err.std(axis=0) == pytest.approx([0.5, 0.5, 0.5], rel=0.08)
    assert np.abs(err.mean(axis=0)).max() < 0.05
    a = _sense(noise_m=0.5, seed=7)
    b = _sense(noise_m=0.5, seed=7)
    assert np.array_equal(a.robots_ned, b.robots_ned)
    assert a.own_ned.tolist() == pytest.approx([*(POS[0] - HOME[0]), -ALT[0]])


def test_obstacles_give_their_nearest_point_within_range():
    disc = Disc((0.0, 20.0), 5.0)  # x east 0, y north 20: north 20, east 0
    s = _sense(
        i=0,
        pos=np.array([[0.0, 0.0], [0.0, 50.0]]),
        alt=np.array([10.0, 10.0]),
        home=np.zeros((2, 2)),
        obstacles=[disc],
        range_m=30.0,
    )
    assert np.allclose(s.obstacles_ned, [[15.0, 0.0, -10.0]])
    far = _sense(
        i=0,
        pos=np.array([[0.0, 0.0], [0.0, 50.0]]),
        alt=np.array([10.0, 10.0]),
        home=np.zeros((2, 2)),
        obstacles=[disc],
        range_m=10.0,
    )
    assert len(far.obstacles_ned) == 0 and len(far.robots_ned) == 0


def test_snapshots_over_the_wire_in_parts_with_crashed_vehicles_frozen():
    cfg = SimConfig(count=40, start="hover", schedule=Schedule(rate_hz=2.0))
    h = CoreHarness(cfg)
    agents = InProcessAgents(h, list(range(40)), lambda own, robots: tuple(own))  # the free schedule waits for all
    h.core.crash(7)
    frozen = h.core.fleet.local_ne(7).copy()
    agents.run(3.0)
    snaps = agents.snapshots[0]
    assert len(snaps) == pytest.approx(6, abs=1)
    parts = [m for m in h.ports[0][1].of_type("FLOCK_SNAPSHOT") if m.snapshot_id == snaps[0].snapshot_id]
    assert len(parts) == 3 and {p.part_count for p in parts} == {3}
    for snap in snaps:
        assert len(snap.robots_ned) == 39
        crashed_seen = frozen + h.core.fleet.home_ne[7] - h.core.fleet.home_ne[0]
        assert np.min(np.hypot(*(snap.robots_ned[:, :2] - crashed_seen).T)) < 1e-4  # float32 on the wire
    assert [s.snapshot_id for s in snaps] == list(range(1, len(snaps) + 1))
    assert agents.assemblers[0].dropped == 0 and agents.assemblers[0].malformed == 0
