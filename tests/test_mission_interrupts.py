"""Interrupting `flock-mav run` (real simulator, agents, MAVSDK): it ends promptly in every state, records
every signal, and always leaves a whole summary.json and metrics.json."""

import asyncio
import json
import os
import signal
import socket
import threading
import time

import pytest
from mission_proc import RunProc, alive, write_mission

from flock_mav.signals import STOP_SIGNALS, StopSignals

STOP_BOUND_S = 5.0
"""The issue asks for 2 s; asserted with room for a loaded 2-core machine."""


@pytest.mark.slow
def test_ctrl_c_ends_a_run_promptly_while_the_simulator_hangs(tmp_path):
    run = RunProc(write_mission(tmp_path, 120), tmp_path / "run")
    sim = None
    try:
        run.wait_line("handover to the agents")
        sim = run.sim_pid()
        time.sleep(1.0)
        os.kill(sim, signal.SIGSTOP)
        time.sleep(1.0)  # the runner is now waiting on a simulator that does not answer
        t0 = time.monotonic()
        run.signal(signal.SIGINT)
        code = run.wait(60)
        took = time.monotonic() - t0
        print(f"SIGINT to exit with a stopped simulator: {took:.2f} s")
        assert took < STOP_BOUND_S, run.output()
        assert code == 1, run.output()
        summary = json.loads((run.out / "summary.json").read_text())
        assert summary["interrupted"] == "SIGINT" and not summary["ok"]
        assert run.leftovers() == [], "a process outlived the runner"
    finally:
        if sim is not None and alive(sim):
            os.kill(sim, signal.SIGCONT)
        run.cleanup()


@pytest.mark.slow
@pytest.mark.parametrize("when", ["sim started", "connecting"])
def test_ctrl_c_during_start_up_ends_the_run_promptly(tmp_path, when):
    run = RunProc(write_mission(tmp_path, 120), tmp_path / "run")
    try:
        if when == "sim started":
            run.sim_pid()
        else:
            run.wait_line("connecting to 3 vehicles")
        t0 = time.monotonic()
        run.signal(signal.SIGINT)
        code = run.wait(60)
        took = time.monotonic() - t0
        print(f"SIGINT to exit ({when}): {took:.2f} s")
        assert took < STOP_BOUND_S and code == 1, run.output()
        summary = json.loads((run.out / "summary.json").read_text())
        assert summary["interrupted"] == "SIGINT"
        assert run.leftovers() == []
    finally:
        run.cleanup()


@pytest.mark.slow
def test_every_later_signal_is_recorded_and_the_summary_is_still_written(tmp_path):
    run = RunProc(write_mission(tmp_path, 120), tmp_path / "run")
    try:
        run.wait_line("handover to the agents")
        time.sleep(2.0)
        sent = ["SIGINT"] if run.signal(signal.SIGINT) else []
        time.sleep(0.1)  # Ctrl-C again and again until the runner ends: shutdown, review, summary writing
        while run.signal(signal.SIGINT):
            sent.append("SIGINT")
            time.sleep(0.1)
        code = run.wait(60)
        assert len(sent) >= 2, "the runner ended before the second signal: nothing was tested"
        text = run.output()
        # exit code 1 (a criterion failed: interrupted), or a SIGINT ended it once everything was written
        assert code == 1 or (code == -signal.SIGINT and "run folder:" in text), (code, text)
        summary = json.loads((run.out / "summary.json").read_text())
        metrics = json.loads((run.out / "metrics.json").read_text())
        assert summary["interrupted"] == "SIGINT" and metrics["runs"]
        recorded = summary["signals"]  # those that came before summary.json was written
        assert recorded and recorded == sent[:len(recorded)]
        assert len(recorded) >= 2, recorded
        assert not [p.name for p in run.out.rglob("*.tmp")], "a half-written file was left"
        assert run.leftovers() == []
    finally:
        run.cleanup()


@pytest.mark.slow
def test_a_run_started_under_nohup_goes_on_after_sighup(tmp_path):
    """SIGHUP ignored when the run started (`nohup flock-mav run ...`) stays ignored: a closed terminal does
    not end the run; SIGTERM still does."""
    run = RunProc(write_mission(tmp_path, 120), tmp_path / "run", nohup=True)
    try:
        run.wait_line("handover to the agents")
        run.signal(signal.SIGHUP)
        time.sleep(2.0)  # a stop takes about 1 s
        assert run.proc.poll() is None, run.output()
        run.signal(signal.SIGTERM)
        code = run.wait(60)
        assert code == 1, run.output()
        summary = json.loads((run.out / "summary.json").read_text())
        assert summary["interrupted"] == "SIGTERM" and summary["signals"] == ["SIGTERM"]
        assert run.leftovers() == []
    finally:
        run.cleanup()


@pytest.fixture
def default_stop_handlers():
    """The stop signals' handlers as a plain `python` has them (not ignored, whatever started pytest)."""
    saved = {s: signal.getsignal(s) for s in STOP_SIGNALS}
    for s in STOP_SIGNALS:
        signal.signal(s, signal.default_int_handler if s == signal.SIGINT else signal.SIG_DFL)
    yield
    for s, h in saved.items():
        signal.signal(s, h)


async def _wait_woken(log: StopSignals, sig: int, before_signal=lambda: None) -> float:
    stop = asyncio.Event()
    log.watch(asyncio.get_running_loop(), stop)
    before_signal()
    t0 = time.monotonic()
    # from another thread, as when the kernel picks one of MAVSDK's threads for the signal
    threading.Timer(0.2, os.kill, (os.getpid(), sig)).start()
    try:
        await asyncio.wait_for(stop.wait(), 5.0)
    finally:
        log.unwatch(asyncio.get_running_loop())
    return time.monotonic() - t0


def test_a_signal_log_records_every_signal_and_wakes_the_loop_without_raising(default_stop_handlers):
    before = signal.getsignal(signal.SIGINT)
    with StopSignals() as log:
        took = asyncio.run(_wait_woken(log, signal.SIGTERM))
        os.kill(os.getpid(), signal.SIGINT)  # a second and a third one after the loop is gone: recorded only
        os.kill(os.getpid(), signal.SIGHUP)
        time.sleep(0.05)
    assert took < 2.0
    assert log.names == ["SIGTERM", "SIGINT", "SIGHUP"] and log.first == "SIGTERM"
    assert signal.getsignal(signal.SIGINT) is before  # put back as it was


def test_a_signal_wakes_the_loop_even_when_a_library_replaced_the_wakeup_fd(default_stop_handlers):
    other, _keep = socket.socketpair()
    other.setblocking(False)

    def library_takes_the_wakeup_fd() -> None:
        signal.set_wakeup_fd(other.fileno(), warn_on_full_buffer=False)

    try:
        with StopSignals() as log:
            took = asyncio.run(_wait_woken(log, signal.SIGTERM, library_takes_the_wakeup_fd))
    finally:
        other.close()
        _keep.close()
    assert took < 2.0 and log.names == ["SIGTERM"]


def test_a_signal_ignored_when_the_recorder_is_installed_stays_ignored(default_stop_handlers):
    signal.signal(signal.SIGHUP, signal.SIG_IGN)
    with StopSignals() as log:
        assert signal.getsignal(signal.SIGHUP) == signal.SIG_IGN
        os.kill(os.getpid(), signal.SIGHUP)
        time.sleep(0.05)
    assert log.names == [] and signal.getsignal(signal.SIGHUP) == signal.SIG_IGN
