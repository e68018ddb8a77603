"""Sweeps on the process pool: the shipped engine sweeps run small through the CLI, their rows hold
the metrics code's own figures, a failed run is a row, an interrupted sweep keeps what it finished
and `--resume` completes it."""

import csv
import io
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from flock_mav.sweep.driver import RESULTS, run_sweep
from flock_mav.sweep.expand import expand
from flock_mav.sweep.local import LocalPool
from flock_mav.sweep.spec import load_sweep, parse_sweep
from flock_mav.sweep.table import ResultsTable, comparable

ROOT = Path(__file__).resolve().parent.parent
FT_SMALL = ["--seeds", "1", "--set", "k=[1, 2]", "--set", "n=[4]", "--set", "activations=400"]


def _cli(*args: str, timeout: float = 240) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "flock_mav", "sweep", *args], capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT, check=False)


def _leftovers(marker: str) -> list[str]:
    out = subprocess.run(["ps", "-eo", "pid,args"], capture_output=True, text=True, check=True).stdout
    return [line for line in out.splitlines() if marker in line and "ps -eo" not in line]


def test_ft_sweep_runs_small_with_the_metrics_codes_figures_and_reports(tmp_path):
    out = tmp_path / "ft"
    p = _cli(str(ROOT / "sweeps/ft-k-n.toml"), "--out", str(out), "--workers", "2", *FT_SMALL)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "4 runs" in p.stderr and "4 ok, 0 failed" in p.stderr
    rows = ResultsTable(out / RESULTS).rows
    assert sorted((r["param.k"], r["param.crashes"]) for r in rows) == [(1, 0), (1, 1), (2, 0), (2, 1)]
    assert all(r["status"] == "ok" and r["error"] is None for r in rows)
    for r in rows:  # Theorem 2 and Lemma 2 as the metrics code measures them
        assert r["alg.false_suspicions"] == 0
        if r["param.crashes"]:
            assert r["alg.detection_worst_latency"] <= r["alg.detection_bound_threshold"]
            assert r["review.detection.all_within_bound"] is True
            assert r["review.detection.mistakes_total"] == 0
        assert r["engine.collisions"] == 0 and r["review.safety.min_separation.distance_m"] > 0
    # a row is what ft_claims says of the same run, rebuilt from its parameters and seed alone
    from flock_mav.lcm.engine import run as run_engine
    from flock_mav.metrics.ft_claims import claims
    from flock_mav.sweep.engine_run import build_config

    sweep = load_sweep(ROOT / "sweeps/ft-k-n.toml", ["k=[2]", "n=[4]", "crashes=[1]", "activations=400"], seeds=1)
    (spec,) = expand(sweep)
    cfg = build_config(spec)
    mine = claims(run_engine(cfg).events, cfg)
    row = next(r for r in rows if r["run_id"] == spec.run_id)
    for key in ("detection_worst_latency", "false_suspicions", "time_to_form", "final_error_m", "rank_checked"):
        assert row[f"alg.{key}"] == mine[key], key

    rep = _cli("report", str(out))
    assert rep.returncode == 0, rep.stdout + rep.stderr
    assert "k=2 n=4 crashes=1: 1/1 ok" in rep.stdout and "alg.detection_worst_latency" in rep.stdout
    pngs = sorted((out / "report").glob("*.png"))
    assert len(pngs) == 6 and all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in pngs)
    summary = list(csv.DictReader(io.StringIO((out / "report" / "summary.csv").read_text())))
    latency = [s for s in summary if s["metric"] == "alg.detection_worst_latency" and s["param.crashes"] == "1"]
    assert {(s["param.k"], float(s["mean"])) for s in latency} == {
        (str(r["param.k"]), float(r["alg.detection_worst_latency"])) for r in rows if r["param.crashes"] == 1}


