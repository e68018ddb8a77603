"""`flock-mav search` (issue 18): k-bounded schedules searched in FSYNC, SSYNC and ASYNC for five figures."""

import json
from pathlib import Path

import numpy as np
import pytest

import flock_mav.lcm
from flock_mav.cli import main
from flock_mav.lcm.config import EngineConfig
from flock_mav.lcm.engine import run as run_engine
from flock_mav.metrics.ft_claims import claims
from flock_mav.search import replay as rp
from flock_mav.search.cli import FORMED, engine_offsets, engine_start
from flock_mav.search.exhaustive import search, tracker_for
from flock_mav.search.guided import beam_search
from flock_mav.search.model import Spec, allowed_subsets, apply, choices, initial_state, told_params


def spec(model="ssync", k=1, n=3, layout="random", seed=0, told=None, **kw):
    params = told_params("ft", k, model, told)
    return Spec("ft", params, model, k, engine_start(layout, n, seed, params.d_m), engine_offsets(n, seed), **kw)


def test_the_k_bound_decides_which_subsets_may_look():
    counts = np.zeros((3, 3), dtype=np.int64)
    assert len(allowed_subsets(counts, 1)) == 7  # every non-empty subset at the start
    counts[1, 0] = counts[2, 0] = 1  # robot 0 has Looked once since 1 and 2 last did
    subsets = allowed_subsets(counts, 1)
    assert subsets and all(0 not in s for s in subsets)
    assert any(0 in s for s in allowed_subsets(counts, 2))
    assert any(0 in s for s in allowed_subsets(counts, 1, live=[0, 2])) is False
    assert any(0 in s for s in allowed_subsets(counts, 1, live=[0]))  # crashed robots bound nobody


def test_async_choices_are_looks_the_k_bound_allows_and_moves_of_robots_that_looked():
    sp = spec("async", k=1, durations=(0, 2), stops=True)
    s = initial_state(sp, tracker_for(sp, "unchanged"))
    assert choices(sp, s) == [("look", 0), ("look", 1), ("look", 2)]
    s = apply(sp, s, ("look", 0))
    assert ("look", 0) not in choices(sp, s)  # 0 looked, 1 and 2 not since: k = 1
    assert {c for c in choices(sp, s) if c[0] == "move"} == {("move", 0, f, d) for f in (1.0, 0.0) for d in (0, 2)}
    s = apply(sp, s, ("move", 0, 0.0, 2))  # stopped at delta, lasting two ticks
    s = apply(sp, s, ("look", 1))  # sees 0 mid-move
    seen = s.held[1][0].points + sp.offsets[1]
    assert not any(np.allclose(p, sp.start[0]) or np.allclose(p, s.end[0]) for p in seen)
    assert float(np.hypot(*(s.end[0] - sp.start[0]))) == pytest.approx(1e-3)


def test_fsync_is_one_schedule():
    r = search(spec("fsync"), "unchanged", 5)
    assert r.exhaustive and r.nodes == 6 and r.worst == 0


def test_ssync_exhaustive_no_false_suspicion_and_at_most_k_minus_1_unchanged_looks():
    for k, depth in ((1, 5), (2, 4)):
        r = search(spec("ssync", k), "unchanged", depth)
        assert r.exhaustive and r.nodes > 10
        assert r.false_suspicions == 0
        assert r.worst == k - 1


def test_async_exhaustive_a_live_robot_unchanged_2k_minus_1_times_no_false_suspicion():
    r = search(spec("async", 1, durations=(0,)), "unchanged", 8)
    assert r.exhaustive and r.false_suspicions == 0
    assert r.worst == 1  # 2k - 1: one below the sound ASYNC threshold 2k, above the thesis's k


def test_the_search_finds_the_thesis_threshold_false_suspicion_in_async():
    r = search(spec("async", 1, durations=(0,), told={"detector": "thesis"}), "unchanged", 7)
    assert r.exhaustive and r.false_suspicions > 0
    assert r.first_false_suspicion is not None and len(r.first_false_suspicion.choices) <= 7


def test_the_search_finds_that_robots_told_too_small_a_k_suspect_a_correct_robot():
    assert search(spec("ssync", 2), "unchanged", 3).false_suspicions == 0
    r = search(spec("ssync", 2, told={"k": 1}), "unchanged", 3)
    assert r.false_suspicions > 0 and r.worst == 1


