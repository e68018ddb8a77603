"""The HTML report leads with the run's name and verdict, then the pictures; tables are folded.

A dialect run folder written with the project's own tlog writer (tests/test_review_dialect.py) and a
summary.json as the runner writes it; loaded in headless Chromium at 1400 x 900.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from browser import dump_dom, elements, file_url, screenshot, text_of
from test_review_dialect import write_run
from test_review_tlog import flight, write

from flock_mav.cli import main

SUMMARY = {
    "mission": "dialect-slice", "ok": False,
    "criteria": {"completed": {"ok": True, "value": "ok"},
                 "no_collisions": {"ok": False, "value": 1},
                 "formation": {"ok": True, "value": {"formed_at_mission_s": 4.32, "final_max_target_error_m": None,
                                                     "reform_after_crash": [{"robot": 2, "t_crash": 3.0,
                                                                             "reform_time": 1.5}]}},
                 "detection_within_bound": {"ok": True, "value": [{"robot": 2, "all_detect_after_s": 1.02,
                                                                   "worst_activations": 3}]}},
    "figures": {}, "handover_t_s": 0.5, "process_exits": [], "landed": [0, 1],
}


@pytest.fixture(scope="module")
def report_page(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = write_run(tmp_path_factory.mktemp("report") / "run")
    (folder / "summary.json").write_text(json.dumps(SUMMARY))
    page = folder.parent / "report.html"
    assert main(["review", str(folder), "--html", str(page), "--formation-samples", "40"]) == 0
    return page


def test_the_report_opens_with_the_name_and_the_verdict(report_page: Path) -> None:
    text = report_page.read_text()
    head = text[:text.index("data-probe='plots'")]
    assert "dialect-slice" in head and ">FAIL<" in head
    assert "data-criterion='no_collisions' data-ok='False'" in head
    assert "data-criterion='completed' data-ok='True'" in head
    assert "formed at mission 4.32 s, re-formed 1.5 s after the crash of 2" in head  # units after values
    # the figures come after the pictures; logs and links are folded
    assert text.index("data-probe='plots'") < text.index("data-probe='figures'")
    assert "<details data-probe='logs'><summary>Logs: 4 files, all complete" in text
    assert "<details data-probe='links'><summary>Link health: 3 links" in text
    figures = text.split("data-probe='figures'")[1].split("<details")[0]
    assert "log 1" not in figures and "<td>collisions reported by the log</td><td>1</td>" in figures


def test_verdict_and_plots_are_on_the_first_screen(report_page: Path, tmp_path: Path) -> None:
    dom = dump_dom(file_url(report_page), tmp_path / "profile")
    probes = elements(dom, "data-probe")
    # the layout script ran at the asked width (in --dump-dom mode the window's own chrome takes some of
    # the 900 px height; positions are page coordinates, so "on the first screen" is top < 900)
    assert "data-viewport=\"1400x" in dom
    verdict, trajectories = probes["verdict"], probes["plot-trajectories"]
    assert int(verdict["data-top"]) < 100 and int(verdict["data-bottom"]) < 450
    assert int(trajectories["data-top"]) < 900 - 300  # at least 300 px of the plot on the first screen
    assert int(probes["plot-detection"]["data-top"]) < 900 - 300
    assert int(probes["figures"]["data-top"]) > int(trajectories["data-bottom"])  # the table comes after
    # the replay is embedded below the plots, and its script ran
    assert int(probes["replay"]["data-top"]) > int(trajectories["data-top"])
    state = json.loads(text_of(dom, "replay-state-0"))
    assert state["frames"] > 50 and [v["robot"] for v in state["vehicles"]] == [0, 1, 2]
    png = screenshot(file_url(report_page), tmp_path / "first.png", tmp_path / "profile")
    from matplotlib.image import imread

    img = imread(png)
    assert img.shape[:2] == (900, 1400)
    band = img[int(trajectories["data-top"]) + 10: 880, 30: 680, :3]  # the plot's card: not blank
    assert band.std() > 0.05


def test_a_foreign_log_leaves_out_what_does_not_apply(tmp_path: Path) -> None:
    log = write(tmp_path / "plane.tlog", flight(vehicles=2))
    page = tmp_path / "r.html"
    assert main(["review", str(log), "--html", str(page)]) == 0
    text = page.read_text()
    assert "plane.tlog" in text and "no criteria" in text
    assert "data-probe='mission'" not in text and "No mission file" not in text
    assert "telemetry perception" not in text and "failure detection" not in text
    # another tool's log has no crash or collision events: no "none" or "0" claimed for them
    assert "collisions reported by the log" not in text and "<td>crashes</td>" not in text
    assert "min separation" in text  # what its positions do tell


def test_browser_tests_skip_saying_why_without_chromium(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    import browser

    monkeypatch.setenv("PATH", str(tmp_path))  # a PATH with no chromium on it
    with pytest.raises(pytest.skip.Exception, match="no chromium on PATH"):
        browser.dump_dom("about:blank", tmp_path / "p")


def test_the_browser_keeps_its_own_files_in_tmp_path(report_page: Path, tmp_path: Path) -> None:
    dump_dom(file_url(report_page), tmp_path / "p", 500)
    assert (tmp_path / "p-home" / ".config" / "chromium").is_dir()  # its crash reports: not in the user's HOME


def test_one_log_is_one_file(tmp_path: Path) -> None:
    from pymavlink.dialects.v20 import ardupilotmega as apm
    from test_review_tlog import pack, rec

    mav = apm.MAVLink(None, srcSystem=1, srcComponent=1)
    log = write(tmp_path / "hb.tlog", [rec(float(k), pack(mav, mav.heartbeat_encode(2, 3, 1, 0, 4, 3)))
                                       for k in range(5)])
    assert main(["review", str(log), "--html", str(tmp_path / "r.html")]) == 0
    assert "<summary>Logs: 1 file, all complete</summary>" in (tmp_path / "r.html").read_text()
