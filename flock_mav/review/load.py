"""What the user named -> run records: run folders, tlogs (of one run) and engine traces.

A run folder (the mission runner's) holds tlogs, maybe an engine trace, the mission as run
(*.toml) and summary.json; its files are found by content, not by name. Tlogs given on the command
line together are one run (for example each vehicle's ground link); each engine trace is a run.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from flock_mav.errors import FlockMavError, ParameterError, PeerError
from flock_mav.protocol.geodesy import GeoPoint
from flock_mav.review.engine_trace import is_engine_trace, read_engine_trace
from flock_mav.review.mavlink_record import record_from_scans
from flock_mav.review.perception import add_telemetry
from flock_mav.review.record import Corruption, RunRecord
from flock_mav.review.tlog import scan

TLOG_SUFFIXES = (".tlog",)


def _mission(path: Path) -> tuple[Any | None, str | None]:
    """The validated mission, or None and why not (a run is still reviewed without it)."""
    from flock_mav.mission.spec import load_mission

    try:
        return load_mission(path), None
    except FlockMavError as exc:
        return None, f"mission {path.name} not used ({exc}): no obstacles or parameters from it"


def apply_mission(record: RunRecord, mission: Any) -> None:
    """What a mission tells review that logs do not: obstacles, algorithm, parameters, path, faults."""
    record.obstacles = tuple(mission.obstacles)
    record.algorithm = mission.algorithm
    record.model = mission.schedule.kind
    record.k = mission.schedule.k
    record.speedup = None if mission.schedule.lockstep else mission.schedule.speedup
    p = mission.params
    record.params = dataclasses.asdict(p) if dataclasses.is_dataclass(p) and not isinstance(p, type) else {}
    record.path = tuple(mission.leader.waypoints)
    record.perception = dataclasses.asdict(mission.perception)
    if not record.corruptions:
        record.corruptions = [Corruption(f.at_s, f.end_s if f.end_s is not None else record.end_t,
                                         tuple(f.vehicles) or ((f.vehicle,) if isinstance(f.vehicle, int) else ()),
                                         int(f.case or 0)) for f in mission.faults if f.kind == "corrupt"]


def _from_folder(folder: Path) -> RunRecord:
    files = sorted(p for p in folder.rglob("*") if p.is_file())
    tlogs = [p for p in files if p.suffix in TLOG_SUFFIXES]
    traces = [p for p in files if p.suffix in (".jsonl", ".json") and is_engine_trace(p)]
    missions = [p for p in files if p.suffix == ".toml"]
    mission, why = _mission(missions[0]) if missions else (None, None)
    if tlogs:
        origin = GeoPoint(mission.origin.lat_deg, mission.origin.lon_deg, mission.origin.alt_m) if mission else None
        scans = [scan(p) for p in tlogs]
        record = record_from_scans(scans, source="run folder", origin=origin)
        if mission is not None:
            apply_mission(record, mission)
            if mission.perception.telemetry:
                add_telemetry(record, folder, scans)
    elif traces:
        record = read_engine_trace(traces[0])
    else:
        raise PeerError(f"{folder}: no tlog and no engine trace in this folder")
    if why:
        record.remarks.append(why)
    if missions:
        record.mission_text = missions[0].read_text(encoding="utf-8", errors="replace")
        record.paths.append(str(missions[0]))
    summary = folder / "summary.json"
    if summary.is_file():
        try:
            loaded = json.loads(summary.read_text(encoding="utf-8"))
            if isinstance(loaded, dict):
                record.summary = {**(record.summary or {}), "run_summary": loaded}
                set_handover(record, loaded.get("handover_t_s"))
        except json.JSONDecodeError:
            record.remarks.append(f"{summary}: not valid JSON, ignored")
    return record


def set_handover(record: RunRecord, handover_sim_s: Any) -> None:
    """Set the record time of the mission's handover from the simulator's clock at it (summary.json's
    handover_t_s): review then shows mission time (0 at the handover), as the summary does."""
    if isinstance(handover_sim_s, int | float) and not isinstance(handover_sim_s, bool):
        record.handover_t = float(handover_sim_s) + (record.sim_epoch_s or 0.0)


def load_runs(paths: Sequence[str | Path], separate: bool = False) -> list[RunRecord]:
    """One record per run folder and per engine trace; all loose tlogs together make one run
    (each its own run when `separate`, as `--compare` wants)."""
    runs: list[RunRecord] = []
    loose: list[Path] = []
    for raw in paths:
        p = Path(raw)
        if not p.exists():
            raise ParameterError("path", "does not exist", str(p))
        if p.is_dir():
            runs.append(_from_folder(p))
        elif is_engine_trace(p):
            runs.append(read_engine_trace(p))
        elif separate:
            runs.append(record_from_scans([scan(p)]))
        else:
            loose.append(p)
    if loose:
        runs.append(record_from_scans([scan(p) for p in loose]))
    return runs
