"""The live view: frames from ground-truth statuses, a loopback server with a token, and a real page
that updates while a real mission flies (`flock-mav run MISSION --live`)."""

from __future__ import annotations

import json
import re
import urllib.error
import urllib.request
from pathlib import Path

import pytest
from browser import dump_dom, text_of
from mission_proc import RunProc, write_mission

from flock_mav.mission.live_view import FRAME_WALL_S, OPEN_END, LiveFeed, LiveView, latest_suspected
from flock_mav.mission.spec import load_mission
from flock_mav.protocol import codec
from flock_mav.protocol.identity import AGENT_COMPID
from flock_mav.protocol.tlog import TlogWriter

T0_US = 1_700_000_000_000_000


def _status(t: float, crashed: int | None = None) -> dict:
    return {"t_s": t, "vehicles": [{"index": i, "crashed": i == crashed, "north_m": t, "east_m": 0.0}
                                   for i in range(3)]}


@pytest.fixture
def mission(tmp_path: Path):  # type: ignore[no-untyped-def]
    return load_mission(write_mission(tmp_path, 6))


def test_the_feed_keeps_frames_crashes_and_the_leader(mission) -> None:  # type: ignore[no-untyped-def]
    feed = LiveFeed(mission)
    beliefs = {0: {"is_leader": True, "suspected": 0}, 1: {"suspected": 1}}
    assert feed.add(_status(0.5), 0.5, lambda: beliefs, now=0.0)
    assert not feed.add(_status(0.6), 0.6, lambda: beliefs, now=FRAME_WALL_S / 2)  # too soon
    assert feed.add(_status(1.0, crashed=2), 1.0, lambda: beliefs, now=FRAME_WALL_S)
    d = feed.delta(0)
    assert d["t"] == [0.5, 1.0] and d["meta"]["robots"] == [0, 1, 2] and d["next"] == 2
    start = mission.vehicles.positions()
    assert d["y"][1] == [round((start[1, 1] + 0.5) * 100), round((start[1, 1] + 1.0) * 100)]  # north is y
    assert d["crashes"] == [{"robot": 2, "t": 1.0}] and d["leader"] == [[0.5, 0]]
    assert d["suspected"] == [0, 1, None] and not d["done"]
    later = feed.delta(2, wait_s=0.05)  # nothing new: an empty answer after the wait
    assert later["t"] == [] and later["next"] == 2 and "meta" not in later
    feed.finish()
    assert feed.delta(2)["done"]


def _companion(path: Path, beliefs: list[list[tuple[float, float]]]) -> Path:
    """A companion-link tlog as an agent writes it: one FLOCK_AGENT_BELIEF per activation and its
    FLOCK_AGENT_SUSPECTED (north, east in the agent's LOCAL_NED), telemetry-sized padding between."""
    w = TlogWriter(path)
    agent = codec.Channel(1, AGENT_COMPID)
    for sid, sus in enumerate(beliefs, start=1):
        us = T0_US + sid * 200_000
        for k in range(30):  # other traffic on the link
            w.add(us + k, agent.pack("FLOCK_AGENT_BELIEF", snapshot_id=10_000 + k, suspected_count=1, flags=0))
        w.add(us + 100, agent.pack("FLOCK_AGENT_BELIEF", snapshot_id=sid, activation_count=sid,
                                   suspected_count=len(sus), flags=0))
        if sus:
            xs, ys = [0.0] * 20, [0.0] * 20
            for j, (n, e) in enumerate(sus):
                xs[j], ys[j] = n, e
            w.add(us + 200, agent.pack("FLOCK_AGENT_SUSPECTED", snapshot_id=sid, x=xs, y=ys, part_index=0,
                                       part_count=1, count=len(sus)))
    w.close()
    return path


def test_whom_an_agent_suspects_comes_from_the_end_of_its_companion_log(tmp_path: Path) -> None:
    log = _companion(tmp_path / "vehicle000-companion.tlog", [[], [(5.0, -2.0)], [(5.0, -2.0), (1.0, 1.0)]])
    assert latest_suspected(log).tolist() == [[5.0, -2.0], [1.0, 1.0]]
    assert latest_suspected(log, tail_bytes=1500).tolist() == [[5.0, -2.0], [1.0, 1.0]]  # starts mid-record
    assert latest_suspected(tmp_path / "missing.tlog") is None
    cleared = _companion(tmp_path / "c.tlog", [[(5.0, -2.0)], []])
    assert latest_suspected(cleared).shape == (0, 2)


