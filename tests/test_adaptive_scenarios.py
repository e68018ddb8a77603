"""Chapter 7's simulations in the real engine, over seeds: what holds, and what the thesis claims
that does not (docs/adaptive.md has the numbers, docs/thesis-notes.md the reasons)."""

from __future__ import annotations

import pytest

from flock_mav.cli import main
from flock_mav.lcm import scenarios
from flock_mav.lcm.flocking_summary import SETTLE_TOL_M, run_scenario
from flock_mav.metrics import flocking as fm

SIM1_SEEDS = range(8)
SIM2_SEEDS = range(5)


@pytest.fixture(scope="module")
def sim1_runs():
    return [run_scenario("ch7-sim1", "adaptive", seed) for seed in SIM1_SEEDS]


@pytest.fixture(scope="module")
def sim2_runs():
    return [run_scenario("ch7-sim2", "adaptive", seed) for seed in SIM2_SEEDS]


def test_sim1_flock_settles_into_one_rigid_group(sim1_runs):
    # Measured: every seed's shape stops changing (each robot moves F within 1 mm per round) within
    # the 200 rounds, as one connected group moving along F, with no two robots ever meeting.
    assert SETTLE_TOL_M == 1e-3
    for summary, frames in sim1_runs:
        assert fm.group_count(frames[0], scenarios.SENSING_RANGE_M) == 1
        assert summary["shape_settled_round"] is not None and summary["shape_settled_round"] <= 150
        assert summary["groups"] == 1 and summary["polarization"] > 0.9999
        assert summary["robot_collisions"] == 0 and summary["min_robot_distance_m"] > 0.1
        assert summary["progress_m"] == pytest.approx(0.1 * summary["rounds"], rel=0.05)


def test_sim1_neighbour_distances_do_not_converge_to_d(sim1_runs):
    # Lemma 22 case (3) claims they do. With Equation 1's neighbours (all within r = 2.0 m) the
    # settled shapes are force balances: pairs closer than d offset pairs between d and r.
    for summary, _ in sim1_runs:
        assert summary["distance_error_max_m"] > 0.5
        assert summary["pairs_at_d_share"] < 0.5


def test_sim2_no_collision_of_either_kind(sim2_runs):
    for summary, _ in sim2_runs:
        assert summary["robot_collisions"] == 0 and summary["min_robot_distance_m"] > 0
        assert summary["obstacle_collisions"] == 0 and summary["min_obstacle_clearance_m"] > 1.0


def test_sim2_obstacles_split_the_flock_as_section_7_4_reports(sim2_runs):
    # One connected group at the start, several at the end of every seed: the split is measured.
    for summary, frames in sim2_runs:
        assert fm.group_count(frames[0], scenarios.SENSING_RANGE_M) == 1
        assert summary["groups"] >= 2 and summary["largest_group_share"] < 0.8


@pytest.mark.parametrize(("model", "rounds"), [("ssync", 60), ("async", 250)])
def test_obstacle_safety_does_not_need_synchrony(model, rounds):
    # d_t <= d_min protects against static obstacles whatever the scheduler does (SSYNC: shorter,
    # to keep the suite fast; the flock is inside the margin l = 1.6 m of a disc within it).
    summary, _ = run_scenario("ch7-sim2", "adaptive", 0, model=model, rounds=rounds)
    assert summary["obstacle_collisions"] == 0 and 1.0 < summary["min_obstacle_clearance_m"] < 1.6


def test_cli_runs_a_scenario_and_draws_it(tmp_path, capsys):
    png = tmp_path / "sim1.png"
    assert main(["lcm", "--algorithm", "adaptive", "--scenario", "ch7-sim1", "--model", "fsync",
                 "--plot", str(png)]) == 0
    out = capsys.readouterr().out
    assert "distance_error_max_m" in out and "activations      4000" in out
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cli_names_a_bad_scenario_and_an_algorithm_without_scenario_params(capsys):
    assert main(["lcm", "--algorithm", "adaptive", "--scenario", "ch9"]) == 2
    assert "scenario" in capsys.readouterr().err
    assert main(["lcm", "--algorithm", "move-right", "--scenario", "ch7-sim1"]) == 2
    assert "algorithm" in capsys.readouterr().err


def test_comparison_table_prints_one_row_per_algorithm(capsys):
    assert main(["flocking-table", "--scenario", "ch7-sim1", "--seeds", "1", "--algorithm", "reynolds",
                 "--algorithm", "olfati-saber"]) == 0
    rows = [line for line in capsys.readouterr().out.splitlines() if line.startswith("| ")]
    assert [r.split("|")[1].strip() for r in rows] == ["algorithm", "reynolds", "olfati-saber"]
