"""`flock-mav search` (issue 18): bounded exhaustive search over k-bounded SSYNC schedules."""

import json

import numpy as np

from flock_mav.cli import main
from flock_mav.search.cli import engine_start
from flock_mav.search.exhaustive import allowed_subsets, search


def test_the_k_bound_decides_which_subsets_may_look():
    counts = np.zeros((3, 3), dtype=np.int64)
    assert len(allowed_subsets(counts, 1)) == 7  # every non-empty subset at the start
    counts[1, 0] = counts[2, 0] = 1  # robot 0 has Looked once since 1 and 2 last did
    subsets = allowed_subsets(counts, 1)
    assert subsets and all(0 not in s for s in subsets)
    assert any(0 in s for s in allowed_subsets(counts, 2))


def test_exhaustive_at_n_3_no_false_suspicion_and_at_most_k_minus_1_unchanged_looks():
    start = engine_start("random", 3, 0)
    for k, depth in ((1, 5), (2, 4)):
        r = search("ft", start, k, depth)
        assert r.exhaustive and r.nodes > 10
        assert r.false_suspicions == 0
        assert r.worst_unchanged_looks == k - 1


def test_the_cli_writes_a_schedule_the_engine_replays_with_the_same_figure(tmp_path, capsys):
    out = tmp_path / "worst.jsonl"
    assert main(["search", "--n", "3", "--k", "2", "--depth", "3", "--out", str(out), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["exhaustive"] and res["worst_unchanged_looks"] == res["replayed_unchanged_looks"] == 1
    lines = out.read_text().splitlines()
    assert json.loads(lines[0])["search"]["k"] == 2 and len(lines) > 2
    assert main(["lcm", "--algorithm", "ft", "--model", "ssync", "--k", "2", "--n", "3", "--seed", "0",
                 "--replay", str(out), "--steps", "100", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["adversary"] == "replay"
