"""The shipped SITL sweep, run small: two free-running F_T missions side by side through the real
mission runner (simulator, agent processes, MAVSDK), each on ports of its own, their summary.json and
review's metrics as the rows."""

import contextlib
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from flock_mav.sweep.driver import RESULTS
from flock_mav.sweep.table import ResultsTable

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.slow
def test_free_running_sweep_flies_a_mission_per_run_and_reports(tmp_path):
    out = tmp_path / "fr"
    args = [str(ROOT / "sweeps/free-running-k.toml"), "--out", str(out), "--seeds", "1", "--workers", "2",
            "--keep", "all", "--set", "schedule.rate_spread=[0.0, 0.6]", "--set", "schedule.k=[2]",
            "--set", "duration_s=10", "--set", 'faults=[{kind = "crash", vehicle = 2, at_s = 4}]',
            "--set", "schedule.speedup=5"]
    p = subprocess.run([sys.executable, "-m", "flock_mav", "sweep", *args], capture_output=True, text=True,
                       timeout=400, cwd=ROOT, check=False)
    assert p.returncode == 0, p.stdout + p.stderr
    rows = ResultsTable(out / RESULTS).rows
    assert sorted(r["param.schedule.rate_spread"] for r in rows) == [0.0, 0.6]
    ports = []
    for row in rows:
        assert row["status"] == "ok" and row["param.schedule.k"] == 2, row["error"]
        assert row["mission.criteria.completed.ok"] is True and row["mission.landed.count"] == 5
        assert row["review.schedule.assumed_k"] == 2 and row["review.schedule.realized_k"] >= 1
        assert row["review.schedule.k_respected"] == (row["review.schedule.realized_k"] <= 2)
        assert row["review.detection.detections.count"] == 5  # the crash, seen by each of the 5 correct agents
        assert row["review.detection.mistakes_total"] is not None
        ready = json.loads((out / "runs" / row["run_id"] / "run" / "ready.json").read_text())
        ports.append({ready["control_port"], *(v[k] for v in ready["vehicles"] for k in ("ground_port",
                                                                                          "companion_port"))})
    assert len(ports[0]) == 13 and not ports[0] & ports[1]  # the two runs flew at once, on ports of their own
    out_ps = subprocess.run(["ps", "-eo", "args"], capture_output=True, text=True, check=True).stdout
    assert str(out) not in out_ps  # no simulator or agent left behind
    rep = subprocess.run([sys.executable, "-m", "flock_mav", "sweep", "report", str(out)], capture_output=True,
                         text=True, timeout=120, cwd=ROOT, check=False)
    assert rep.returncode == 0 and "schedule.rate_spread=0.6 schedule.k=2: 1/1 ok" in rep.stdout
    assert len(list((out / "report").glob("*.png"))) == 5


def test_a_mission_that_fails_at_start_up_is_a_failed_row_with_its_cause(tmp_path):
    """The simulator refuses to start (a stand-in `sim_vehicle` found first on PYTHONPATH): the row says
    so, with the exit code of `flock-mav run` and the simulator's own words."""
    shadow = tmp_path / "shadow" / "sim_vehicle"
    shadow.mkdir(parents=True)
    (shadow / "__init__.py").write_text("")
    (shadow / "__main__.py").write_text('import sys\nprint("sim-vehicle: error: world refused (test stand-in)", '
                                        'file=sys.stderr)\nsys.exit(3)\n')
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(shadow.parent), *filter(None, [os.environ.get(
        "PYTHONPATH")])])}
    out = tmp_path / "bad"
    p = subprocess.run([sys.executable, "-m", "flock_mav", "sweep", str(ROOT / "sweeps/free-running-k.toml"), "--out",
                        str(out), "--seeds", "1", "--workers", "1", "--set", "schedule.rate_spread=[0.0]", "--set",
                        "schedule.k=[2]"], capture_output=True, text=True, timeout=120, cwd=tmp_path, env=env,
                       check=False)
    assert p.returncode == 1, p.stdout + p.stderr
    (row,) = ResultsTable(out / RESULTS).rows
    assert row["status"] == "failed"
    assert "world refused (test stand-in)" in row["error"]  # the simulator's own words
    assert "flock-mav run exited with code " in row["error"] and "exited with code 3" in row["error"]
    assert "no tlog" not in row["error"], row["error"]


@pytest.mark.slow
def test_a_retried_run_flies_again_in_its_own_used_run_folder(tmp_path):
    """`--retry-failed` re-runs a failed row into the folder its first try left: the sweep owns that folder,
    so `flock-mav run` is told to replace it (a used folder is otherwise refused)."""
    shadow = tmp_path / "shadow" / "sim_vehicle"
    shadow.mkdir(parents=True)
    (shadow / "__init__.py").write_text("")
    (shadow / "__main__.py").write_text("import sys\nsys.exit(3)\n")
    args = [sys.executable, "-m", "flock_mav", "sweep", str(ROOT / "sweeps/free-running-k.toml"), "--out",
            str(tmp_path / "retry"), "--seeds", "1", "--workers", "1", "--set", "schedule.rate_spread=[0.0]",
            "--set", "schedule.k=[2]", "--set", "duration_s=5", "--set", "schedule.speedup=5",
            "--set", "faults=[{kind = \"crash\", vehicle = 2, at_s = 3}]"]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(shadow.parent), *filter(None, [os.environ.get(
        "PYTHONPATH")])])}
    first = subprocess.run(args, capture_output=True, text=True, timeout=120, cwd=tmp_path, env=env, check=False)
    assert first.returncode == 1, first.stdout + first.stderr
    (row,) = ResultsTable(tmp_path / "retry" / RESULTS).rows
    assert row["status"] == "failed" and (tmp_path / "retry" / "runs" / row["run_id"] / "run").is_dir()
    again = subprocess.run([*args, "--resume", "--retry-failed"], capture_output=True, text=True, timeout=300,
                           cwd=ROOT, check=False)
    assert again.returncode == 0, again.stdout + again.stderr
    (row,) = ResultsTable(tmp_path / "retry" / RESULTS).rows
    assert row["status"] == "ok", row["error"]


def test_leftovers_are_the_processes_naming_the_run_folder_not_a_file_beside_it(tmp_path):
    """A user's `tail -f .../run.log` beside the run folder `.../run` is not the run's (whole arguments match)."""
    from flock_mav import procfs
    from flock_mav.sweep.mission_run import kill_leftovers

    out = tmp_path / "run"
    args = {"sim": str(out / "world.tlog"), "agent": f"--log={out}/agents/agent000.jsonl", "runner": str(out),
            "tail": f"{out}.log", "other": f"{out}2/world.tlog"}
    procs = {name: subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)", arg])
             for name, arg in args.items()}
    try:
        deadline = time.monotonic() + 10
        while not all(procfs.argv(p.pid)[-1:] == [args[n]] for n, p in procs.items()):  # each one exec'd
            assert time.monotonic() < deadline
            time.sleep(0.01)
        killed = kill_leftovers(out)
        for p in procs.values():
            with contextlib.suppress(subprocess.TimeoutExpired):
                p.wait(0.5 if p.pid in killed else 0.0)
        assert sorted(killed) == sorted(procs[n].pid for n in ("sim", "agent", "runner"))
        assert procs["tail"].poll() is None and procs["other"].poll() is None
    finally:
        for p in procs.values():
            p.kill()
            p.wait()