def test_beam_finds_detection_latency_2k_plus_1_in_async_and_replays_it(tmp_path):
    sp = spec("async", 1, n=4, durations=(0, 2), crashes=1, crash_robots=(3,))
    r = beam_search(sp, "latency", 20, width=32, restarts=1, seed=0, max_nodes=8000)
    assert r.false_suspicions == 0
    assert r.worst == 3  # 2k + 1: tight, and not exceeded
    too_slow = beam_search(spec("async", 1, n=4, durations=(0,), crashes=1, crash_robots=(3,), told={"k": 2}),
                           "latency", 36, width=32, restarts=1, seed=0, max_nodes=20000)
    assert too_slow.worst == 5  # robots told k = 2 wait for 2k + 1 = 5 Looks: the search sees it
    path = tmp_path / "latency.jsonl"
    meta = {"algorithm": "ft", "model": "async", "k": 1, "n": 4, "seed": 0, "layout": "random",
            "start": sp.start.tolist(), "frame_offset_m": 100.0, "delta_m": sp.delta_m,
            "params": rp.params_dict(sp.params), "figure": "latency", "worst": r.worst}
    rp.write(path, r.worst_state, meta)
    head, events, crashes = rp.read(path)
    assert crashes and crashes[0].robot == 3
    cfg = rp.engine_config(head, sp.params, events, crashes)
    tracker, result = rp.replay(cfg, "latency")
    assert tracker.shown() == 3 and result.summary["realized_k"] <= 1
    assert claims(result.events, cfg)["detection_worst_latency"] == 3  # metrics/ft_claims counts it alike


def test_closest_approach_of_the_search_is_the_engines_continuous_time_figure():
    sp = spec("async", 1, durations=(2,), stops=True)
    r = search(sp, "closest", 6)
    s = r.worst_state
    cfg = EngineConfig(algorithm="ft", params=sp.params, n=3, model="async", k=1, seed=0, start=sp.start,
                       schedule=s.events, activations=sum(e.kind == "look" for e in s.events))
    assert any(e.t_end > e.t for e in s.events if e.kind == "move")  # moves that last, seen mid-move
    assert run_engine(cfg).summary["min_separation_m"] == pytest.approx(r.worst, abs=1e-9)
    assert r.worst < float(np.min(np.hypot(*(sp.start[[0, 0, 1]] - sp.start[[1, 2, 2]]).T)))


def test_reform_figure_agrees_with_ft_claims_time_to_reform():
    sp = spec("fsync", 1, n=4, layout=FORMED, crashes=1)
    s = initial_state(sp, tracker_for(sp, "reform"))
    every = (0, 1, 2, 3)
    s = apply(sp, apply(sp, s, ("round", every, (1.0,) * 4)), ("crash", 3))
    for _ in range(12):
        s = apply(sp, s, ("round", (0, 1, 2), (1.0,) * 3))
    assert s.tracker.shown() > 3  # Looks before the three re-form
    cfg = EngineConfig(algorithm="ft", params=sp.params, n=4, model="fsync", k=1, seed=0, start=sp.start,
                       schedule=s.events, crashes=s.crash_faults, activations=sum(e.kind == "look" for e in s.events))
    c = claims(run_engine(cfg).events, cfg)
    assert c["formed_at_end"] and c["time_to_reform"] == [s.tracker.shown() + 1]
    r = search(sp, "reform", 6)
    assert r.exhaustive and r.worst >= 12  # the crash late: not re-formed for every Look after it


