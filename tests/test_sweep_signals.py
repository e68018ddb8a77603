"""A stop signal is never lost: SIGTERM (and SIGINT, SIGHUP) delivered at many moments of a sweep, right
before and right after worker forks (where a raising handler fires inside logging's fork hooks and is
swallowed) and while workers run, always ends the sweep with its interrupted exit, keeps the rows of the
runs that finished, leaves no worker, and `--resume` completes it."""

import io
import multiprocessing
import os
import signal
import threading
import time
from pathlib import Path

import pytest

from flock_mav.sweep.driver import RESULTS, run_sweep
from flock_mav.sweep.local import LocalPool
from flock_mav.sweep.spec import parse_sweep
from flock_mav.sweep.table import ResultsTable

RUNS = 8
_ARMED: dict = {}
"""The fork hook's order while a trial runs: at the `fork`-th fork, at moment `when` (before or after
it), send `sig`; or (`timer`) `fork` seconds after the first fork. Before: the worker forked then
inherits the recorded signal and stops at once; the pool must not take its death for a failed run."""


def _fork_hook(when: str) -> None:
    if os.getpid() != _ARMED.get("pid"):
        return
    if _ARMED["when"] == "timer" and when == "after" and "timer" not in _ARMED:  # once the sweep runs
        _ARMED["timer"] = threading.Timer(float(_ARMED["fork"]), os.kill, (os.getpid(), _ARMED["sig"]))
        _ARMED["timer"].start()
    if _ARMED["when"] == "before" and when == "after" and _ARMED.get("seen") == _ARMED["fork"]:
        time.sleep(0.1)  # the new worker, which inherited the recorded signal, acts on it before we look
    if _ARMED["when"] != when:
        return
    _ARMED["seen"] = int(_ARMED.get("seen", 0)) + 1
    if _ARMED["seen"] == _ARMED["fork"]:
        os.kill(os.getpid(), int(_ARMED["sig"]))


os.register_at_fork(before=lambda: _fork_hook("before"), after_in_parent=lambda: _fork_hook("after"))


def _sweep(tmp_path: Path):
    raw = {"name": "sig", "seeds": RUNS, "base": {"algorithm": "move-right", "n": 3, "activations": 10},
           "vary": {"k": [1]}, "metrics": {"sources": ["engine"]}}
    return parse_sweep(raw, str(tmp_path / "sig.toml"))


def _fake_execute(spec, run_dir):
    """Stands in for the engine (forked workers inherit it): a short run that leaves a mark when done."""
    time.sleep(0.15)
    with open(os.environ["SWEEP_TEST_DONE"], "a") as f:
        f.write(f"{spec.run_id}\n")
    return {"engine.value": spec.seed}


MOMENTS = [("before", 1, signal.SIGTERM), ("after", 1, signal.SIGTERM), ("before", 2, signal.SIGTERM),
           ("after", 3, signal.SIGTERM), ("before", 4, signal.SIGTERM), ("after", 5, signal.SIGTERM),
           ("after", 2, signal.SIGINT), ("before", 3, signal.SIGHUP),
           ("timer", 0.0, signal.SIGTERM), ("timer", 0.02, signal.SIGTERM), ("timer", 0.2, signal.SIGTERM),
           ("timer", 0.4, signal.SIGTERM)]


@pytest.mark.parametrize(("when", "at", "sig"), MOMENTS, ids=[f"{w}-{a}-{s.name}" for w, a, s in MOMENTS])
def test_a_stop_signal_at_any_moment_interrupts_the_sweep_and_keeps_finished_rows(tmp_path, monkeypatch, when, at,
                                                                                  sig):
    from flock_mav.sweep import engine_run

    monkeypatch.setattr(engine_run, "execute", _fake_execute)
    done_file = tmp_path / "done"
    done_file.touch()
    monkeypatch.setenv("SWEEP_TEST_DONE", str(done_file))
    out = tmp_path / "out"
    stream = io.StringIO()
    sweep = _sweep(tmp_path)
    _ARMED.update(when=when, fork=at, sig=sig, pid=os.getpid(), seen=0)
    missed: list[int] = []

    def spare(signum, frame):  # the handler before the sweep: set, as a background job may have it ignored
        missed.append(signum)

    original = signal.signal(sig, spare)
    try:
        with pytest.raises(KeyboardInterrupt):
            run_sweep(sweep, out, LocalPool(2), stream=stream, interval_s=0)
        restored = signal.getsignal(sig)
    finally:
        timer = _ARMED.get("timer")
        _ARMED.clear()
        if timer:
            timer.join()
        signal.signal(sig, original)
    assert missed == [] and restored is spare  # the sweep's handler had it, and is gone again
    assert "sweep sig: interrupted; " in stream.getvalue() and "--resume" in stream.getvalue()
    rows = ResultsTable(out / RESULTS).rows
    done = set(done_file.read_text().split())
    assert len(rows) < RUNS and all(r["status"] == "ok" for r in rows)
    assert {r["run_id"] for r in rows} <= done  # a row only for a run that finished, none for a stopped one
    assert multiprocessing.active_children() == []  # every worker stopped and reaped
    if (when, at) == ("after", 3):
        outcome = run_sweep(sweep, out, LocalPool(2), resume=True, stream=io.StringIO())
        assert outcome.ok == RUNS - len(rows) and len(ResultsTable(out / RESULTS).rows) == RUNS


def test_a_signal_ignored_before_the_sweep_stays_ignored(tmp_path, monkeypatch):
    """`nohup flock-mav sweep ...`: SIGHUP was ignored, so a closed terminal does not stop the sweep."""
    from flock_mav.sweep import engine_run

    monkeypatch.setattr(engine_run, "execute", _fake_execute)
    done_file = tmp_path / "done"
    monkeypatch.setenv("SWEEP_TEST_DONE", str(done_file))
    original = signal.signal(signal.SIGHUP, signal.SIG_IGN)
    _ARMED.update(when="after", fork=2, sig=signal.SIGHUP, pid=os.getpid(), seen=0)
    try:
        outcome = run_sweep(_sweep(tmp_path), tmp_path / "out", LocalPool(2), stream=io.StringIO())
        after = signal.getsignal(signal.SIGHUP)
    finally:
        _ARMED.clear()
        signal.signal(signal.SIGHUP, original)
    assert outcome.ok == RUNS and after == signal.SIG_IGN
