"""A run's mission events on its own clock: takeoff, handover, crashes, detections, landing.

Every time plot and the replay mark them. Times are record times (review's clock: seconds from the
run's first record for logs); the runner's summary.json gives sim times, mapped here through the
simulator's clock zero (`RunRecord.sim_epoch_s`).
"""

from __future__ import annotations

import math
import tomllib
from typing import Any

from flock_mav.review.analyze import Review

KINDS = ("takeoff", "handover", "crash", "detection", "mission end", "landing")
"""Event kinds, in the order a mission has them."""


def _sim_to_record(review: Review, t_sim: Any) -> float | None:
    epoch = review.record.sim_epoch_s
    if not isinstance(t_sim, int | float) or epoch is None:
        return None
    return float(epoch + t_sim)


def _duration_s(mission_text: str | None) -> float | None:
    """The mission's duration_s (mission time from the handover), if the mission file says it."""
    try:
        v = tomllib.loads(mission_text or "").get("duration_s")
    except tomllib.TOMLDecodeError:
        return None
    return float(v) if isinstance(v, int | float) and not isinstance(v, bool) else None


def mission_events(review: Review) -> list[dict[str, Any]]:
    """[{t, kind, label}] sorted by time; takeoff and landing from the vehicles' timelines (first armed,
    first landing mode after the handover), the rest from summary.json, the log's crashes and review."""
    rec = review.record
    out: list[dict[str, Any]] = []
    summary = (rec.summary or {}).get("run_summary") or {}
    hand = _sim_to_record(review, summary.get("handover_t_s"))
    takeoffs = {v: t for v, tl in rec.timelines.items() if (t := tl.first_armed()) is not None}
    after = hand if hand is not None else -math.inf
    landings = {v: t for v, tl in rec.timelines.items() if (t := tl.landing(after)) is not None}
    if takeoffs:
        t = min(takeoffs.values())
        out.append({"t": t, "kind": "takeoff", "label": f"takeoff ({len(takeoffs)} armed)"})
    if hand is not None:
        out.append({"t": hand, "kind": "handover", "label": "handover to the agents"})
        duration = _duration_s(rec.mission_text)
        stopped = summary.get("error") or (f"interrupted by {summary['interrupted']}" if summary.get("interrupted")
                                           else None)
        if stopped:  # cut short: it ended where its logs end (or at its duration, whichever came first)
            end = rec.end_t if duration is None else min(hand + duration, rec.end_t)
            out.append({"t": end, "kind": "mission end", "label": f"stopped: {stopped}"})
        elif duration is not None and hand + duration <= rec.end_t:
            out.append({"t": hand + duration, "kind": "mission end", "label": "mission over: landing"})
    for c in rec.crashes:
        out.append({"t": c.t, "kind": "crash", "label": f"crash of {rec.label(c.robot)}", "robot": c.robot})
    for d in (review.metrics.get("detection") or {}).get("per_crash", []):
        after = d.get("all_correct_detect_after")
        if after is not None:
            out.append({"t": d["t_crash"] + after, "kind": "detection", "robot": d["robot"],
                        "label": f"every correct agent suspects {d['robot']}"})
    if landings:
        out.append({"t": min(landings.values()), "kind": "landing",
                    "label": f"landing ({len(landings)} vehicles in a landing mode)"})
    return sorted(out, key=lambda e: (e["t"], KINDS.index(e["kind"])))
