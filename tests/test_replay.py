"""The replay: self-contained, sized, and in a real browser it draws a crashed vehicle as crashed.

The run folder is the dialect run of tests/test_review_dialect.py (vehicle 2 crashes at t = 3 s;
vehicle 0 suspects it from 4.0 s, vehicle 1 from 3.5 s; vehicle 1 wrongly suspects 0 in [1, 2)).
The page is stepped by its URL fragment (#t=SECONDS) and read back from its JSON state element and
from a screenshot's pixels.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from browser import dump_dom, file_url, screenshot, text_of
from test_review_dialect import CRASH_T, write_run

from flock_mav.cli import main


@pytest.fixture(scope="module")
def replay_page(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = write_run(tmp_path_factory.mktemp("replay") / "run")
    page = folder.parent / "replay.html"
    assert main(["review", str(folder), "--replay", str(page), "--formation-samples", "40"]) == 0
    return page


def state_at(page: Path, profile: Path, fragment: str, budget_ms: int = 1500) -> dict:
    dom = dump_dom(file_url(page, fragment), profile, budget_ms)
    return json.loads(text_of(dom, "replay-state-0"))


def test_the_replay_is_self_contained_and_says_its_size(replay_page: Path) -> None:
    text = replay_page.read_text()
    assert not re.search(r"<script[^>]+src=|<link[^>]+href=|https?://|@import", text)
    m = re.search(r"3 vehicles, (\d+) frames, one every ([\d.]+) s; replay data ([\d.]+) (B|KB)", text)
    assert m is not None and int(m.group(1)) > 50


def test_stepping_to_the_crash_draws_the_crashed_vehicle_crashed(replay_page: Path, tmp_path: Path) -> None:
    before = state_at(replay_page, tmp_path / "p", f"t={CRASH_T - 0.5}")
    assert before["crashed"] == [] and before["vehicles"][2]["style"] == "flying"
    after = state_at(replay_page, tmp_path / "p", "t=4.5")
    assert after["t"] == pytest.approx(4.5, abs=0.05)
    v2 = after["vehicles"][2]
    assert after["crashed"] == [2] and v2["style"] == "crashed"
    assert [v["tag"] for v in after["vehicles"]] == ["1", "2", "3"]  # drawn with their system ids
    assert sorted(v2["suspected_by"]) == [0, 1] and after["false_suspicions_drawn"] == 0
    assert after["vehicles"][0]["style"] == "leader"  # every agent believes vehicle 0 leads
    mistake = state_at(replay_page, tmp_path / "p", "t=1.5")
    assert mistake["false_suspicions_drawn"] == 1 and mistake["vehicles"][1]["suspects"] == [0]
    # what the reader sees: a red cross where vehicle 2 is, a non-red dot where vehicle 0 is
    from matplotlib.image import imread

    img = imread(screenshot(file_url(replay_page, "t=4.5"), tmp_path / "crash.png", tmp_path / "p", 1500))
    r, g, b = img[v2["page_y"], v2["page_x"], :3]
    assert r > 0.6 and g < 0.4 and b < 0.4, (r, g, b)
    v0 = after["vehicles"][0]
    r, g, b = img[v0["page_y"], v0["page_x"], :3]
    assert not (r > 0.6 and g < 0.4 and b < 0.4), (r, g, b)


def test_the_last_frame_draws_the_suspicions_that_hold_at_the_end(replay_page: Path, tmp_path: Path) -> None:
    end = state_at(replay_page, tmp_path / "p", "t=1e6")  # past the end: the last frame, where play stops
    assert end["frame"] == end["frames"] - 1 and end["crashed"] == [2]
    assert sorted(end["vehicles"][2]["suspected_by"]) == [0, 1] and end["suspicions_drawn"] == 2


def test_play_advances_the_replay(replay_page: Path, tmp_path: Path) -> None:
    s = state_at(replay_page, tmp_path / "p", "t=0&play", budget_ms=3000)
    assert s["t"] > 1.0


def test_play_stops_at_the_last_frame_and_says_so(replay_page: Path, tmp_path: Path) -> None:
    t_last = json.loads(re.search(r"class='replay-data'>(.*?)</script>", replay_page.read_text()).group(1))["t"][-1]
    s = state_at(replay_page, tmp_path / "p", f"t={t_last - 1}&play", budget_ms=1500)  # 10x: the end in 0.1 s
    assert s["frame"] == s["frames"] - 1 and s["playing"] is False, s


def test_an_engine_run_replays_the_same_way(tmp_path: Path) -> None:
    trace = tmp_path / "ft.jsonl"
    main(["lcm", "--algorithm", "ft", "--model", "async", "--k", "2", "--n", "5", "--steps", "600", "--crash",
          "0@a=200", "--param", "model=async", "--param", "eps_r_m=0.2", "--trace", str(trace)])
    page = tmp_path / "r.html"
    assert main(["review", str(trace), "--replay", str(page), "--formation-samples", "40"]) == 0
    doc = json.loads(re.search(r"<script type='application/json' class='replay-data'>(.*?)</script>",
                               page.read_text()).group(1))
    assert doc["time_unit"] == "engine" and doc["robots"] == [0, 1, 2, 3, 4]
    (crash,) = doc["crashes"]
    assert crash["robot"] == 0 and doc["suspicions"] and doc["leader"]
    s = state_at(page, tmp_path / "p", f"t={crash['t'] + 0.5 * (doc['t'][-1] - crash['t'])}")
    assert s["crashed"] == [0] and s["vehicles"][0]["style"] == "crashed"
    assert sorted(s["vehicles"][0]["suspected_by"]) == [1, 2, 3, 4]  # every correct robot suspects it by then
    assert sum(v["style"] == "leader" for v in s["vehicles"]) == 1


def test_the_data_cannot_end_its_script_element() -> None:
    from flock_mav.review.replay import data_json

    text = data_json({"labels": ["</script><!--<script>"]})
    assert "<" not in text and json.loads(text) == {"labels": ["</script><!--<script>"]}


def test_obstacles_are_drawn_from_the_runs_own_shapes() -> None:
    from flock_mav.obstacles import ConvexPolygon, Disc
    from flock_mav.review.replay import obstacles_doc

    doc = obstacles_doc([Disc((40.0, 8.0), 7.5), ConvexPolygon(((0.0, 0.0), (2.0, 0.0), (1.0, 2.0)))])
    assert doc == [{"kind": "disc", "c": [40.0, 8.0], "r": 7.5},
                   {"kind": "polygon", "v": [[0.0, 0.0], [2.0, 0.0], [1.0, 2.0]]}]


def test_large_swarms_get_fewer_frames() -> None:
    import numpy as np

    from flock_mav.review.record import RunRecord
    from flock_mav.review.replay import MAX_FRAMES, MAX_POSITIONS, frame_times

    def rec(n: int) -> RunRecord:
        return RunRecord(source="tlog", paths=[], time_unit="s", robots=list(range(n)), tracks={}, end_t=600.0)

    assert len(frame_times(rec(20))) == MAX_FRAMES
    big = frame_times(rec(100))
    assert len(big) == MAX_POSITIONS // 100 and big[0] == 0.0 and big[-1] == 600.0
    assert np.allclose(np.diff(big), 600.0 / (len(big) - 1))


def test_the_trajectory_plot_colours_each_vehicle_as_the_replay_does(tmp_path: Path) -> None:
    from matplotlib.colors import to_hex

    from flock_mav.review import plots
    from flock_mav.review.analyze import review
    from flock_mav.review.load import load_runs
    from flock_mav.review.replay_assets import VEHICLE_COLORS

    trace = tmp_path / "mr.jsonl"
    main(["lcm", "--algorithm", "move-right", "--n", "5", "--steps", "20", "--trace", str(trace)])
    rv = review(load_runs([trace])[0])
    lines = {ln.get_label(): to_hex(ln.get_color()) for ln in plots.trajectories(rv).axes[0].lines}
    assert [lines[rv.record.label(r)] for r in rv.record.robots] == list(VEHICLE_COLORS[:5])
    assert "#d62728" not in lines.values()  # red is the crashes' colour
    from flock_mav.review.replay import script

    assert f"var COLORS = {json.dumps(list(VEHICLE_COLORS))};" in script()  # one palette for both


def test_a_log_without_positions_has_no_replay_and_says_so(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    from pymavlink.dialects.v20 import ardupilotmega as apm
    from test_review_tlog import pack, rec, write

    mav = apm.MAVLink(None, srcSystem=1, srcComponent=1)
    log = write(tmp_path / "heartbeats.tlog", [rec(float(k), pack(mav, mav.heartbeat_encode(2, 3, 1, 0, 4, 3)))
                                                 for k in range(10)])
    assert main(["review", str(log), "--replay", str(tmp_path / "r.html")]) == 2
    assert "no vehicle positions" in capsys.readouterr().err and not (tmp_path / "r.html").exists()
    assert main(["review", str(log), "--html", str(tmp_path / "report.html")]) == 0  # the report leaves it out
    assert "data-probe='replay'" not in (tmp_path / "report.html").read_text()


def test_a_run_with_a_handover_replays_on_mission_time(tmp_path: Path) -> None:
    """With summary.json's handover, the page shows mission time (0 at the handover) and #t= is that time."""
    folder = write_run(tmp_path / "run")
    from flock_mav.review.load import load_runs

    epoch = load_runs([folder])[0].sim_epoch_s or 0.0
    (folder / "summary.json").write_text(json.dumps({"handover_t_s": 1.0 - epoch}))  # record t = 1 s
    page = tmp_path / "replay.html"
    assert main(["review", str(folder), "--replay", str(page), "--formation-samples", "40"]) == 0
    state = state_at(page, tmp_path / "p", f"t={CRASH_T + 0.5 - 1.0}")
    assert state["time_base"] == "mission" and state["t"] == pytest.approx(CRASH_T + 0.5, abs=0.05)
    assert state["t_shown"] == pytest.approx(CRASH_T - 0.5, abs=0.05) and state["crashed"] == [2]
    assert "mission t = " in dump_dom(file_url(page, "t=1"), tmp_path / "p", 1500)  # the time shown beside the slider
