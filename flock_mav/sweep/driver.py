"""A sweep from file to results folder: plan, validate every run, then run what is not finished.

The folder holds `sweep.json` (what was asked: the sweep, its overrides, the plan's hash),
`sweep.toml` (the file as given), `plan.jsonl` (every run: id, point, seed, resolved settings, so any
run can be repeated from the folder alone), `results.csv` (a row per finished run) and `runs/RUN_ID/`
for the files a run keeps (its trace, its mission run folder, error.txt).
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import shlex
import shutil
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, TextIO

from flock_mav.atomic import atomic_write, write_text_atomic
from flock_mav.errors import FlockMavError
from flock_mav.signals import StopSignals
from flock_mav.sweep.expand import RunSpec, expand, plan_hash
from flock_mav.sweep.progress import Progress, format_duration, status_stream
from flock_mav.sweep.spec import Sweep
from flock_mav.sweep.table import ResultsTable

MANIFEST = "sweep.json"
PLAN = "plan.jsonl"
RESULTS = "results.csv"
FORMAT = "flock-mav-sweep"
VERSION = 1


class Backend(Protocol):
    """What runs the runs: the local process pool or Ray."""

    name: str

    def __enter__(self) -> Backend: ...

    def __exit__(self, *exc: object) -> None: ...

    def describe(self) -> str: ...

    def run(self, specs: Sequence[RunSpec], out: Path, emit: Any, on_start: Any = None,
            stop: StopSignals | None = None) -> None: ...


@dataclass
class Outcome:
    """What a sweep session did."""

    out: Path
    total: int
    finished_before: int
    ok: int = 0
    failed: int = 0
    timeout: int = 0
    wall_s: float = 0.0

    @property
    def all_ok(self) -> bool:
        return self.failed == 0 and self.timeout == 0


def validate(runs: Sequence[RunSpec]) -> None:
    """Build every run's configuration (engine) or mission (SITL): the first broken rule is a SweepError,
    raised before anything starts."""
    for spec in runs:
        if spec.kind == "engine":
            from flock_mav.sweep.engine_run import build_config

            build_config(spec)
        else:
            from flock_mav.sweep.mission_run import check_mission

            check_mission(spec)


def plan(sweep: Sweep) -> list[RunSpec]:
    """The sweep's runs, each validated."""
    runs = expand(sweep)
    validate(runs)
    return runs


def manifest(sweep: Sweep, runs: Sequence[RunSpec], overrides: Sequence[str], seeds: int | None) -> dict[str, Any]:
    """The sweep.json document."""
    from flock_mav import __version__

    return {
        "format": FORMAT, "version": VERSION, "name": sweep.name, "kind": sweep.kind,
        "description": sweep.description, "sweep_file": sweep.source, "overrides": list(overrides),
        "seeds_override": seeds, "plan_hash": plan_hash(list(runs)), "runs": len(runs),
        "points": len({r.point_id for r in runs}), "seeds": list(sweep.seeds),
        "axes": [a.name for a in sweep.axes], "sources": list(sweep.sources),
        "report": dataclasses.asdict(sweep.report), "flock_mav_version": __version__,
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }


def read_manifest(out: Path) -> dict[str, Any]:
    """A results folder's sweep.json."""
    path = out / MANIFEST
    if not path.is_file():
        raise FlockMavError(f"{out}: not a sweep results folder (no {MANIFEST})")
    doc = json.loads(path.read_text(encoding="utf-8"))
    if doc.get("format") != FORMAT:
        raise FlockMavError(f"{path}: not a {FORMAT} manifest")
    return doc


def _write_json_atomic(path: Path, doc: Any) -> None:
    write_text_atomic(path, json.dumps(doc, indent=2, default=str) + "\n")


def check_folder(sweep: Sweep, runs: Sequence[RunSpec], out: Path, *, resume: bool) -> None:
    """Refuse a folder that holds another sweep, or this one without --resume (nothing is written)."""
    if (out / MANIFEST).is_file():
        old = read_manifest(out)
        if not resume:
            done = len(ResultsTable(out / RESULTS).rows)
            raise FlockMavError(f"{out} already holds sweep {old.get('name')!r} ({done} of {old.get('runs')} runs "
                                "finished): --resume continues it, or choose another --out")
        if old.get("plan_hash") != plan_hash(list(runs)):
            raise FlockMavError(f"{out}: the sweep's runs changed since this folder was started (the sweep file, "
                                "--set or --seeds differ), so --resume would mix two sweeps: choose another --out")
    elif (out / RESULTS).exists():
        raise FlockMavError(f"{out} has a {RESULTS} but no {MANIFEST}: not a folder this command wrote")


