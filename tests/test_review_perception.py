"""Review of telemetry perception: the source, the age of the fixes used at Looks, and false suspicions
after stale fixes (flock_mav/metrics/perception.py, flock_mav/review/perception.py), on made-up records
and on one real short ft-telemetry run."""

import copy
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from flock_mav.metrics.detection import Mistake
from flock_mav.metrics.perception import LookRecord, look_figures, max_fix_age_s, spread, stale_checks
from flock_mav.review.analyze import review
from flock_mav.review.html_report import report
from flock_mav.review.load import load_runs
from flock_mav.review.perception import read_looks
from flock_mav.review.table import perception_rows, rows

MISSIONS = Path(__file__).resolve().parent.parent / "missions"


# --- metric functions on made-up records ---

def test_spread_is_median_p99_and_max_and_empty_is_none():
    s = spread([0.1, 0.2, 0.3, 0.4, 10.0])
    assert s["count"] == 5 and s["median"] == pytest.approx(0.3) and s["max"] == 10.0
    assert s["median"] <= s["p99"] <= s["max"]
    assert spread([]) == {"count": 0, "median": None, "p99": None, "max": None}


def test_look_figures_count_waits_and_silences_per_observer_and_overall():
    looks = [LookRecord(0, 1.0, 1, 0.0, 0.05), LookRecord(0, 1.2, 2, 0.3, 0.25, silent=1),
             LookRecord(1, 1.1, 1, 0.1, None, silent=3)]
    f = look_figures(looks)
    assert f["overall"]["looks"] == 3 and f["overall"]["looks_waited"] == 2
    assert f["overall"]["looks_with_silent"] == 2
    assert f["overall"]["fix_age_s"]["count"] == 2 and f["overall"]["fix_age_s"]["max"] == 0.25
    assert f["per_observer"][0]["wait_s"]["max"] == 0.3 and f["per_observer"][1]["fix_age_s"]["max"] is None


def test_max_fix_age_over_a_window_sees_the_gap_and_the_time_after_the_last_fix():
    fixes = np.array([0.0, 0.1, 0.2, 1.5])
    assert max_fix_age_s(fixes, 0.5, 2.0) == pytest.approx(1.3)  # from 0.2 to 1.5
    assert max_fix_age_s(fixes, 1.6, 3.0) == pytest.approx(1.5)  # nothing after 1.5
    assert max_fix_age_s(fixes, 0.05, 0.15) == pytest.approx(0.1)
    assert max_fix_age_s(fixes, -1.0, 0.5) == math.inf  # no fix yet at the window's start


def test_a_false_suspicion_after_a_stale_fix_is_told_apart_from_one_after_fresh_fixes():
    """Observer 0 Looks every 0.2 s; vehicle 1's fixes stop for 1.2 s before 0 suspects it at 3.0 s;
    vehicle 2's arrive every 0.1 s when 0 suspects it at 5.0 s; vehicle 3's were never logged."""
    looks = list(np.round(np.arange(0.0, 6.0, 0.2), 3))
    silent = [1 if 1.8 < t < 3.0 else 0 for t in looks]
    f1 = np.concatenate([np.arange(0.0, 1.8, 0.1), np.arange(3.0, 6.0, 0.1)])
    f2 = np.arange(0.0, 6.0, 0.1)
    ms = [Mistake(0, 1, 3.0, 3.4, False), Mistake(0, 2, 5.0, 5.2, False), Mistake(0, 3, 5.0, 5.2, False)]
    checks = stale_checks(ms, {0: looks}, {0: silent}, {(0, 1): f1, (0, 2): f2}, silence_s=1.0, looks_back=4)
    stale, fresh, unknown = checks
    assert stale.stale is True and stale.max_fix_age_s == pytest.approx(1.3, abs=1e-6)
    assert stale.window_start == pytest.approx(2.2) and stale.silent_looks == 4
    assert fresh.stale is False and fresh.max_fix_age_s == pytest.approx(0.1, abs=1e-6)
    assert fresh.silent_looks == 0
    assert unknown.stale is None and unknown.max_fix_age_s is None


def test_agent_log_look_records_are_timed_on_the_simulators_clock(tmp_path):
    log = tmp_path / "agent002.jsonl"
    log.write_text(json.dumps({"event": "start", "sysid": 3, "sim_time_ms": 0}) + "\n"
                   + json.dumps({"event": "look", "sim_time_ms": 2500, "look_id": 1, "waited_s": 0.3,
                                 "neighbours": 4, "silent": 1, "age_s_max": 0.12, "lag_ms_max": 210.0}) + "\n"
                   + json.dumps({"event": "stop", "sysid": 3, "sim_time_ms": 2600, "activations": 2,
                                 "look_rate_violations": 1}) + "\n"
                   + '{"event": "look", "sim_ti')  # cut by a kill
    looks, remarks, counters = read_looks(log, sim_epoch_s=-0.5)
    assert looks == [LookRecord(2, 2.0, 1, 0.3, 0.12, 1, 4)]
    assert counters == {"activations": 2, "look_rate_violations": 1}
    assert remarks and "not JSON" in remarks[0]


