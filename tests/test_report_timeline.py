"""Per-vehicle timelines from foreign logs: a QuadPlane and an ArduSub, written with stock pymavlink.

The QuadPlane (sysid 1) flies QSTABILIZE, QLOITER, GUIDED, QLAND, armed from 2 s to 29 s, climbs to
30 m and comes down, its battery falls from 100 % to 70 %, and it says three STATUSTEXTs; the ArduSub
(sysid 2), armed from 1 s, dives in MANUAL then ALT_HOLD; a ground station's heartbeat (sysid 255) is
no vehicle.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as apm
from test_review_tlog import LAT0, LON0, pack, rec, write

from flock_mav.cli import main
from flock_mav.review.analyze import review
from flock_mav.review.events import mission_events
from flock_mav.review.load import load_runs

PLANE_MODES = [(0.0, 17), (2.0, 19), (10.0, 15), (20.0, 20)]  # QSTABILIZE, QLOITER, GUIDED, QLAND
SUB_MODES = [(0.0, 19), (12.0, 2)]  # MANUAL, ALT_HOLD
TEXTS = [(0.5, 6, b"ArduPlane V4.5.0"), (1.0, 4, b"EKF3 IMU0 is using GPS"), (29.0, 6, b"Land complete")]


def _mode(table: list[tuple[float, int]], t: float) -> int:
    return [m for t0, m in table if t0 <= t][-1]


def foreign_log(path: Path) -> Path:
    plane = apm.MAVLink(None, srcSystem=1, srcComponent=1)
    sub = apm.MAVLink(None, srcSystem=2, srcComponent=1)
    gcs = apm.MAVLink(None, srcSystem=255, srcComponent=190)
    out = []
    for k in range(310):  # 10 Hz for 31 s
        t = k / 10
        alt = 30.0 * min(t / 8, 1.0) * (1.0 if t < 20 else max(0.0, (29 - t) / 9))
        lat = LAT0 + math.degrees(t * 2.0 / 6_371_000)
        out.append(rec(t, pack(plane, plane.global_position_int_encode(int(t * 1000), round(lat * 1e7),
                                                                          round(LON0 * 1e7), 0, round(alt * 1000),
                                                                          0, 0, 0, 0))))
        out.append(rec(t, pack(sub, sub.global_position_int_encode(int(t * 1000), round(LAT0 * 1e7),
                                                                      round((LON0 + 1e-3) * 1e7), 0, round(-t * 100),
                                                                      0, 0, 0, 0))))
        if k % 10 == 0:
            armed = 128 if 2.0 <= t < 29.0 else 0
            out.append(rec(t, pack(plane, plane.heartbeat_encode(20, 3, 1 | armed, _mode(PLANE_MODES, t), 4, 3))))
            out.append(rec(t, pack(sub, sub.heartbeat_encode(12, 3, 1 | (128 if t >= 1.0 else 0),
                                                                   _mode(SUB_MODES, t), 4, 3))))
            out.append(rec(t, pack(gcs, gcs.heartbeat_encode(6, 8, 0, 0, 0, 3))))
            out.append(rec(t, pack(plane, plane.sys_status_encode(0, 0, 0, 500, 12000, -1, round(100 - t), 0, 0, 0,
                                                                  0, 0, 0))))
        for t_text, sev, text in TEXTS:
            if k == round(t_text * 10):
                out.append(rec(t, pack(plane, plane.statustext_encode(sev, text))))
    return write(path, out)


@pytest.fixture(scope="module")
def foreign(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return foreign_log(tmp_path_factory.mktemp("foreign") / "quadplane.tlog")


def test_modes_armed_altitude_battery_and_texts_by_sysid(foreign: Path) -> None:
    (record,) = load_runs([foreign])
    assert sorted(record.timelines) == [0, 1]  # the ground station is no vehicle
    plane, sub = record.timelines[0], record.timelines[1]
    assert [(m, a) for m, a, _ in plane.mode_spans()] == [("QSTABILIZE", 0.0), ("QLOITER", 2.0), ("GUIDED", 10.0),
                                                          ("QLAND", 20.0)]
    assert plane.armed == [(0.0, False), (2.0, True), (29.0, False)]
    assert [m for m, _, _ in sub.mode_spans()] == ["MANUAL", "ALT_HOLD"] and sub.vehicle_type == 12
    assert max(plane.altitude_m) == pytest.approx(30.0, abs=0.01) and sub.altitude_m[-1] < -3.0
    assert plane.battery_pct[0] == 100 and plane.battery_pct[-1] == 70 and len(sub.battery_t) == 0
    assert [(t, text) for t, _, text in plane.texts] == [(0.5, "ArduPlane V4.5.0"),
                                                         (1.0, "EKF3 IMU0 is using GPS"), (29.0, "Land complete")]
    kinds = [(e["kind"], e["t"]) for e in mission_events(review(record))]
    assert kinds == [("takeoff", 1.0), ("landing", 20.0)]  # the first arming, the first landing mode


def test_the_report_shows_the_timelines_of_a_foreign_log(foreign: Path, tmp_path: Path) -> None:
    page = tmp_path / "r.html"
    assert main(["review", str(foreign), "--html", str(page), "--plots", str(tmp_path / "p")]) == 0
    text = page.read_text()
    assert "data-probe='plot-timeline'" in text and (tmp_path / "p" / "timeline.png").stat().st_size > 10_000
    for mode in ("QSTABILIZE", "QLOITER", "GUIDED", "QLAND", "MANUAL", "ALT_HOLD"):
        assert f"data-mode='{mode}'" in text, mode
    assert "STATUSTEXT: 3 messages" in text and "EKF3 IMU0 is using GPS" in text and "WARNING" in text
    # blocks that do not apply to a foreign log are left out
    assert "data-probe='mission'" not in text and "failure detection" not in text


def test_mode_names_follow_the_autopilot_and_the_vehicle_type() -> None:
    from flock_mav.review.timeline import mode_text

    assert mode_text(3, 2, 217, 4) == "GUIDED"  # ArduCopter
    assert mode_text(3, 1, 217, 15) == "GUIDED" and mode_text(3, 20, 217, 19) == "QLOITER"  # Plane, QuadPlane
    assert mode_text(3, 12, 217, 2) == "ALT_HOLD"  # ArduSub
    assert mode_text(12, 2, 157, 0x04040000) == "MISSION" and mode_text(12, 2, 157, 0x00030000) == "POSCTL"  # PX4
    assert mode_text(3, 2, 217, 99) == "MODE(99)"


def test_a_run_cut_short_ends_where_its_logs_end_not_at_its_duration(tmp_path: Path) -> None:
    import json

    from test_review_dialect import MISSION, write_run

    def events(name: str, duration: float, **summary: object) -> list[tuple[str, float, str]]:
        folder = write_run(tmp_path / name, MISSION.replace("duration_s = 6.0", f"duration_s = {duration}"))
        (folder / "summary.json").write_text(json.dumps({"mission": "dialect-test", "handover_t_s": 1.0, **summary}))
        (record,) = load_runs([folder])
        return [(e["kind"], e["t"], e["label"]) for e in mission_events(review(record)) if e["kind"] == "mission end"]

    assert events("flown", 4.0) == [("mission end", 5.0, "mission over: landing")]
    assert events("cut", 60.0, interrupted="SIGTERM") == [("mission end", 6.02, "stopped: interrupted by SIGTERM")]
    assert events("unreached", 60.0) == []  # the logs end before the mission would have: no end is made up


def test_battery_status_of_two_batteries_follows_the_first(tmp_path: Path) -> None:
    """A vehicle without SYS_STATUS's battery reports two batteries: the timeline is battery 0's, not a mix."""
    sub = apm.MAVLink(None, srcSystem=2, srcComponent=1)
    cells = [4000, 4000, 4000] + [65535] * 7
    out = []
    for k in range(100):
        t = k / 10
        if k % 10 == 0:
            out.append(rec(t, pack(sub, sub.heartbeat_encode(12, 3, 1, 19, 4, 3))))
        out.append(rec(t, pack(sub, sub.battery_status_encode(0, 0, 0, 0, cells, -1, 0, 0, 90 - k // 4))))
        out.append(rec(t, pack(sub, sub.battery_status_encode(1, 0, 0, 0, cells[:1] + [65535] * 9, -1, 0, 0, 40))))
    (record,) = load_runs([write(tmp_path / "two-batteries.tlog", out)])
    (tl,) = record.timelines.values()
    assert len(tl.battery_t) == 100 and 40 not in tl.battery_pct.tolist()
    assert tl.battery_pct[0] == 90 and tl.battery_pct[-1] == 90 - 99 // 4
    assert tl.battery_v[0] == pytest.approx(12.0)
