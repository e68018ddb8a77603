"""Assumption 1's early stops in every model (issue 18, item 5): `flock-mav lcm --stop-probability`,
and F_T's theorem runs (tests/test_ft_theorems.py) use them in SSYNC and FSYNC too."""

import json

import pytest

from flock_mav.cli import main
from flock_mav.lcm import EngineConfig, run


@pytest.mark.parametrize("model", ["ssync", "fsync"])
def test_the_cli_option_makes_moves_stop_early_in_synchronous_models(model, capsys):
    base = ["lcm", "--algorithm", "ft", "--model", model, "--n", "4", "--steps", "200", "--json"]
    assert main(base) == 0
    assert json.loads(capsys.readouterr().out)["early_stops"] == 0  # the default there: none
    assert main([*base, "--stop-probability", "0.5"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["early_stops"] > 40 and s["assumption1_violations"] == 0


def test_a_bad_probability_is_refused_naming_the_option(capsys):
    assert main(["lcm", "--stop-probability", "1.5"]) == 2
    assert "--stop-probability" in capsys.readouterr().err


def test_the_theorem_runs_stop_early_in_every_model():
    from test_ft_theorems import STOP_PROBABILITY

    assert STOP_PROBABILITY > 0
    res = run(EngineConfig(algorithm="ft", n=4, model="fsync", k=1, seed=0, activations=200,
                           stop_probability=STOP_PROBABILITY))
    assert res.summary["early_stops"] > 20
