"""One SITL mission of a sweep: resolved settings -> mission file -> `flock-mav run` -> metric columns.

The mission is flown by the real mission runner in its own process (simulator, agents, MAVSDK), which
picks free ports itself (the simulator starts with --base-port 0), so runs side by side on one node
never collide. Its summary.json and review's metrics.json are the run's figures. It is on the worker's
lifeline (`flock_mav.lifeline`): if the worker dies without stopping it, it stops itself, and with it
the simulator and agents.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from flock_mav import procfs, signals
from flock_mav.errors import FlockMavError
from flock_mav.lifeline import Lifeline
from flock_mav.mission.spec import Mission, MissionError, parse_mission
from flock_mav.sweep.collect import mission_columns, review_columns
from flock_mav.sweep.expand import RunSpec
from flock_mav.sweep.spec import SweepError, unflatten
from flock_mav.sweep.toml_write import dumps

STOP_GRACE_S = 60.0
"""After SIGTERM the mission runner lands nothing and stops every process it started; this long."""
WAIT_STEP_S = 0.2
"""How often a worker waiting for its mission looks for a stop signal."""
RUN_EXIT_CODES = (0, 1)
"""`flock-mav run` exits 0 (criteria hold) or 1 (a criterion failed): both are a flown mission."""


class RunTimeout(FlockMavError):
    """A run took longer than the sweep's timeout_s and was stopped."""


def mission_document(spec: RunSpec) -> dict[str, Any]:
    """The mission file's content for this run (nested tables)."""
    doc = unflatten(spec.settings)
    doc["name"] = f"{doc.get('name', 'mission')}-{spec.run_id}"
    return doc


def check_mission(spec: RunSpec) -> Mission:
    """Validate this run's mission exactly as `flock-mav run` will (SweepError naming the field)."""
    try:
        return parse_mission(mission_document(spec), f"{spec.options.sweep_file} (run {spec.label()})")
    except MissionError as exc:
        where = f"vary.{exc.field}" if exc.field in spec.point else f"base.{exc.field}"
        raise SweepError(spec.options.sweep_file, where, f"{exc.rule} (run {spec.label()})") from None


def execute(spec: RunSpec, run_dir: Path) -> dict[str, Any]:
    """Fly the mission and collect the columns the sweep asked for."""
    check_mission(spec)
    run_dir.mkdir(parents=True, exist_ok=True)
    mission_file = run_dir / "mission-in.toml"
    mission_file.write_text(dumps(mission_document(spec)), encoding="utf-8")
    out = run_dir / "run"
    shutil.rmtree(out, ignore_errors=True)  # a retried run's earlier try: the sweep owns it, nothing stale may stay
    log = run_dir / "run.log"
    argv = [sys.executable, "-m", "flock_mav", "run", str(mission_file), "--out", str(out)]
    lifeline = Lifeline()
    with open(log, "wb") as f, contextlib.closing(lifeline):
        proc = subprocess.Popen(argv, stdout=f, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                start_new_session=True, pass_fds=lifeline.pass_fds, env=lifeline.env())
        try:
            code = _wait(proc, spec.options.timeout_s)
        except subprocess.TimeoutExpired:
            stop(proc, out)
            raise RunTimeout(f"the mission ran longer than timeout_s = {spec.options.timeout_s:g} s") from None
        except BaseException:
            stop(proc, out)
            raise
    summary_path = out / "summary.json"
    summary = _read_summary(summary_path)
    if code not in RUN_EXIT_CODES:
        raise FlockMavError(f"flock-mav run failed: {_cause(code, summary, log)}")
    if summary is None:
        raise FlockMavError(f"flock-mav run left no summary.json: {_cause(code, summary, log)}")
    if summary.get("handover_t_s") is None:  # nothing flew, so nothing was measured
        raise FlockMavError(f"the mission never reached its handover: {_cause(code, summary, log)}")
    columns: dict[str, Any] = {}
    if "mission" in spec.options.sources:
        columns.update(mission_columns(summary))
    if "review" in spec.options.sources:
        try:
            metrics = _review_metrics(spec, out)
        except Exception as exc:
            raise FlockMavError(f"review of the run folder failed: {type(exc).__name__}: {exc}; "
                                f"{_cause(code, summary, log)}") from exc
        columns.update(review_columns(metrics))
    return columns


def _read_summary(path: Path) -> dict[str, Any] | None:
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return doc if isinstance(doc, dict) else None


def _cause(code: int, summary: dict[str, Any] | None, log: Path) -> str:
    """Why a mission run failed, in its own words: the runner's error (summary.json), the exit code of
    `flock-mav run` and the last lines of its output."""
    error = None
    if summary is not None:
        error = summary.get("error") or (f"interrupted by {summary['interrupted']}" if summary.get("interrupted")
                                         else None)
    said = f"{error}; " if error else ""
    return f"{said}flock-mav run exited with code {code}; {log.name} ends: {_tail(log)}"


def _wait(proc: subprocess.Popen[bytes], timeout_s: float | None) -> int:
    """`proc.wait(timeout_s)` that also ends (`Interrupted`) when this process's recorder got a stop
    signal (a sweep worker told to stop); the caller then stops the mission."""
    recorder = signals.current()
    deadline = None if timeout_s is None else time.monotonic() + timeout_s
    while True:
        if recorder is not None:
            recorder.check()
        step = WAIT_STEP_S if deadline is None else min(WAIT_STEP_S, deadline - time.monotonic())
        if step <= 0:
            raise subprocess.TimeoutExpired(proc.args, timeout_s or 0.0)
        try:
            return proc.wait(step)
        except subprocess.TimeoutExpired:
            continue


def _review_metrics(spec: RunSpec, out: Path) -> dict[str, Any]:
    """The run folder's review: the runner's own metrics.json, or a new review with the sweep's options."""
    saved = out / "metrics.json"
    if not spec.options.review and saved.is_file():
        return json.loads(saved.read_text(encoding="utf-8"))["runs"][0]
    from flock_mav.review.analyze import ReviewOptions, review
    from flock_mav.review.load import load_runs

    return review(load_runs([out])[0], ReviewOptions(**spec.options.review)).metrics


def stop(proc: subprocess.Popen[bytes], out: Path) -> None:
    """SIGTERM the mission runner (it stops what it started), then SIGKILL what is left of the run."""
    if proc.poll() is None:
        with contextlib.suppress(ProcessLookupError):
            proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(STOP_GRACE_S)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(10.0)
    kill_leftovers(out)


def names_folder(arg: str, folder: str) -> bool:
    """Whether a command-line argument (or the value of an `--option=value` one) is `folder` or a path
    inside it; `folder.log` or `folder2` is not."""
    return any(a == folder or a.startswith(folder + os.sep) for a in (arg, arg.partition("=")[2]))


def kill_leftovers(out: Path) -> list[int]:
    """SIGKILL processes with an argument naming this run's folder or a file in it (a simulator or agent
    orphaned by a runner that could not stop them); returns their pids. Only this run's own processes
    name it."""
    folder = str(out.resolve())
    killed = []
    for pid in procfs.snapshot():
        if pid != os.getpid() and any(names_folder(a, folder) for a in procfs.argv(pid)):
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.kill(pid, signal.SIGKILL)
                killed.append(pid)
    if killed:
        time.sleep(0.1)
    return killed


def _tail(path: Path, lines: int = 4) -> str:
    try:
        text = path.read_text(encoding="utf-8", errors="replace").strip().splitlines()
    except OSError:
        return "(no log)"
    return " | ".join(text[-lines:]) or "(empty log)"