def test_the_feed_draws_suspicions_from_the_links(mission, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    start = mission.vehicles.positions()
    links = tmp_path / "links"
    links.mkdir()
    rel = start[2] - start[0]  # vehicle 2 (crashed, at its start) in vehicle 0's frame: north, east
    _companion(links / "vehicle000-companion.tlog", [[(rel[1], rel[0])]])
    feed = LiveFeed(mission)
    still = {"t_s": 1.0, "vehicles": [{"index": i, "crashed": i == 2, "north_m": 0.0, "east_m": 0.0}
                                      for i in range(3)]}
    assert feed.add(still, 1.0, now=0.0, links=links)
    assert feed.delta(0)["suspicions"] == [[0, 2, 1.0, OPEN_END]]
    _companion(links / "vehicle000-companion.tlog", [[]])  # it suspects no one any more
    assert feed.add({**still, "t_s": 2.0}, 2.0, now=1.0, links=links)
    assert feed.delta(0)["suspicions"] == [[0, 2, 1.0, 2.0]]


def test_the_server_is_loopback_and_wants_its_token(mission) -> None:  # type: ignore[no-untyped-def]
    view = LiveView(mission).start()
    try:
        assert re.fullmatch(r"http://127\.0\.0\.1:\d+/\?token=[\w-]{16,}", view.url)
        page = urllib.request.urlopen(view.url, timeout=5).read().decode()
        assert "data-live='/feed?token=" in page and "<script src" not in page
        base = view.url.split("?")[0]
        for bad in (base, base + "?token=wrong", base + "feed?since=0"):
            with pytest.raises(urllib.error.HTTPError) as e:
                urllib.request.urlopen(bad, timeout=5)
            assert e.value.code == 403
        feed = json.loads(urllib.request.urlopen(f"{base}feed?token={view.token}&since=0", timeout=5).read())
        assert feed["t"] == [] and feed["meta"]["name"] == "slice"
    finally:
        view.close()
    with pytest.raises(urllib.error.URLError):
        urllib.request.urlopen(view.url, timeout=2)  # the port is free again


def test_a_page_between_two_polls_hears_that_the_run_is_over(mission) -> None:  # type: ignore[no-untyped-def]
    import threading
    import time

    view = LiveView(mission).start()
    view.feed.add(_status(0.5), 0.5, now=0.0)
    base, answers, first = view.url.split("?")[0], [], threading.Event()

    def page() -> None:  # polls as the page does, with a pause between answers (drawing, a slow machine)
        since = 0
        while True:
            try:
                u = json.loads(urllib.request.urlopen(f"{base}feed?token={view.token}&since={since}", timeout=5).read())
            except OSError as exc:
                answers.append(exc)
                return
            answers.append(u)
            first.set()
            if u["done"]:
                return
            since = u["next"]
            time.sleep(0.3)

    client = threading.Thread(target=page)
    client.start()
    assert first.wait(5)
    view.close()  # the run ends while the page is between two requests
    client.join(10)
    last = answers[-1]
    assert isinstance(last, dict) and last["done"], answers
    assert last["events"][-1] == {"t": 0.5, "kind": "mission end", "label": "run over"}


def test_a_token_that_is_not_ascii_is_refused_like_any_other(mission, capfd) -> None:  # type: ignore[no-untyped-def]
    view = LiveView(mission).start()
    try:
        base = view.url.split("?")[0]
        with pytest.raises(urllib.error.HTTPError) as e:
            urllib.request.urlopen(base + "?token=%C3%A9" + view.token[1:], timeout=5)
        assert e.value.code == 403
    finally:
        view.close()
    assert "Traceback" not in capfd.readouterr().err  # nothing lands in the run's own output


def test_the_live_page_escapes_the_missions_name(tmp_path: Path) -> None:
    from flock_mav.mission.live_view import page

    text = write_mission(tmp_path, 6).read_text().replace('name = "slice"', "name = \"</title><i>x</i> & 'q'\"")
    (tmp_path / "m.toml").write_text(text)
    html = page(LiveFeed(load_mission(tmp_path / "m.toml")), "/feed?token=t")
    assert "<i>" not in html and "<title>&lt;/title&gt;&lt;i&gt;x&lt;/i&gt; &amp; &#x27;q&#x27;: live</title>" in html


@pytest.mark.slow
def test_the_live_page_updates_while_a_mission_flies(tmp_path: Path) -> None:
    # 10 s of mission at 2x: 5 s of flight for the browser to start and watch, on a loaded machine too
    run = RunProc(write_mission(tmp_path, 10, '[[faults]]\nkind = "crash"\nvehicle = 1\nat_s = 2\n'),
                  tmp_path / "run", "--live", "--speedup", "2")
    try:
        url = run.wait_line("live view: ").split("live view: ", 1)[1].strip()
        run.wait_line("handover to the agents")
        # the page long-polls the feed; virtual time stands still while a request is pending, so a 6 s
        # budget spans several real answers of up to a second each
        dom = dump_dom(url, tmp_path / "profile", budget_ms=6000)
        state = json.loads(text_of(dom, "replay-state-0"))
        assert state["updates"] >= 3, state
        assert state["t_last"] > state["t_first"] and state["frames"] >= 3
        assert [v["robot"] for v in state["vehicles"]] == [0, 1, 2]
        # the page follows the newest frame: past the crash at mission t = 2 s, vehicle 1 is drawn crashed
        assert state["t"] == state["t_last"] > 2.5 and state["crashed"] == [1]
        assert run.wait(120) == 0, run.output()  # the page came and went: the run is unchanged
        summary = json.loads((tmp_path / "run" / "summary.json").read_text())
        assert summary["ok"], summary["criteria"]
        assert run.leftovers() == []
    finally:
        run.cleanup()


def test_a_page_whose_server_is_gone_says_so_and_stops_asking(tmp_path: Path) -> None:
    import socket

    from flock_mav.review import replay

    with socket.socket() as s:  # a port nobody serves
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    empty = {"format": replay.REPLAY_FORMAT, "version": replay.REPLAY_VERSION, "time_unit": "s", "robots": [0],
             "labels": ["vehicle 0"], "t": [], "x": [[]], "y": [[]], "scale": replay.CM, "events": []}
    page = tmp_path / "live.html"
    page.write_text(f"<!DOCTYPE html><html><body>{replay.block(empty, live_url=f'http://127.0.0.1:{port}/feed?token=t')}"
                    f"<script>{replay.script()}</script></body></html>")
    dom = dump_dom(page.resolve().as_uri(), tmp_path / "profile", budget_ms=5000)
    assert "data-lost=\"true\"" in dom
    assert "the live view stopped answering" in re.search(r'class="replay-time">([^<]*)<', dom).group(1)