def prepare(sweep: Sweep, runs: Sequence[RunSpec], out: Path, *, resume: bool, retry_failed: bool,
            overrides: Sequence[str] = (), seeds: int | None = None) -> tuple[ResultsTable, list[RunSpec]]:
    """Create or reopen the results folder; return the table and the runs still to do."""
    check_folder(sweep, runs, out, resume=resume)
    doc = manifest(sweep, runs, overrides, seeds)
    if (out / MANIFEST).is_file():
        doc["created"] = read_manifest(out).get("created")
    out.mkdir(parents=True, exist_ok=True)
    _write_json_atomic(out / MANIFEST, doc)
    with contextlib.suppress(OSError, shutil.SameFileError):
        shutil.copyfile(sweep.source, out / "sweep.toml")
    with atomic_write(out / PLAN) as f:
        for r in runs:
            f.write(json.dumps({"run_id": r.run_id, "point_id": r.point_id, "index": r.index, "point": r.point,
                                "seed": r.seed, "kind": r.kind, "settings": r.settings}) + "\n")
    table = ResultsTable(out / RESULTS)
    if retry_failed:
        table.drop(table.finished(("failed", "timeout")))
    finished = table.finished()
    return table, [r for r in runs if r.run_id not in finished]


@contextlib.contextmanager
def _stop_signals() -> Iterator[StopSignals]:
    """SIGTERM and SIGHUP stop a sweep the way Ctrl-C does (workers stopped, finished rows kept): each
    is recorded and the backend's loop acts on it (`StopSignals`)."""
    stop = StopSignals()
    stop.install()
    try:
        yield stop
    finally:
        stop.restore()


def run_sweep(sweep: Sweep, out: str | Path, backend: Backend, *, resume: bool = False, retry_failed: bool = False,
              overrides: Sequence[str] = (), seeds: int | None = None, stream: TextIO | None = None,
              runs: Sequence[RunSpec] | None = None, interval_s: float = 10.0) -> Outcome:
    """Run a sweep into folder `out` (absolute paths are used, so runs started elsewhere find it)."""
    stream = status_stream(stream)  # a closed stream never stops the sweep
    out = Path(out).resolve()
    runs = list(runs) if runs is not None else plan(sweep)
    check_folder(sweep, runs, out, resume=resume)
    labels = {r.run_id: r.label() for r in runs}
    points = len({r.point_id for r in runs})
    with _stop_signals() as stop, backend:  # a backend that cannot start leaves no folder behind
        stop.install()  # again: starting Ray replaced SIGTERM's handler with its own
        table, todo = prepare(sweep, runs, out, resume=resume, retry_failed=retry_failed, overrides=overrides,
                              seeds=seeds)
        outcome = Outcome(out, len(runs), len(runs) - len(todo))
        print(f"sweep {sweep.name}: {points} points x {len(sweep.seeds)} seeds = {len(runs)} runs"
              f"{f', {outcome.finished_before} already finished' if outcome.finished_before else ''}; "
              f"{len(todo)} to run on {backend.describe()}", file=stream)
        print(f"results: {out / RESULTS}", file=stream, flush=True)
        progress = Progress(sweep.name, len(runs), outcome.finished_before, stream, interval_s=interval_s)
        t0 = time.monotonic()

        def emit(row: dict[str, Any]) -> None:
            table.append(row)
            status = row.get("status")
            if status == "ok":
                outcome.ok += 1
            elif status == "timeout":
                outcome.timeout += 1
            else:
                outcome.failed += 1
            progress.finished(row, labels.get(str(row.get("run_id")), str(row.get("run_id"))))

        try:
            stop.check()
            backend.run(todo, out, emit, progress.started, stop)
            stop.check()  # a signal received as the last run ended still ends in the interrupted exit
        except KeyboardInterrupt:
            outcome.wall_s = time.monotonic() - t0
            progress.close()
            again = " ".join([f"flock-mav sweep {shlex.quote(sweep.source)} --out {shlex.quote(str(out))}",
                              *(f"--set {shlex.quote(o)}" for o in overrides),
                              *([f"--seeds {seeds}"] if seeds is not None else []), "--resume"])
            print(f"sweep {sweep.name}: interrupted; {len(table.rows)} finished runs are in {out / RESULTS}; "
                  f"`{again}` goes on", file=stream, flush=True)
            raise
        outcome.wall_s = time.monotonic() - t0
        progress.close()
    print(f"sweep {sweep.name}: {outcome.ok} ok, {outcome.failed} failed, {outcome.timeout} timed out in "
          f"{format_duration(outcome.wall_s)}; `flock-mav sweep report {out}` summarizes", file=stream, flush=True)
    return outcome