def test_adaptive_sweep_runs_small_with_the_flocking_summarys_figures(tmp_path):
    out = tmp_path / "ad"
    p = _cli(str(ROOT / "sweeps/adaptive-range.toml"), "--out", str(out), "--seeds", "1", "--set",
             'algorithm=["adaptive", "olfati-saber"]', "--set", "desired_distance_m=[1.5]", "--set",
             "sensing_range_m=[2.5]", "--set", "rounds=10")
    assert p.returncode == 0, p.stdout + p.stderr
    rows = {r["param.algorithm"]: r for r in ResultsTable(out / RESULTS).rows}
    assert set(rows) == {"adaptive", "olfati-saber"}
    from flock_mav.lcm.engine import run as run_engine
    from flock_mav.lcm.flocking_summary import flocking_summary
    from flock_mav.sweep.engine_run import build_config

    sweep = load_sweep(ROOT / "sweeps/adaptive-range.toml", ['algorithm=["adaptive"]', "desired_distance_m=[1.5]",
                                                              "sensing_range_m=[2.5]", "rounds=10"], seeds=1)
    (spec,) = expand(sweep)
    cfg = build_config(spec)
    assert cfg.sensing_range_m == 2.5 and cfg.params.range_m == 2.5 and len(cfg.obstacles) == 3
    mine = flocking_summary(run_engine(cfg).events, cfg)
    for key in ("robot_collisions", "obstacle_collisions", "distance_error_mean_m", "groups", "progress_m"):
        assert rows["adaptive"][f"alg.{key}"] == mine[key], key
    assert rows["adaptive"]["review.flocking.groups_final"] is not None
    assert _cli("report", str(out)).returncode == 0


def _patched_sweep(tmp_path, seeds, timeout_s=None):
    raw = {"name": "p", "seeds": seeds, "base": {"algorithm": "move-right", "n": 3, "activations": 10},
           "vary": {"k": [1]}, "metrics": {"sources": ["engine"]}}
    if timeout_s:
        raw["timeout_s"] = timeout_s
    return parse_sweep(raw, str(tmp_path / "p.toml"))


def _fake_execute(spec, run_dir):
    """Stands in for the engine (forked workers inherit it): one outcome per seed."""
    marker = Path(os.environ["SWEEP_TEST_CALLS"])
    with open(marker, "a") as f:
        f.write(f"{spec.seed}\n")
    if spec.seed == 1:
        raise RuntimeError("boom\non two lines")
    if spec.seed == 2:
        os._exit(3)
    if spec.seed == 3:
        time.sleep(60)
    return {"engine.value": spec.seed * 10}


def test_a_failed_run_is_a_row_with_its_error_and_the_sweep_goes_on(tmp_path, monkeypatch):
    from flock_mav.sweep import engine_run

    monkeypatch.setattr(engine_run, "execute", _fake_execute)
    monkeypatch.setenv("SWEEP_TEST_CALLS", str(tmp_path / "calls"))
    stream = io.StringIO()
    out = tmp_path / "out"
    outcome = run_sweep(_patched_sweep(tmp_path, 5, timeout_s=1.5), out, LocalPool(2), stream=stream, interval_s=0)
    assert (outcome.ok, outcome.failed, outcome.timeout) == (2, 2, 1) and not outcome.all_ok
    rows = {r["seed"]: r for r in ResultsTable(out / RESULTS).rows}
    assert sorted(rows) == [0, 1, 2, 3, 4]
    assert rows[0]["status"] == "ok" and rows[0]["engine.value"] == 0 and rows[4]["engine.value"] == 40
    assert rows[1]["status"] == "failed" and rows[1]["error"] == "RuntimeError: boom | on two lines"
    assert "RuntimeError: boom" in (out / "runs" / rows[1]["run_id"] / "error.txt").read_text()
    assert rows[2]["status"] == "failed" and "exited with code 3 before reporting" in rows[2]["error"]
    assert rows[3]["status"] == "timeout" and rows[3]["wall_s"] >= 1.5
    assert "  failed: k=1 seed=1: RuntimeError: boom | on two lines" in stream.getvalue()
    assert "2 ok, 2 failed, 1 timed out" in stream.getvalue()
    assert not (out / "runs" / rows[0]["run_id"]).exists()  # an ok run keeps no files by default


