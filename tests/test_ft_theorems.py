"""Thesis chapter 4's theorems, measured on engine traces of F_T (flock_mav.metrics.ft_claims).

Runs cover ASYNC with k = 1, 2, 3 under every adversary, SSYNC and FSYNC, n from 3 to 12, from 0
to n-3 crashes at seeded random times, the leader's crash included. In SSYNC and FSYNC the sound
threshold is the thesis's own (k), so those runs check Algorithm 1 and Lemma 2 as printed.
FT_SWEEP_SEEDS=N runs every scenario with N seeds (default 1, sized for the 2-core CI).
"""

import functools
import os

import numpy as np
import pytest

from flock_mav.algorithms.ft import FTParams
from flock_mav.algorithms.ft.ranking import rank_order
from flock_mav.lcm import CrashFault, EngineConfig, run
from flock_mav.lcm.layouts import make_layout
from flock_mav.metrics.ft_claims import claims

SEEDS = range(int(os.environ.get("FT_SWEEP_SEEDS", "1")))
STOP_PROBABILITY = 0.3
"""Assumption 1's early stops in every model, not only ASYNC's default (issue 18, item 5)."""

# (model, k, adversary, n, crashes)
SCENARIOS = [
    ("async", 1, "random", 3, 0),
    ("async", 1, "slow:1", 5, 2),
    ("async", 1, "pair:0,2", 7, 3),
    ("async", 1, "burst", 9, 4),
    ("async", 1, "long-compute", 12, 9),
    ("async", 2, "random", 12, 5),
    ("async", 2, "slow:2", 4, 1),
    ("async", 2, "pair:1,3", 6, 3),
    ("async", 2, "burst", 8, 5),
    ("async", 2, "long-compute", 5, 2),
    ("async", 3, "random", 6, 2),
    ("async", 3, "slow:0", 10, 7),
    ("async", 3, "pair:0,1", 3, 0),
    ("async", 3, "burst", 7, 4),
    ("async", 3, "long-compute", 8, 3),
    ("ssync", 1, "random", 10, 7),
    ("ssync", 1, "slow:1", 6, 3),
    ("ssync", 1, "burst", 4, 1),
    ("ssync", 2, "random", 7, 4),
    ("ssync", 2, "slow:0", 12, 6),
    ("ssync", 2, "burst", 5, 2),
    ("ssync", 3, "random", 5, 2),
    ("ssync", 3, "slow:2", 8, 5),
    ("ssync", 3, "burst", 11, 8),
    ("fsync", 1, "random", 9, 6),
    ("fsync", 1, "random", 3, 0),
]
CASES = [(*s, seed) for s in SCENARIOS for seed in SEEDS]


def _ids(case):
    model, k, adv, n, crashes, seed = case
    return f"{model}-k{k}-{adv}-n{n}-c{crashes}-s{seed}"


