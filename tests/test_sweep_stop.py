"""A stopped sweep stops its workers all at once: SIGTERM to every worker, one shared grace, then SIGKILL
to those that ignored it (not N workers one after another, N graces)."""

import io
import multiprocessing
import os
import signal
import threading
import time
from pathlib import Path

import pytest

from flock_mav.sweep import local
from flock_mav.sweep.driver import run_sweep
from flock_mav.sweep.spec import parse_sweep

WORKERS = 3
GRACE_S = 1.0


def _stubborn_execute(spec, run_dir):
    """A run that ignores SIGTERM (forked workers inherit this stand-in for the engine)."""
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    Path(os.environ["SWEEP_TEST_READY"], str(spec.run_id)).touch()
    time.sleep(120)
    return {}


def test_a_stopped_sweep_terminates_every_worker_before_it_kills_any(tmp_path, monkeypatch):
    from flock_mav.sweep import engine_run

    monkeypatch.setattr(engine_run, "execute", _stubborn_execute)
    ready = tmp_path / "ready"
    ready.mkdir()
    monkeypatch.setenv("SWEEP_TEST_READY", str(ready))
    monkeypatch.setattr(local, "STOP_GRACE_S", GRACE_S)
    real_killpg = os.killpg
    sent: list[tuple[int, int]] = []

    def killpg(pgid: int, sig: int) -> None:
        sent.append((pgid, sig))
        real_killpg(pgid, sig)

    monkeypatch.setattr(os, "killpg", killpg)
    raw = {"name": "stubborn", "seeds": WORKERS, "base": {"algorithm": "move-right", "n": 3, "activations": 10},
           "vary": {"k": [1]}, "metrics": {"sources": ["engine"]}}
    sweep = parse_sweep(raw, str(tmp_path / "s.toml"))
    stopped_at: list[float] = []

    def stop_when_all_run() -> None:
        deadline = time.monotonic() + 60
        while len(list(ready.iterdir())) < WORKERS and time.monotonic() < deadline:
            time.sleep(0.05)
        stopped_at.append(time.monotonic())
        os.kill(os.getpid(), signal.SIGTERM)

    stopper = threading.Thread(target=stop_when_all_run)
    stopper.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            run_sweep(sweep, tmp_path / "out", local.LocalPool(WORKERS), stream=io.StringIO(), interval_s=0)
        took = time.monotonic() - stopped_at[0]
    finally:
        stopper.join()
        for child in multiprocessing.active_children():  # never leave a worker behind, whatever happened
            real_killpg(child.pid, signal.SIGKILL)
            child.join()
    print(f"{WORKERS} workers ignoring SIGTERM, grace {GRACE_S:g} s: stopped {took:.2f} s after the signal")
    assert len({pgid for pgid, _ in sent}) == WORKERS
    assert [sig for _, sig in sent] == [signal.SIGTERM] * WORKERS + [signal.SIGKILL] * WORKERS
    assert multiprocessing.active_children() == []