def test_the_cli_writes_a_schedule_the_engine_replays_with_the_same_figure(tmp_path, capsys):
    out = tmp_path / "worst.jsonl"
    assert main(["search", "--n", "3", "--k", "2", "--depth", "3", "--out", str(out), "--random", "4", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["exhaustive"] and res["worst"] == res["replayed"] == 1 and res["replay_matches"]
    lines = out.read_text().splitlines()
    assert res["random"]["runs"] == 4 and res["random"]["looks"] == 3 * 3  # 3 rounds of 3 robots at most
    assert res["random"]["false_suspicions"] == 0 and res["random"]["worst"] <= 1
    assert json.loads(lines[0])["search"]["k"] == 2 and len(lines) > 2
    assert main(res["lcm_command"].split()[1:] + ["--json"]) == 0
    assert json.loads(capsys.readouterr().out)["adversary"] == "replay"
    assert main(["search", "--replay", str(out), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["replayed"] == 1


def test_the_cli_d_distance_from_a_formed_start_in_async(tmp_path, capsys):
    out = tmp_path / "d.jsonl"
    assert main(["search", "--model", "async", "--figure", "d-distance", "--layout", "formed", "--depth", "6",
                 "--durations", "0", "--out", str(out), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["replay_matches"] and res["worst"] > 0 and res["lcm_command"] is None
    assert main(["search", "--replay", str(out), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["replay_matches"]


def test_the_searched_thesis_detector_counterexample_replays(capsys):
    path = Path(flock_mav.lcm.__file__).parent / "counterexamples" / "search-ft-async-thesis-detector-k1.jsonl"
    assert main(["search", "--replay", str(path), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["replayed_false_suspicions"] >= 1 and res["replayed_realized_k"] <= 1
    head, events, crashes = rp.read(path)
    assert len(events) == 7  # shorter than the hand-written one of docs/thesis-notes.md 4.1
    sound = told_params("ft", 1, "async")  # the default detector: threshold 2k
    tracker, _ = rp.replay(rp.engine_config(head, sound, events, crashes), "unchanged")
    assert tracker.false_suspicions == 0


def test_the_cli_names_a_bad_replay_file_or_out_path_instead_of_a_traceback(tmp_path, capsys):
    garbled = tmp_path / "garbled.jsonl"
    garbled.write_text("not json\n")
    headless = tmp_path / "headless.jsonl"
    headless.write_text(json.dumps({"search": {"algorithm": "ft"}}) + "\n")  # a header without the rest
    for path in (tmp_path / "missing.jsonl", garbled, headless):
        assert main(["search", "--replay", str(path)]) == 2
        err = capsys.readouterr().err
        assert "--replay" in err and str(path) in err and "Traceback" not in err
    out = tmp_path / "no-such-folder" / "worst.jsonl"
    assert main(["search", "--n", "3", "--depth", "2", "--out", str(out)]) == 2  # said before searching
    assert "--out" in capsys.readouterr().err and not out.parent.exists()



def test_a_crash_robot_that_does_not_exist_is_refused(capsys):
    for robot in ("9", "-1"):
        assert main(["search", "--n", "4", "--figure", "latency", "--crash-robot", robot, "--depth", "2"]) == 2
        assert "crash" in capsys.readouterr().err
    with pytest.raises(ValueError, match="crash_robots"):
        spec(n=4, crashes=1, crash_robots=(4,))


def test_no_detection_within_the_depth_is_said_and_no_empty_schedule_is_written(tmp_path, capsys):
    out = tmp_path / "worst.jsonl"
    argv = ["search", "--model", "async", "--figure", "latency", "--n", "4", "--k", "2", "--depth", "3"]
    assert main([*argv, "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "no crash is detected within 3 decisions" in text and "worst latency: 0" not in text
    assert "nothing written" in text and not out.exists()
    assert main([*argv, "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["worst_choices"] == []


def test_the_text_names_the_scope_once_and_the_decisions_in_words(capsys):
    assert main(["search", "--model", "ssync", "--figure", "latency", "--n", "4", "--k", "1", "--depth", "4"]) == 0
    text = capsys.readouterr().out
    assert "exhaustive, exhaustive" not in text and "exhaustive: every schedule" in text
    assert "worst latency: 2" in text  # Lemma 2's k + 1 is reached by depth 4
    decisions = next(line for line in text.splitlines() if line.startswith("worst schedule's decisions: "))
    assert "(" not in decisions and "crash " in decisions and "round " in decisions


@pytest.mark.parametrize(("option", "value"), [("--seed", "-1"), ("--random", "-1"), ("--width", "0"),
                                               ("--durations", "-1"), ("--k", "0"), ("--depth", "0")])
def test_a_bad_option_is_one_error_line_naming_it(option, value, capsys):
    assert main(["search", "--depth", "2", "--method", "beam", option, value]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and option in err[0] and "Traceback" not in err[0]


def test_a_crash_figure_at_n_3_names_the_option_and_the_bound(capsys):
    assert main(["search", "--figure", "latency", "--n", "3"]) == 2
    err = capsys.readouterr().err
    assert "--n" in err and "n - 3" in err


def test_progress_is_reported_at_most_once_a_second(capsys, monkeypatch):
    from flock_mav.search import cli

    clock = iter([0.0, 0.5, 1.2, 1.3, 2.4, 2.5])
    monkeypatch.setattr(cli.time, "monotonic", lambda: next(clock))
    p = cli.Progress(1000)
    for nodes in (256, 512, 768, 1024):
        p(nodes)
    p.done(1100)
    lines = capsys.readouterr().err.splitlines()
    assert [line.split()[1] for line in lines] == ["512", "1024", "done,"]
