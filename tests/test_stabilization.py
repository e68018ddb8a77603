"""Chapter 6: Definition 20 as a trace predicate, and the chapter's (im)possibility claims, each
backed by seeded runs or by a shipped, replayable counterexample."""

import dataclasses

import numpy as np
import pytest

from flock_mav.algorithms.fr import FRParams
from flock_mav.cli import main
from flock_mav.lcm import EngineConfig, run
from flock_mav.lcm.stabilization import ROWS, corruption_config, judge, load_counterexample
from flock_mav.metrics.rotation import d_distance
from flock_mav.metrics.stabilization import formation_check, stabilization


def _events(reports_by_round, positions, gst=1.0):
    """A synthetic SSYNC trace: round t has every robot Look then compute with the given report."""
    n = len(positions)
    ev = [{"event": "header", "config": {"n": n, "corruptions": [{"gst_t": gst}]}}]
    for t, reports in enumerate(reports_by_round):
        for r in range(n):
            ev.append({"event": "look", "t": float(t), "robot": r, "positions": positions.tolist()})
        for r in range(n):
            ev.append({"event": "compute", "t": float(t), "robot": r, "report": reports[r]})
    return ev


def test_predicate_needs_one_leader_one_correct_set_and_the_formation():
    pos = np.array([[0.0, 0.0], [1.0, 0.0], [0.5, -0.8]])
    ok = {"leader": 0, "rank_sequence": [0, 1, 2]}
    split = {"leader": 1, "rank_sequence": [1, 0, 2]}
    formed = formation_check("fr", FRParams(d_m=1.0, xi_m=0.5))
    rounds = [[split, ok, ok]] * 4 + [[ok, ok, ok]] * 6
    st = stabilization(_events(rounds, pos), formed, hold=10)
    # reports of round t are used from round t + 1 on; round 4 is the first with a single leader
    assert st.stabilized and st.stabilized_t == 5.0 and st.failing["leader"] == 4
    wrong_set = {"leader": 0, "rank_sequence": [0, 1]}
    st = stabilization(_events([[wrong_set, ok, ok]] * 10, pos), formed, hold=3)
    assert not st.stabilized and st.failing["correct_set"] == 8  # t = 1 has no post-GST report yet
    far = pos * 3
    st = stabilization(_events([[ok, ok, ok]] * 10, far), formed, hold=3)
    assert not st.stabilized and st.failing["formation"] == 8 and d_distance(far, 0, 1.0) > 0.5


def test_lemma_20_ft_mc_self_stabilizes_in_ssync():
    results = [judge(corruption_config("ft", "ssync", seed, rounds=300)) for seed in range(4)]  # cases 1-4
    assert all(r.stabilized for r in results), [r.as_dict() for r in results]
    assert all(r.legitimate_at_end for r in results)


def test_ft_mc_in_async_stabilizes_in_our_runs_although_6_3_3_says_it_cannot():
    """The thesis argues (no proof, no example) that observations of moving robots keep F_T^MC's
    ranks inconsistent in CORDA. F_T's ranks are recomputed from y at every activation and its
    zones keep the y order (Lemma 7), so once memories are clean after t_GST nothing remembers the
    corruption. We found no run that stays illegitimate (docs/rotation-and-corruption.md)."""
    results = [judge(corruption_config("ft", "async", seed, rounds=300)) for seed in (1, 2)]
    assert all(r.stabilized for r in results), [r.as_dict() for r in results]


@pytest.mark.parametrize("case", [2, 3, 4])
def test_lemma_21_fr_mc_stabilizes_in_fsync_for_cases_2_to_4(case):
    st = judge(corruption_config("fr-mc", "fsync", case, case=case, rounds=150))
    assert st.stabilized, st.as_dict()


def test_lemma_21_fails_for_case_1_leader_split_while_the_polygon_holds():
    cfg, note = load_counterexample("fr-mc-fsync-case1")
    assert cfg.model == "fsync" and cfg.corruptions[0].case == 1 and "Lemma 21" in note
    res = run(cfg)
    st = stabilization(res.events, formation_check("fr-mc", cfg.params), hold=240)
    assert not st.stabilized and not st.legitimate_at_end
    assert st.failing["leader"] == st.checks  # (1) fails at every check after t_GST
    last = {e["robot"]: e["report"] for e in res.events if e["event"] == "compute"}
    assert len({r["leader"] for r in last.values()}) > 1
    order = [last[0]["leader"]] + [r for r in range(cfg.n) if r != last[0]["leader"]]
    assert d_distance(res.positions[order], 0, cfg.params.d_m) <= cfg.params.xi_m  # the polygon holds


