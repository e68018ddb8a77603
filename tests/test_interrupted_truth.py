"""An interrupted run tells the truth: summary.json lists only the faults that happened, a criterion whose
event had not happened is "not judged" with its reason, and the report agrees with the runner."""

from __future__ import annotations

import json
import signal
from pathlib import Path
from types import SimpleNamespace

import pytest
from mission_proc import RunProc, write_mission

from flock_mav.mission.run_cmd import NOT_JUDGED, evaluate, format_summary, summary_document
from flock_mav.mission.runner import RunState
from flock_mav.mission.spec import load_mission
from flock_mav.review.record import Crash, RunRecord
from flock_mav.review.verdict import verdict

MISSIONS = Path(__file__).resolve().parents[1] / "missions"


def _reviewed(detection: dict, accurate_from: float | None = None) -> SimpleNamespace:
    metrics = {"detection": {**detection, "agreement": {"accurate_from": accurate_from}}}
    return SimpleNamespace(metrics=metrics, record=SimpleNamespace(sim_epoch_s=0.0), series={})


def _crash_rec(vehicle: int, at_s: float) -> dict:
    return {"kind": "crash", "vehicle": vehicle, "at_s": at_s, "sim_t_s": 10.0 + at_s, "by": "simulator"}


def test_stabilized_is_not_judged_before_the_corruption_window_started(tmp_path):
    m = load_mission(MISSIONS / "memory-corruption.toml")
    state = RunState(tmp_path, handover_t_s=10.0, interrupted="SIGTERM", ended_mission_t_s=10.2,
                     faults_not_reached=[{"kind": "corrupt", "vehicle": None, "at_s": 20}, _crash_rec(3, 60)])
    checks = evaluate(m, state, _reviewed({"per_crash": [], "all_within_bound": True}, accurate_from=8.84))
    stab = checks["stabilized"]
    assert stab["ok"] is None and stab["value"].startswith(NOT_JUDGED)
    assert "had not started" in stab["value"] and "mission t = 10.2 s" in stab["value"]
    det = checks["detection_within_bound"]
    assert det["ok"] is None and det["value"][0] == f"{NOT_JUDGED}0 of 1 crashes happened before the run " \
                                                    "ended (at mission t = 10.2 s)"
    doc = summary_document(m, state, _reviewed({"per_crash": [], "all_within_bound": True}, 8.84))
    assert doc["ok"] is False  # interrupted: never a pass
    text = format_summary(doc)  # neither pass nor FAIL on the terminal
    assert "  n/j   stabilized" in text and "FAIL  stabilized" not in text and "pass  stabilized" not in text


def test_stabilized_is_judged_after_a_whole_window(tmp_path):
    m = load_mission(MISSIONS / "memory-corruption.toml")
    state = RunState(tmp_path, handover_t_s=10.0, ended_mission_t_s=100.0)
    checks = evaluate(m, state, _reviewed({"per_crash": [], "all_within_bound": True}, accurate_from=60.0))
    assert checks["stabilized"] == {"ok": True, "value": 50.0}


def test_one_of_two_crashes_reached_in_bound_is_not_judged_and_says_why(tmp_path):
    m = load_mission(MISSIONS / "ft-async-crash.toml")
    per = [{"robot": 3, "t_crash": 50.0, "all_correct_detect_after": 1.5, "worst_activations": 5}]
    state = RunState(tmp_path, handover_t_s=10.0, interrupted="SIGINT", ended_mission_t_s=68.0,
                     faults_applied=[_crash_rec(3, 40)],
                     faults_not_reached=[{"kind": "crash", "vehicle": "leader", "at_s": 90}])
    det = evaluate(m, state, _reviewed({"per_crash": per, "all_within_bound": True, "bound_activations": 6}))
    det = det["detection_within_bound"]
    assert det["ok"] is None
    assert det["value"][0].startswith(f"{NOT_JUDGED}1 of 2 crashes happened before the run ended")
    assert det["value"][1]["worst_activations"] == 5


