"""Algorithm 13's liveness traps (issue 18, item 6; docs/adaptive.md) and the 'slide' variant that
escapes them with Lemma 23's no-contact guarantee kept (the step is still at most d_min)."""

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from flock_mav.algorithms.adaptive import AdaptiveFlocking, AdaptiveParams, slide_along
from flock_mav.algorithms.base import Snapshot
from flock_mav.errors import ParameterError
from flock_mav.lcm import run, scenarios
from flock_mav.lcm.flocking_summary import flocking_summary
from flock_mav.obstacles import Disc


def _trap_disc(rule: str, alpha: bool, model: str):
    sc = scenarios.get("trap-disc")
    cfg = sc.config("adaptive", 0, model=model,
                    params=dataclasses.replace(sc.params("adaptive"), alpha=alpha, obstacle_rule=rule))
    res = run(cfg)
    return res, flocking_summary(res.events, cfg)


@pytest.mark.parametrize("model", ["fsync", "async"])
@pytest.mark.parametrize("alpha", [True, False])
def test_a_disc_on_a_lone_robots_line_stops_it_for_good_short_of_the_disc(alpha, model):
    res, s = _trap_disc("thesis", alpha, model)
    x = res.positions[0]
    assert x[1] == 0.0 and 10.0 - 1.5 - 1.6 <= x[0] <= 10.0 - 1.5 - 1.5 + 1e-9  # 1.5-1.6 m short
    looks = [e["positions"][0] for e in res.events if e["event"] == "look"]
    assert np.array_equal(looks[-1], looks[-100])  # not a step in its last 100 activations
    assert s["obstacle_collisions"] == 0


@pytest.mark.parametrize("model", ["fsync", "async"])
@pytest.mark.parametrize("alpha", [True, False])
def test_the_slide_variant_goes_round_the_disc_without_contact(alpha, model):
    res, s = _trap_disc("slide", alpha, model)
    assert res.positions[0][0] > 11.5
    assert s["obstacle_collisions"] == 0 and s["min_obstacle_clearance_m"] > 1.4


def test_slide_keeps_the_wish_length_along_the_tangent_when_head_on():
    own, seen = np.array([0.0, 0.0]), np.array([[1.0, 0.0]])
    v = np.array([0.1, 0.0])
    w = slide_along(own, seen, v, v + np.array([-0.1, 0.0]))
    assert np.allclose(w, [0.0, -0.1])  # along the tangent, |V| long
    unblocked = v + np.array([-0.01, 0.0])
    assert slide_along(own, seen, v, unblocked) is unblocked  # most of the progress left: unchanged


@settings(max_examples=60, deadline=None)
@given(x=st.floats(-3, 3), y=st.floats(-3, 3), fx=st.floats(-0.3, 0.3), fy=st.floats(-0.3, 0.3),
       alpha=st.booleans())
def test_slide_never_steps_into_a_disc(x, y, fx, fy, alpha):
    """Lemma 23's argument needs only |step| <= d_min; the variant changes the direction alone."""
    disc = Disc((0.0, 0.0), 1.0)
    own = np.array([x, y])
    if np.hypot(x, y) <= 1.0 + 1e-6 or np.hypot(fx, fy) == 0:
        return
    near = disc.nearest_point(own)
    p = AdaptiveParams(flocking_vector_m=(fx, fy), alpha=alpha, obstacle_rule="slide")
    out = AdaptiveFlocking().step(Snapshot(own[None, :], own, np.asarray(near).reshape(1, 2)), None, p)
    assert np.hypot(*out.destination) >= 1.0 - 1e-9


def test_bad_rule_is_refused():
    with pytest.raises(ParameterError, match="obstacle_rule"):
        AdaptiveParams(obstacle_rule="swerve")