def test_resume_runs_only_what_has_no_row_and_refuses_another_plan(tmp_path, monkeypatch):
    from flock_mav.sweep import engine_run

    calls = tmp_path / "calls"
    monkeypatch.setattr(engine_run, "execute", _fake_execute)
    monkeypatch.setenv("SWEEP_TEST_CALLS", str(calls))
    out = tmp_path / "out"
    sweep = _patched_sweep(tmp_path, [0, 1, 4, 5])
    run_sweep(sweep, out, LocalPool(2), stream=io.StringIO())
    first = {r["run_id"]: r for r in ResultsTable(out / RESULTS).rows}
    assert sorted(int(x) for x in calls.read_text().split()) == [0, 1, 4, 5]
    gone = next(r["run_id"] for r in first.values() if r["seed"] == 5)
    ResultsTable(out / RESULTS).drop([gone])  # as if the sweep had stopped before seed 5 finished
    calls.unlink()
    with pytest.raises(Exception, match="already holds sweep 'p'.*--resume"):
        run_sweep(sweep, out, LocalPool(2), stream=io.StringIO())
    outcome = run_sweep(sweep, out, LocalPool(2), resume=True, stream=io.StringIO())
    assert calls.read_text().split() == ["5"] and outcome.finished_before == 3
    again = {r["run_id"]: r for r in ResultsTable(out / RESULTS).rows}
    assert set(again) == set(first) and comparable(again[gone]) == comparable(first[gone])
    calls.unlink()
    run_sweep(sweep, out, LocalPool(2), resume=True, retry_failed=True, stream=io.StringIO())
    assert calls.read_text().split() == ["1"]  # only the failed run ran again
    with pytest.raises(Exception, match="runs changed since this folder was started"):
        run_sweep(_patched_sweep(tmp_path, [0, 1, 4, 5, 6]), out, LocalPool(2), resume=True, stream=io.StringIO())


def test_sigterm_keeps_finished_rows_stops_the_workers_and_resume_completes(tmp_path):
    out = tmp_path / "int"
    args = [str(ROOT / "sweeps/ft-k-n.toml"), "--out", str(out), "--workers", "1", "--seeds", "2", "--set",
            "k=[1]", "--set", "n=[4, 5, 6]", "--set", "crashes=[0]", "--set", "activations=300"]
    proc = subprocess.Popen([sys.executable, "-m", "flock_mav", "sweep", *args], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    results = out / RESULTS
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if results.exists() and len(ResultsTable(results).rows) >= 1:
            break
        time.sleep(0.1)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "interrupted" in err and "--resume" in err
    kept = {r["run_id"]: r for r in ResultsTable(results).rows}
    assert 1 <= len(kept) < 6 and all(r["status"] == "ok" for r in kept.values())
    assert _leftovers(str(out)) == []
    p = _cli(*args, "--resume")
    assert p.returncode == 0, p.stderr
    assert f"{len(kept)} already finished; {6 - len(kept)} to run" in p.stderr
    rows = ResultsTable(results).rows
    assert len(rows) == 6 and len({r["run_id"] for r in rows}) == 6
    assert all(comparable(next(r for r in rows if r["run_id"] == rid)) == comparable(row) for rid, row in kept.items())


def test_a_closed_stderr_never_stops_the_sweep(tmp_path):
    """`flock-mav sweep ... 2>&1 | head -1`: progress written after the reader left must not end the sweep."""
    out = tmp_path / "bp"
    proc = subprocess.Popen([sys.executable, "-m", "flock_mav", "sweep", str(ROOT / "sweeps/ft-k-n.toml"), "--out",
                             str(out), "--workers", "2", "--progress-every", "0", *FT_SMALL], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
    assert proc.stdout is not None
    first = proc.stdout.readline()
    proc.stdout.close()  # as `head -1` does after its line
    assert first.startswith(b"sweep ft-k-n: ")
    assert proc.wait(240) == 0
    rows = ResultsTable(out / RESULTS).rows
    assert len(rows) == 4 and all(r["status"] == "ok" for r in rows)


def test_cli_errors_name_the_file_field_and_rule(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "b"\n[base]\nalgorithm = "ft"\n[vary]\nn = [3]\ncrashes = [1]\n')
    p = _cli(str(bad), "--out", str(tmp_path / "o"))
    assert p.returncode == 2
    assert f"{bad}: vary.crashes: crashes: at most n-3 = 0 crashes" in p.stderr
    assert "(run n=3 crashes=1 seed=0)" in p.stderr
    assert not (tmp_path / "o").exists()  # nothing was started
    assert "does not apply" in _cli("report", str(tmp_path), "--ray", "auto").stderr
    assert "not a sweep results folder" in _cli("report", str(tmp_path)).stderr
