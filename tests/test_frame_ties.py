"""Ties at the EPS_M boundary (issue 18, item 2): starts inside the frame-rounding band are refused,
starts just outside it give every robot the same ranks whatever its frame, lateral moves keep y
exactly, and ft_claims judges rank order from the robots' own reports."""

import numpy as np
import pytest

from flock_mav.errors import ParameterError
from flock_mav.geometry import EPS_M
from flock_mav.lcm import EngineConfig, run
from flock_mav.metrics.ft_claims import claims

_START = np.array([[0.0, 0.0], [0.7, 0.0], [2.0, -1.5], [0.5, -3.0]])


def _start(dy: float) -> list[list[float]]:
    s = _START.copy()
    s[1, 1] = dy
    return s.tolist()


def _cfg(dy: float, **kw) -> EngineConfig:
    kw = {"algorithm": "ft", "n": 4, "model": "ssync", "k": 1, "seed": 1, "start": _start(dy), "activations": 550,
          "keep_events": True, "frame_offset_m": 100.0} | kw
    return EngineConfig(**kw)


def test_a_start_with_dy_at_eps_is_refused_naming_the_robots():
    with pytest.raises(ParameterError, match="robots 0 and 1"):
        run(_cfg(EPS_M))


@pytest.mark.parametrize("dy", [0.99 * EPS_M, 1.01 * EPS_M])
def test_just_either_side_of_eps_every_frame_ranks_alike_and_the_claims_agree(dy):
    res = run(_cfg(dy))
    firsts = {}
    for e in res.events:
        if e["event"] == "compute" and e["robot"] not in firsts:
            firsts[e["robot"]] = e["report"]["rank_sequence"]
    assert len(firsts) == 4 and len({tuple(v) for v in firsts.values()}) == 1
    on_one_line = dy <= EPS_M
    assert firsts[0][:2] == ([0, 1] if on_one_line else [1, 0])
    c = claims(res.events, res.config)
    assert c["initial_orders_agree"] and c["rank_order_violations"] == 0 and c["formed_at_end"]


def test_the_lateral_phase_keeps_y_exactly_through_the_frame_conversion():
    res = run(_cfg(0.5 * EPS_M, k=2, activations=4 * 2))
    phase, lateral = {}, []
    for e in res.events:
        if e["event"] == "compute":
            phase[e["robot"]] = e["report"]["values"]["phase"]
        elif e["event"] == "move_start" and phase[e["robot"]] == "lateral":
            lateral.append(e)
    assert len(lateral) >= 6
    assert all(e["from"][1] == e["to"][1] for e in lateral)  # bit for bit, with frames 100 m apart
