"""The sans-IO neighbour table of telemetry perception, on plain data (no sockets, an injected clock)."""

import math

import numpy as np
import pytest

from flock_mav.agent.neighbours import NeighbourTable
from flock_mav.protocol.frames import ned_to_thesis
from flock_mav.protocol.geodesy import GeoPoint, TangentPlane

ORIGIN = GeoPoint(-35.363261, 149.165230, 584.0)


def _at(plane, north, east, alt=594.0):
    lat, lon, _ = plane.to_global(north, east)
    return lat, lon, alt


def test_fixes_land_in_the_thesis_frame_about_the_owners_home_identities_dropped_sorted():
    world = TangentPlane(ORIGIN)
    home_lat, home_lon, _ = world.to_global(10.0, -5.0)  # our home: 10 m north, 5 m west of the origin
    t = NeighbourTable(own_sysid=1)
    t.set_home(GeoPoint(home_lat, home_lon, 584.0))
    t.add_global(7, 1000, *_at(world, 30.0, -5.0), now_s=0.0)   # 20 m north of our home
    t.add_global(3, 1000, *_at(world, 10.0, 15.0), now_s=0.0)   # 20 m east of our home
    t.add_global(1, 1000, *_at(world, 99.0, 99.0), now_s=0.0)   # our own sysid: never a neighbour
    look = t.look(np.array([0.5, 0.25]), now_s=0.1)
    expected = np.array([[0.0, 20.0], [0.5, 0.25], [20.0, 0.0]])  # (x east, y north), sorted by x then y
    assert np.allclose(look.points, expected, atol=1e-6)
    assert len(look.ages_s) == 2 and np.allclose(look.ages_s, 0.1)


def test_the_conversion_is_the_projects_own_geodesy_and_frames():
    world = TangentPlane(ORIGIN)
    t = NeighbourTable(own_sysid=1)
    t.set_home(ORIGIN)
    lat, lon, alt = _at(world, 123.4, -56.7)
    t.add_global(2, 5, lat, lon, alt, now_s=0.0)
    n, e, _ = TangentPlane(ORIGIN).to_local(lat, lon)
    pts = t.look(np.zeros(2), now_s=0.0).points
    assert np.allclose(pts[0], ned_to_thesis(np.array([n, e])))


def test_local_position_ned_is_used_only_with_a_shared_origin():
    t = NeighbourTable(own_sysid=1)
    t.set_home(ORIGIN)
    assert not t.add_local(2, 10, 5.0, 6.0, now_s=0.0)
    world = TangentPlane(ORIGIN)
    home_lat, home_lon, _ = world.to_global(1.0, 2.0)
    shared = NeighbourTable(own_sysid=1, shared_origin=ORIGIN)
    shared.set_home(GeoPoint(home_lat, home_lon, 584.0))
    assert shared.add_local(2, 10, 5.0, 6.0, now_s=0.0)
    pts = shared.look(np.array([100.0, 100.0]), now_s=0.0).points
    assert np.allclose(pts[0], [4.0, 4.0], atol=1e-6)  # (east 6 - 2, north 5 - 1)


def test_an_older_or_repeated_fix_does_not_replace_the_newer_one_nor_count_as_news():
    t = NeighbourTable(own_sysid=1)
    t.set_home(ORIGIN)
    world = TangentPlane(ORIGIN)
    assert t.add_global(2, 2000, *_at(world, 1.0, 0.0), now_s=0.0)
    t.look(np.zeros(2), now_s=0.0)
    assert not t.add_global(2, 2000, *_at(world, 5.0, 0.0), now_s=0.1)  # a duplicate
    assert not t.add_global(2, 1900, *_at(world, 9.0, 0.0), now_s=0.1)  # reordered: older
    assert t.fixes_stale == 2 and t.waiting_for(0.2, news_after_s=0.05) == [2]
    assert np.allclose(t.look(np.array([50.0, 50.0]), now_s=0.2).points[0], [0.0, 1.0], atol=1e-6)


def test_no_news_is_not_no_motion_a_look_waits_for_news_of_every_neighbour_not_silent():
    """The rule of docs/thesis-notes.md (Algorithm 1 with telemetry): a Look waits until every
    neighbour has a fix received at or after the time asked (the Look's start plus the latency
    bound), or has been silent for silence_s."""
    world = TangentPlane(ORIGIN)
    t = NeighbourTable(own_sysid=1, silence_s=1.0)
    t.set_home(ORIGIN)
    t.add_global(2, 100, *_at(world, 0.0, 8.0), now_s=0.0)
    t.add_global(3, 100, *_at(world, 8.0, 0.0), now_s=0.0)
    assert t.complete(0.0, news_after_s=0.0)
    news_after = 0.05  # a Look began at 0.0 over a radio with a 50 ms latency bound
    assert not t.complete(0.05, news_after) and sorted(t.waiting_for(0.05, news_after)) == [2, 3]
    t.add_global(2, 200, *_at(world, 0.0, 8.0), now_s=0.1)  # same place, but news: no motion
    assert t.waiting_for(0.1, news_after) == [3]
    assert math.isclose(t.wait_left_s(0.1, news_after), 0.9)
    assert not t.complete(0.99, news_after)
    assert t.complete(1.0, news_after)  # 3 silent for silence_s: it keeps its last fix, motionless
    look = t.look(np.zeros(2), now_s=1.0)
    assert len(look.points) == 3 and look.silent == 1
    assert sorted(look.ages_s.round(3).tolist()) == [0.9, 1.0]


def test_a_silent_neighbour_is_kept_where_it_was_heard_last_or_forgotten_when_asked():
    world = TangentPlane(ORIGIN)
    for keep, expected in ((True, 2), (False, 1)):
        t = NeighbourTable(own_sysid=1, silence_s=0.5, keep_silent=keep)
        t.set_home(ORIGIN)
        t.add_global(2, 100, *_at(world, 3.0, 4.0), now_s=0.0)
        for k in range(1, 5):
            assert t.complete(k * 0.5, news_after_s=k * 0.5)
            pts = t.look(np.zeros(2), now_s=k * 0.5).points
            assert len(pts) == expected
        if keep:
            assert np.allclose(pts[1], [4.0, 3.0], atol=1e-6)  # never moves: what Algorithm 1 suspects


def test_range_limits_the_snapshot_like_the_sensor_and_fixes_before_home_wait_for_it():
    world = TangentPlane(ORIGIN)
    t = NeighbourTable(own_sysid=1, range_m=10.0)
    t.add_global(2, 100, *_at(world, 0.0, 9.0), now_s=0.0)
    t.add_global(3, 100, *_at(world, 0.0, 11.0), now_s=0.0)
    assert len(t.look(np.zeros(2), now_s=0.0).points) == 1  # no home yet: nobody can be placed
    t.set_home(ORIGIN)
    t.add_global(2, 200, *_at(world, 0.0, 9.0), now_s=0.1)
    t.add_global(3, 200, *_at(world, 0.0, 11.0), now_s=0.1)
    pts = t.look(np.zeros(2), now_s=0.1).points
    assert np.allclose(pts, [[0.0, 0.0], [9.0, 0.0]], atol=1e-6)


def test_silence_must_be_positive():
    with pytest.raises(ValueError):
        NeighbourTable(silence_s=0.0)