def test_6_4_2_fr_mc_cannot_self_stabilize_in_ssync_fast_resets_slow_keeps_other_leader():
    cfg, note = load_counterexample("fr-mc-ssync")
    res = run(cfg)
    assert res.summary["k_respected"] and res.summary["adversary"] == "replay"
    st = stabilization(res.events, formation_check("fr-mc", cfg.params), hold=240)
    assert not st.stabilized and not st.legitimate_at_end
    resets = {}  # each robot's first re-ranking after t_GST: Reset + Assign_Rank, or Assign_Rank (N_act <= k)
    gst = cfg.corruptions[0].gst_t
    for e in res.events:
        values = e["report"]["values"] if e["event"] == "compute" else {}
        if ("trigger" in values or values.get("tracking") == "assign") and e["t"] >= gst:
            resets.setdefault(e["robot"], (e["t"], e["report"]["leader"]))
    assert resets[1][0] > max(t for r, (t, _) in resets.items() if r != 1)  # robot 1 resets last...
    assert resets[1][1] == 5 and {lead for r, (_, lead) in resets.items() if r != 1} == {0}  # ...ranking 5 first
    last = {e["robot"]: e["report"]["leader"] for e in res.events if e["event"] == "compute"}
    assert last[1] == 5 and {last[r] for r in range(cfg.n) if r != 1} == {0}  # and it never heals


def _fsync_random_start(reading, grace):
    res = run(EngineConfig(algorithm="fr-mc", params=FRParams(k=1, reset_reading=reading, reset_grace=grace,
                                                              motion="hold"),
                           n=5, model="fsync", k=1, seed=3, layout="random", activations=5 * 150))
    computes = [e["report"] for e in res.events if e["event"] == "compute"]
    lead = computes[-1]["leader"]
    order = [lead] + [r for r in range(5) if r != lead]
    return [c["values"]["phase"] for c in computes[-25:]], d_distance(res.positions[order], 0, 1.0)


def test_algorithm_12_thesis_reading_forms_without_a_grace_period():
    """Algorithm 12 is the rank step: after Reset and Assign_Rank the robot makes its leader or
    follower move in the same activation; the robots form (FSYNC, random start, line 8 as printed)."""
    assert FRParams().reset_reading == "thesis" and not FRParams().grace_after_reset
    phases, d = _fsync_random_start("thesis", None)
    assert "reset" not in phases and set(phases) <= {"leader", "follower"} and d <= 0.01


def test_algorithm_12_spread_reading_resets_forever_without_its_grace_period():
    """Our first reading (the activation's Move is Reset's): line 8 fires at every activation on the
    configuration Reset leaves, and the robots never form unless the grace period is on."""
    assert FRParams(reset_reading="spread").grace_after_reset
    phases, d = _fsync_random_start("spread", False)
    assert set(phases) == {"reset"} and d > 1.0
    phases, d = _fsync_random_start("spread", None)
    assert "reset" not in phases and d <= 0.5


def test_stabilization_table_command(capsys):
    assert {(r.algorithm, r.model) for r in ROWS} == {("ft", "ssync"), ("ft", "async"), ("fr", "fsync"),
                                                       ("fr", "ssync"), ("fr-mc", "fsync"), ("fr-mc", "ssync")}
    assert main(["stabilization-table", "--replay", "fr-mc-fsync-case1"]) == 0
    assert "stabilized=False" in capsys.readouterr().out
    assert main(["stabilization-table", "--row", "fr-mc/nowhere"]) == 2


def test_counterexample_files_replay_what_they_were_built_from():
    from flock_mav.lcm.stabilization import counterexample_configs

    built, _ = counterexample_configs()["fr-mc-fsync-case1"]
    shipped, _ = load_counterexample("fr-mc-fsync-case1")
    a, b = run(dataclasses.replace(built, activations=300)), run(dataclasses.replace(shipped, activations=300))
    assert np.array_equal(a.positions, b.positions)


def test_algorithm_12_heals_a_table_that_plain_f_r_keeps_mixed():
    """SSYNC, case 2, seed 1: after the corruption plain F_R keeps persisting its corrupted tables
    and the robots keep different leaders; Algorithm 12 sees a table that does not match and resets."""
    plain = judge(corruption_config("fr", "ssync", 1, rounds=200))
    with_reset = judge(corruption_config("fr-mc", "ssync", 1, rounds=200))
    assert corruption_config("fr", "ssync", 1).corruptions[0].case == 2
    assert not plain.stabilized and plain.failing["leader"] > 0
    assert with_reset.stabilized


def test_f_r_without_reset_keeps_the_case_1_split_too():
    cfg, note = load_counterexample("fr-fsync-case1")
    assert cfg.algorithm == "fr" and "Algorithm 12" in note
    st = judge(cfg)
    assert not st.stabilized and st.failing["leader"] == st.checks


def test_lemma_21_fails_for_case_4_once_corruption_reaches_n_act_and_the_table():
    """FSYNC, case 4 on every robot: robots re-rank at different rounds while the polygon turns;
    from t_GST on robot 0 names robot 5 as leader and the others robot 0, for the whole run."""
    cfg, note = load_counterexample("fr-mc-fsync-case4")
    assert cfg.model == "fsync" and cfg.corruptions[0].case == 4 and "Lemma 21" in note
    res = run(cfg)
    st = stabilization(res.events, formation_check("fr-mc", cfg.params), hold=240)
    assert not st.stabilized and st.failing["leader"] == st.checks and st.failing["formation"] == 0
    gst = cfg.corruptions[0].gst_t
    leaders = {}
    for e in res.events:
        if e["event"] == "compute" and e["t"] >= gst:
            leaders.setdefault(e["robot"], set()).add(e["report"]["leader"])
    assert leaders[0] == {5} and all(leaders[r] == {0} for r in range(1, cfg.n))
