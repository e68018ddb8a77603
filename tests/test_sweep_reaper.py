"""The Ray instance's reaper stops only what its own sweep started: a sweep that died before the reaper
looked (its parent is then init or a subreaper) never makes it take init's children for the sweep's.
No process is ever signalled here: the kill function is replaced, and the tables are made up."""

import os
import signal
import threading

from flock_mav import signals
from flock_mav.procfs import Entry
from flock_mav.sweep import ray_reaper

SWEEP, OWN = 4242, 4300
TABLE = {1: Entry(0, 1), 700: Entry(1, 50), 701: Entry(700, 51),  # init and a user's shell with its job
         SWEEP: Entry(1, 100), OWN: Entry(SWEEP, 130), 4400: Entry(SWEEP, 140), 4401: Entry(4400, 141)}


def test_while_the_sweep_is_the_parent_its_descendants_alone_are_noted():
    assert ray_reaper.note(set(), TABLE, SWEEP, SWEEP, OWN) == {(4400, 140), (4401, 141)}


def test_once_the_sweep_is_gone_nothing_more_is_noted_and_what_was_noted_stays():
    noted = ray_reaper.note(set(), TABLE, SWEEP, SWEEP, OWN)
    orphaned = {p: e for p, e in TABLE.items() if p != SWEEP} | {OWN: Entry(1, 130), 4400: Entry(1, 140)}
    assert ray_reaper.note(set(), orphaned, SWEEP, 1, OWN) == set()  # init's children are not the sweep's
    assert ray_reaper.note(noted, orphaned, SWEEP, 1, OWN) == noted
    assert ray_reaper.targets(noted, set(), False, OWN, SWEEP) == noted
    assert ray_reaper.targets(noted, {(4500, 150)}, True, OWN, SWEEP) == {(4500, 150)}  # a normal end
    assert ray_reaper.targets({(1, 1), (OWN, 130), (SWEEP, 100)}, set(), False, OWN, SWEEP) == set()


def test_a_reaper_whose_sweep_died_before_it_started_signals_nobody(tmp_path, monkeypatch):
    """The sweep died before the reaper's first look: getppid() is 1 already, and the lifeline's SIGTERM
    comes. Its view of the real process table: nothing of it is the sweep's."""
    real_kill = os.kill
    sent: list[tuple[int, int]] = []

    def fake_kill(pid: int, sig: int) -> None:
        if pid == os.getpid():
            real_kill(pid, sig)
        else:
            sent.append((pid, sig))

    monkeypatch.setattr(ray_reaper, "watch_parent", lambda: SWEEP)  # the pid the lifeline names
    monkeypatch.setattr(os, "getppid", lambda: 1)
    monkeypatch.setattr(os, "kill", fake_kill)
    monkeypatch.setattr(ray_reaper, "_read_ready", lambda: b"")  # no END: the sweep did not end normally
    saved = {s: signal.getsignal(s) for s in signals.STOP_SIGNALS}
    for s in signals.STOP_SIGNALS:
        signal.signal(s, signal.SIG_DFL)
    timer = threading.Timer(0.3, real_kill, (os.getpid(), signal.SIGTERM))  # the lifeline's SIGTERM
    timer.start()
    try:
        code = ray_reaper.main([str(tmp_path / "ray")])
    finally:
        timer.join()
        if (recorder := signals.current()) is not None:
            recorder.restore()
        for s, h in saved.items():
            signal.signal(s, h)
    assert code == 0
    assert sent == [], f"the reaper signalled {len(sent)} processes that were not its sweep's"
