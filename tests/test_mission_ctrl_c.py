"""What a user sees after Ctrl-C: one line and exit 130 while the command is still importing; during a
flight, a line as soon as every process has ended, then the summary, which says `interrupted by SIGINT` and
how long its review took."""

import json
import signal
import subprocess
import sys
import time

import pytest
from mission_proc import RunProc, write_mission

from flock_mav.mission.run_cmd import evaluate, format_summary, summary_document
from flock_mav.mission.runner import RunState
from flock_mav.mission.spec import parse_mission

STOP_BOUND_S = 5.0
"""The processes end within about a second; asserted with room for a loaded 2-core machine."""

# Ctrl-C arrives while `flock-mav run` imports its module (numpy, scipy, MAVSDK: about a second)
CTRL_C_DURING_IMPORT = """
import importlib, os, signal, sys
from flock_mav import cli
real_import = importlib.import_module
def import_module(name, *args):
    if name == "flock_mav.mission.run_cmd":
        os.kill(os.getpid(), signal.SIGINT)
    return real_import(name, *args)
cli.importlib.import_module = import_module
sys.exit(cli.main(["run", "no-such-mission.toml"]))
"""


def test_ctrl_c_while_the_command_imports_prints_one_line_and_exits_130(tmp_path):
    p = subprocess.run([sys.executable, "-c", CTRL_C_DURING_IMPORT], capture_output=True, text=True, timeout=60,
                       cwd=tmp_path, check=False)
    assert p.returncode == 130, p.stderr
    assert p.stderr == "flock-mav run: interrupted\n"


def _mission(tmp_path):
    return parse_mission({"name": "m", "duration_s": 5, "vehicles": {"count": 2, "layout": "line", "spacing_m": 5,
                                                                      "altitude_m": 5},
                          "algorithm": {"name": "move-right"}, "schedule": {"kind": "free", "rate_hz": 2}},
                         str(tmp_path / "m.toml"))


def test_an_interrupted_run_reads_interrupted_by_its_signal(tmp_path):
    m = _mission(tmp_path)
    state = RunState(tmp_path, handover_t_s=3.0, interrupted="SIGINT", signals=["SIGINT"], wall_s=4.2, review_s=1.5)
    assert evaluate(m, state, None)["completed"] == {"ok": False, "value": "interrupted by SIGINT"}
    text = format_summary(summary_document(m, state))
    assert "FAIL  completed                    interrupted by SIGINT" in text
    assert "(4.2 s wall, review 1.5 s)" in text.splitlines()[0]
    ok = evaluate(m, RunState(tmp_path, handover_t_s=3.0), None)["completed"]
    assert ok == {"ok": True, "value": "ok"}


@pytest.mark.slow
def test_ctrl_c_in_flight_says_so_when_every_process_has_ended_then_gives_the_summary(tmp_path):
    run = RunProc(write_mission(tmp_path, 120), tmp_path / "run")
    try:
        run.wait_line("handover to the agents")
        time.sleep(2.0)
        assert run.children(), "the runner has no children in flight: nothing was tested"
        t0 = time.monotonic()
        run.signal(signal.SIGINT)
        run.wait_line("stopped; reviewing the logs for the summary", timeout_s=30)
        stopped_s = time.monotonic() - t0
        assert run.leftovers() == [], "the line came before every process had ended"
        code = run.wait(60)
        done_s = time.monotonic() - t0
        text = run.output()
        print(f"SIGINT to every process ended: {stopped_s:.2f} s; to the summary written: {done_s:.2f} s")
        assert stopped_s < STOP_BOUND_S, text
        assert code == 1, text
        assert text.index("stopped; reviewing") < text.index("mission slice: FAILED"), text
        assert "interrupted by SIGINT" in text
        summary = json.loads((run.out / "summary.json").read_text())
        assert summary["criteria"]["completed"]["value"] == "interrupted by SIGINT"
        assert 0 < summary["review_s"] < done_s
    finally:
        run.cleanup()