def test_a_detection_failure_gives_its_reason(tmp_path):
    m = load_mission(MISSIONS / "ft-async-crash.toml")
    per = [{"robot": 3, "t_crash": 50.0, "all_correct_detect_after": 4.0, "worst_activations": 9}]
    state = RunState(tmp_path, handover_t_s=10.0, interrupted="SIGINT", ended_mission_t_s=68.0,
                     faults_not_reached=[{"kind": "crash", "vehicle": "leader", "at_s": 90}])
    det = evaluate(m, state, _reviewed({"per_crash": per, "all_within_bound": False, "bound_activations": 6}))
    det = det["detection_within_bound"]
    assert det["ok"] is False and det["value"][0] == "a crash was detected beyond the bound of 6 activations"
    full = RunState(tmp_path, handover_t_s=10.0, ended_mission_t_s=210.0)
    det = evaluate(m, full, _reviewed({"per_crash": per, "all_within_bound": True}))["detection_within_bound"]
    assert det["ok"] is False and det["value"][0] == "review saw 1 of the 2 crashes the mission schedules"


def test_the_report_verdict_agrees_with_the_runner_and_names_the_mission(tmp_path):
    m = load_mission(MISSIONS / "memory-corruption.toml")
    state = RunState(tmp_path, handover_t_s=10.0, interrupted="SIGTERM", ended_mission_t_s=10.2,
                     faults_not_reached=[{"kind": "corrupt", "vehicle": None, "at_s": 20}, _crash_rec(3, 60)])
    doc = summary_document(m, state, _reviewed({"per_crash": [], "all_within_bound": True}, 8.84))
    record = RunRecord(source="run folder", paths=[], robots=[0, 1], tracks={}, start_t=0.0, end_t=20.0, time_unit="s",
                       summary={"run_summary": json.loads(json.dumps(doc))})
    v = verdict(record)
    rows = {c.name: c for c in v.criteria}
    assert v.ok is False and rows["stabilized"].ok is None and rows["stabilized"].value.startswith(NOT_JUDGED)
    assert rows["completed"].ok is False and rows["detection_within_bound"].ok is None
    killed = RunRecord(source="run folder", robots=[0], tracks={}, start_t=0.0, end_t=1.0, time_unit="s",
                       paths=["/x/k9/world.tlog"], mission_text=(MISSIONS / "memory-corruption.toml").read_text())
    assert verdict(killed).name == "memory-corruption"  # a killed run has no summary: its mission file names it



def test_the_report_names_crashed_vehicles_as_the_cli_does():
    record = RunRecord(source="run folder", paths=[], robots=[0, 4], tracks={}, end_t=30.0, time_unit="s",
                       crashes=[Crash(t=22.0, robot=4)], handover_t=2.0,
                       labels={0: "vehicle 0 (sysid 1)", 4: "vehicle 4 (sysid 5)"})
    assert "crashes: sysid 5 (index 4) at mission t = 20 s" in verdict(record).subtitle


@pytest.mark.timeout(180)
def test_a_run_interrupted_between_its_faults_lists_only_the_one_that_happened(tmp_path):
    faults = ('[[faults]]\nkind = "crash"\nvehicle = 2\nat_s = 1\n\n'
              '[[faults]]\nkind = "crash"\nvehicle = 1\nat_s = 100\n')
    run = RunProc(write_mission(tmp_path, duration=120, faults=faults), tmp_path / "run")
    try:
        run.wait_line("crashed sysid 3 (index 2)", 120)
        assert run.signal(signal.SIGTERM)
        run.wait(90)
        summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    finally:
        run.cleanup()
    assert summary["interrupted"] == "SIGTERM" and summary["ended_mission_t_s"] < 100
    assert [(f["vehicle"], f["at_s"]) for f in summary["faults_applied"]] == [(2, 1)]
    assert summary["faults_applied"][0]["sim_t_s"] == pytest.approx(summary["handover_t_s"] + 1)
    assert [(f["vehicle"], f["at_s"]) for f in summary["faults_not_reached"]] == [(1, 100)]
