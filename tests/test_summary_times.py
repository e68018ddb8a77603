"""The summary's times are mission times (0 at the handover), converted from review's record time exactly,
and a formation already within tolerance at the handover is said so (it printed a bare negative time)."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import pytest

from flock_mav.mission.run_cmd import evaluate
from flock_mav.mission.runner import RunState
from flock_mav.mission.spec import load_mission

MISSION = Path(__file__).resolve().parents[1] / "missions" / "ft-async-crash.toml"


def _reviewed(time_to_form: float, t_crash: float, sim_epoch_s: float) -> SimpleNamespace:
    metrics = {"start_t": 0.0,
               "formation": {"time_to_form": time_to_form, "max_target_error_final_m": 0.1,
                             "share_within_tolerance": 0.9,
                             "reform_after_crash": [{"robot": 4, "t_crash": t_crash, "reform_time": 41.0}]},
               "detection": {"all_within_bound": True, "mistakes_total": 0,
                             "per_crash": [{"robot": 4, "t_crash": t_crash, "all_correct_detect_after": 1.2,
                                            "worst_activations": 5}]}}
    return SimpleNamespace(metrics=metrics, record=SimpleNamespace(sim_epoch_s=sim_epoch_s), series={})


def test_times_are_mission_times_and_vehicles_are_named_by_sysid(tmp_path):
    m = load_mission(MISSION)
    state = RunState(tmp_path, handover_t_s=9.0)
    checks = evaluate(m, state, _reviewed(time_to_form=11.0, t_crash=48.98, sim_epoch_s=-0.02))
    form = checks["formation"]["value"]
    assert form["formed_at_mission_s"] == pytest.approx(2.02)  # 11.0 - (9.0 - 0.02)
    assert "formed_note" not in form
    crash = form["reform_after_crash"][0]
    assert crash["vehicle"] == "sysid 5 (index 4)" and crash["crash_at_mission_s"] == pytest.approx(40.0)
    det = next(r for r in checks["detection_within_bound"]["value"] if isinstance(r, dict))
    assert det["vehicle"] == "sysid 5 (index 4)" and det["crash_at_mission_s"] == pytest.approx(40.0)


def test_a_formation_within_tolerance_at_the_handover_is_explained(tmp_path):
    m = load_mission(MISSION)
    checks = evaluate(m, RunState(tmp_path, handover_t_s=9.0), _reviewed(7.5, 49.0, 0.0))
    form = checks["formation"]["value"]
    assert form["formed_at_mission_s"] == pytest.approx(-1.5)
    assert form["formed_note"].startswith("already within 3.5 m at the handover (first within 1.50 s before it")
