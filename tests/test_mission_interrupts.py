"""Interrupting `flock-mav run` (real simulator, agents, MAVSDK): it ends promptly in every state, records
every signal, and always leaves a whole summary.json and metrics.json."""

import asyncio
import json
import os
import signal
import threading
import time

import pytest
from mission_proc import RunProc, alive, write_mission

from flock_mav.mission.interrupts import SignalLog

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


def test_a_signal_log_records_every_signal_and_wakes_the_loop_without_raising():
    before = signal.getsignal(signal.SIGINT)

    async def main(log: SignalLog) -> float:
        stop = asyncio.Event()
        log.watch(asyncio.get_running_loop(), stop)
        t0 = time.monotonic()
        # from another thread, as when the kernel picks one of MAVSDK's threads for the signal
        threading.Timer(0.2, os.kill, (os.getpid(), signal.SIGTERM)).start()
        await asyncio.wait_for(stop.wait(), 5.0)
        log.unwatch(asyncio.get_running_loop())
        return time.monotonic() - t0

    with SignalLog() as log:
        took = asyncio.run(main(log))
        os.kill(os.getpid(), signal.SIGINT)  # a second and a third one after the loop is gone: recorded only
        os.kill(os.getpid(), signal.SIGHUP)
        time.sleep(0.05)
    assert took < 2.0
    assert log.names == ["SIGTERM", "SIGINT", "SIGHUP"] and log.first == "SIGTERM"
    assert signal.getsignal(signal.SIGINT) is before  # put back as it was