def test_no_telemetry_section_for_a_sensor_run():
    m = {"perception": {"source": "sensor"}}
    assert perception_rows(m) == []


# --- one real short ft-telemetry run ---

@pytest.fixture(scope="session")
def telemetry_run(tmp_path_factory):
    """missions/ft-telemetry.toml cut to 50 s (faults at 25 s and 35 s: every agent Looks before its
    vehicle crashes, at 2 Hz from the common start), criteria only no_collisions."""
    text = (MISSIONS / "ft-telemetry.toml").read_text()
    for old, new in {"duration_s = 210\n": "duration_s = 50\n", "at_s = 40\n": "at_s = 25\n",
                     "at_s = 90\n": "at_s = 35\n"}.items():
        assert old in text
        text = text.replace(old, new)
    text = text[: text.index("[criteria]")] + "[criteria]\nno_collisions = true\n"
    d = tmp_path_factory.mktemp("reviewtel")
    mission = d / "ft-telemetry-short.toml"
    mission.write_text(text)
    out = d / "run"
    p = subprocess.run([sys.executable, "-m", "flock_mav", "run", str(mission), "--out", str(out)],
                       capture_output=True, text=True, timeout=300, check=False)
    assert (out / "summary.json").is_file(), f"{p.stdout[-3000:]}\n{p.stderr[-2000:]}"
    return out


@pytest.fixture(scope="session")
def telemetry_review(telemetry_run):
    return review(load_runs([telemetry_run])[0])


def _stop_records(folder):
    out = {}
    for p in sorted((folder / "agents").glob("agent*.jsonl")):
        recs = [json.loads(ln) for ln in p.read_text().splitlines() if ln.startswith("{") and ln.endswith("}")]
        stop = [r for r in recs if r["event"] == "stop"][-1]
        out[stop["sysid"] - 1] = stop
    return out


def test_review_names_the_perception_source_and_radio_from_the_mission(telemetry_review):
    pe = telemetry_review.metrics["perception"]
    assert pe["source"] == "telemetry" and pe["look"] == "own-clock"
    assert (pe["rate_hz"], pe["latency_ms"], pe["loss"], pe["range_m"], pe["silence_s"]) == (10.0, 100.0, 0.1,
                                                                                           None, 1.0)
    line = {(s, n): v for s, n, v in rows(telemetry_review.metrics)}[("run", "perception")]
    assert line.startswith("telemetry (Looks: own-clock; radio 10 Hz, 100 ms latency, 10 % loss")


def test_fix_ages_and_waits_at_looks_are_sane_and_every_activation_is_counted(telemetry_run, telemetry_review):
    pe = telemetry_review.metrics["perception"]
    stops = _stop_records(telemetry_run)
    per = {int(k.split()[1]): v for k, v in pe["looks"]["per_observer"].items()}  # "vehicle N (sysid N+1)"
    assert set(per) == set(stops) and len(per) == 7
    for v, st in stops.items():
        assert st["activations"] == st["telemetry"]["looks"] > 0, v
        assert per[v]["activations_logged"] == st["activations"], v
        assert per[v]["looks"] == st["activations"] and per[v]["looks_unrecorded"] == 0, v  # crashed ones too
        assert per[v]["looks_waited"] == st["telemetry"]["looks_waited"], v
        assert per[v]["wait_s"]["max"] == pytest.approx(st["telemetry"]["wait_s_max"], abs=1e-3), v
    o = pe["looks"]["overall"]
    assert o["looks"] == sum(st["activations"] for st in stops.values())
    for key in ("fix_age_s", "wait_s"):
        s = o[key]
        assert s["count"] > 0 and 0 <= s["median"] <= s["p99"] <= s["max"], key
    assert o["fix_age_s"]["max"] < pe["silence_s"]  # only fixes not silent have an age
    assert o["looks_with_silent"] > 0  # the crashed vehicles fall silent


def test_false_suspicions_are_each_checked_against_the_swarm_tlog(telemetry_review):
    pe = telemetry_review.metrics["perception"]
    det = telemetry_review.metrics["detection"]
    assert pe["false_suspicions_checked"] == det["mistakes_total"]
    assert 0 <= pe["suspicions_after_stale_fixes"] <= pe["false_suspicions_checked"]
    assert pe["suspicions_unknown_fixes"] == 0  # every receiver's swarm tlog is in the folder
    for c in pe["suspicions"]:
        assert c["window_start"] <= c["t_start"] and c["max_fix_age_s"] >= 0
        assert c["stale"] == (c["max_fix_age_s"] >= pe["silence_s"])


def test_the_html_report_has_the_telemetry_section_only_for_telemetry_runs(telemetry_review):
    text = report([telemetry_review], [{}])
    assert "<h3>telemetry perception</h3>" in text and "fix age at a Look" in text
    sensor = copy.copy(telemetry_review)
    sensor.metrics = {**telemetry_review.metrics, "perception": {"source": "sensor"}}
    text = report([sensor], [{}])
    assert "<h3>telemetry perception</h3>" not in text and "fix age at a Look" not in text