def crash_plan(n: int, crashes: int, activations: int, seed: int, layout: str = "random") -> tuple:
    """`crashes` robots at seeded activations in the first half of the run; the leader is one."""
    rng = np.random.default_rng(seed + 7919 * n)
    if not crashes:
        return ()
    start = make_layout(layout, n, 1.0, np.random.default_rng(np.random.SeedSequence(seed).spawn(4)[2]))
    leader = int(rank_order(start)[0])
    robots = [leader, *[int(r) for r in rng.permutation(n) if r != leader][: crashes - 1]]
    initial = robots[-1] if crashes > 1 else None  # one of them is dead from the start
    return tuple(CrashFault(r, initial=True) if r == initial
                 else CrashFault(r, at_activation=int(rng.integers(1, activations // 2))) for r in robots)


@functools.cache
def measured(model, k, adv, n, crashes, seed):
    activations = 150 * n
    cfg = EngineConfig(algorithm="ft", params=FTParams(k=k, model=model), n=n, model=model, k=k, seed=seed,
                       activations=activations, adversary=adv, crashes=crash_plan(n, crashes, activations, seed),
                       stop_probability=STOP_PROBABILITY)
    res = run(cfg)
    return res.summary, claims(res.events, res.config)


@pytest.mark.parametrize("case", CASES, ids=_ids)
def test_theorems_1_2_perfect_failure_detection(case):
    summary, c = measured(*case)
    model, k, _adv, n, crashes, _seed = case
    assert summary["k_respected"]
    assert c["false_suspicions"] == 0, c["false_suspicion_first"]  # Theorem 2: zero, not rare
    assert c["suspected_unmatched"] == 0
    # Theorem 1: every crash suspected by every correct robot, for good, within the bound
    assert c["detections"] == crashes * (n - crashes)
    assert c["detections_missed"] == c["detections_pending"] == c["suspicion_lapses"] == 0
    if crashes:
        assert 1 <= c["detection_worst_latency"] <= c["detection_bound_threshold"]
        if model != "async":
            assert c["detection_bound_threshold"] == c["detection_bound_lemma2"] == k + 1  # Lemma 2 as printed


@pytest.mark.parametrize("case", CASES, ids=_ids)
def test_theorems_3_4_agreed_ranking(case):
    _summary, c = measured(*case)
    assert c["rank_checked"] > 0
    assert c["rank_order_violations"] == 0, c["rank_order_violation_first"]
    assert c["rank_disagreements_settled"] == 0
    assert c["leader_disagreements_settled"] == 0


@pytest.mark.parametrize("case", CASES, ids=_ids)
def test_theorem_5_no_collision(case):
    summary, c = measured(*case)
    assert summary["collisions"] == 0
    assert summary["min_separation_m"] > 0
    if case[4]:
        assert c["min_distance_to_crashed_m"] >= FTParams().clearance_m * (1 - 1e-9)


@pytest.mark.parametrize("case", CASES, ids=_ids)
def test_lemma_6_assumption_3_is_maintained(case):
    summary, c = measured(*case)
    assert summary["zero_moves"] == 0 and c["zero_moves"] == 0
    assert c["assumption3_own_violations"] == 0, c["assumption3_violation_first"]
    assert c["assumption3_other_violations"] == 0, c["assumption3_violation_first"]


# -- Lemma 9 / Theorem 6: forming, holding while the leader flies its path, re-forming -----------

PATH = ((6.0, -0.2),)  # far east, not reached in the run: the leader keeps flying
# (model, k, adversary, n, crash robots at activation, activations): crashes after forming
FORMING = [
    ("async", 1, "random", 3, (), 2100),
    ("async", 2, "slow:2", 5, ((0, 900),), 3500),  # robot 0 is the leader of the polygon layout
    ("async", 3, "pair:1,3", 6, ((2, 2500),), 6000),
    ("ssync", 2, "burst", 7, ((0, 2000), (4, 3300)), 5600),
    ("fsync", 1, "random", 9, ((5, 1500),), 5400),
    ("async", 1, "long-compute", 12, (), 6000),
]


@functools.cache
def formed(model, k, adv, n, crash_at, activations):
    crashes = tuple(CrashFault(r, at_activation=a) for r, a in crash_at)
    cfg = EngineConfig(algorithm="ft", params=FTParams(k=k, model=model), n=n, model=model, k=k, seed=n,
                       activations=activations, adversary=adv, layout="polygon", path=PATH, crashes=crashes)
    res = run(cfg)
    return res.summary, claims(res.events, res.config)


@pytest.mark.parametrize("case", FORMING, ids=lambda c: f"{c[0]}-k{c[1]}-{c[2]}-n{c[3]}-c{len(c[4])}")
def test_lemma_9_theorem_6_form_hold_and_reform(case):
    summary, c = formed(*case)
    crash_at = case[4]
    assert c["time_to_form"] is not None
    first_crash = min((a for _, a in crash_at), default=summary["activations"])
    assert c["time_to_form"] < first_crash  # formed before any crash
    assert len(c["time_to_reform"]) == len(crash_at)
    assert all(t is not None for t in c["time_to_reform"])  # re-formed after every crash
    assert c["formed_at_end"]
    # held for the last part of the run while the leader flew further than the eps_r band is wide
    assert c["held_activations"] >= 1000
    assert c["leader_span_held_m"] > 2 * FTParams().eps_r_m
    assert summary["collisions"] == 0 and c["false_suspicions"] == 0
    assert c["rank_disagreements_settled"] == 0 and c["assumption3_own_violations"] == 0
