"""A run folder's telemetry perception: the agents' `look` records and the fixes each swarm receiver heard.

Reads agents/*.jsonl (flock_mav/agent/shell.py's records) and links/swarm-vehicleNNN.tlog (the swarm
radio's per-receiver logs) into the record, in record seconds; the figures are flock_mav.metrics.perception's.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np

from flock_mav.metrics.perception import LookRecord
from flock_mav.review.record import RunRecord
from flock_mav.review.tlog import TlogScan

SWARM_TLOG = re.compile(r"swarm-vehicle(\d+)\.tlog$")
"""The swarm radio's log of what receiver vehicle NNN was delivered."""


def read_looks(path: Path, sim_epoch_s: float) -> tuple[list[LookRecord], list[str], dict[str, int]]:
    """One agent log's `look` records, timed in record seconds (the observer is the log's sysid - 1), and the
    counters its last status record gives (activations, look_rate_violations)."""
    looks: list[dict] = []
    sysid = None
    counters: dict[str, int] = {}
    bad = 0
    with open(path, encoding="utf-8", errors="replace") as fh:
        for line in fh:
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                bad += 1  # a log cut mid-line by a kill
                continue
            if not isinstance(rec, dict):
                continue
            if sysid is None and isinstance(rec.get("sysid"), int):
                sysid = rec["sysid"]
            if rec.get("event") == "look":
                looks.append(rec)
            else:
                counters.update({k: rec[k] for k in ("activations", "look_rate_violations")
                                 if isinstance(rec.get(k), int)})
    remarks = [f"{path.name}: {bad} lines that are not JSON skipped"] if bad else []
    if sysid is None:
        return [], remarks + ([f"{path.name}: look records but no sysid, not used"] if looks else []), {}
    out = [LookRecord(sysid - 1, sim_epoch_s + int(r["sim_time_ms"]) / 1000, int(r["look_id"]),
                      float(r.get("waited_s") or 0.0), None if r.get("age_s_max") is None else float(r["age_s_max"]),
                      int(r.get("silent") or 0), int(r.get("neighbours") or 0)) for r in looks]
    return out, remarks, counters


def swarm_fixes(scans: list[TlogScan], t0_us: int) -> dict[tuple[int, int], np.ndarray]:
    """(receiver, sender) vehicle -> sorted record times of the sender's GLOBAL_POSITION_INT the receiver got."""
    out: dict[tuple[int, int], np.ndarray] = {}
    for s in scans:
        m = SWARM_TLOG.search(Path(s.path).name)
        if m is None or not s.has("GLOBAL_POSITION_INT"):
            continue
        receiver = int(m.group(1))
        g = s.decode("GLOBAL_POSITION_INT")
        for sysid in np.unique(g["sysid"]):
            t = np.sort((g["t_us"][g["sysid"] == sysid].astype(np.int64) - t0_us) / 1e6)
            out[(receiver, int(sysid) - 1)] = t
    return out


def add_telemetry(record: RunRecord, folder: Path, scans: list[TlogScan]) -> None:
    """Fill the record's agent_looks and swarm_fixes from a telemetry run folder."""
    if record.t0_us is not None:
        record.swarm_fixes = swarm_fixes(scans, record.t0_us)
    if record.sim_epoch_s is None:
        record.remarks.append("no simulator clock in the tlogs: the agents' look records not timed, not used")
        return
    for p in sorted(folder.rglob("agent*.jsonl")):
        looks, remarks, counters = read_looks(p, record.sim_epoch_s)
        if looks and "activations" in counters:
            record.agent_activations[looks[0].observer] = counters["activations"]
        if looks and "look_rate_violations" in counters:
            record.agent_look_rate_violations[looks[0].observer] = counters["look_rate_violations"]
        record.agent_looks.extend(looks)
        record.remarks.extend(remarks)
