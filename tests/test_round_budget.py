"""The activation budget ends at a round's end in FSYNC and SSYNC (issue 18, item 7): a round is
atomic, so the last one is never cut and end-of-run figures see whole rounds."""

import pytest

from flock_mav.lcm import CrashFault, EngineConfig, run


def _looks_per_round(res):
    rounds = {}
    for e in res.events:
        if e["event"] == "look":
            rounds.setdefault(e["t"], set()).add(e["robot"])
    return rounds


def test_the_last_fsync_round_is_whole_when_the_budget_falls_inside_it():
    # 5 robots, one dead from the start: 4 Looks a round; 42 is not a multiple of 4
    res = run(EngineConfig(algorithm="ft", n=5, model="fsync", k=1, seed=2, activations=42,
                           crashes=(CrashFault(3, initial=True),)))
    rounds = _looks_per_round(res)
    assert all(seen == {0, 1, 2, 4} for seen in rounds.values())
    assert res.summary["activations"] == 44 == 4 * len(rounds)
    assert res.summary["activations_per_robot_min"] == res.summary["activations_per_robot_max"] == 11


@pytest.mark.parametrize("budget", [37, 40])
def test_ssync_ends_with_its_round_and_async_on_the_budget(budget):
    ss = run(EngineConfig(algorithm="ft", n=5, model="ssync", k=2, seed=4, activations=budget))
    last_t = max(_looks_per_round(ss))
    looks = [e for e in ss.events if e["event"] == "look"]
    assert looks[-1]["t"] == last_t and ss.summary["activations"] >= budget
    before = [e for e in looks if e["t"] < last_t]
    assert len(before) < budget  # only the last round's own Looks pass the budget
    asy = run(EngineConfig(algorithm="ft", n=5, model="async", k=2, seed=4, activations=budget))
    assert asy.summary["activations"] == budget
