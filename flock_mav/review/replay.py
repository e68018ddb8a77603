"""An animated replay of a reviewed run: one self-contained HTML block (inline script and style, no network).

What it shows: vehicles as points with trails, crashed vehicles as red crosses, each observer's
suspicions (a line from observer to suspect: red when the suspect has crashed, orange when it is a
false suspicion), the believed leader (a gold ring), formation targets (hollow squares), obstacles,
the leader path and the sensing range; play, pause, speed and a time slider. The same page, fed
frame by frame, is the live view (flock_mav/mission/live_view.py).

The data is decimated to at most MAX_FRAMES evenly spaced frames, fewer for large swarms
(MAX_POSITIONS), positions in centimetres, and the block states its own size. The page exposes what
it drew at the current time in a JSON element (`.replay-state`) and in data attributes, so a browser
test can check what a reader sees; the URL fragment `#t=SECONDS` seeks there on load, `#play` starts
playing.
"""

from __future__ import annotations

import html
import json
import math
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from flock_mav.errors import ParameterError
from flock_mav.obstacles import ConvexPolygon, Disc, Obstacle
from flock_mav.review import replay_assets
from flock_mav.review.analyze import Review
from flock_mav.review.events import mission_events
from flock_mav.review.record import RunRecord

REPLAY_FORMAT = "flock-mav-replay"
REPLAY_VERSION = 1
MAX_FRAMES = 1500
"""Frames kept at most (a 10-minute run: one frame every 0.4 s)."""
MAX_POSITIONS = 40_000
"""Frames x robots at most: a large swarm gets fewer frames (100 vehicles: 400), so the page stays small."""
MIN_FRAMES = 200
MIN_STEP = 0.05
"""Never finer than this (time units) between frames."""
CM = 100.0
"""Positions are stored as integers in 1 / CM metres."""
OPEN_END = 1e9
"""The end time of a suspicion that still holds when the run (or, live, the latest frame) ends: the
replay draws [from, to) intervals, so one closed at the run's end would vanish from its last frame."""


def frame_times(record: RunRecord, max_frames: int = MAX_FRAMES) -> np.ndarray:
    """Evenly spaced frame times over the run: at most `max_frames` and MAX_POSITIONS / robots (never
    fewer than MIN_FRAMES), no closer than MIN_STEP."""
    span = record.end_t - record.start_t
    if not span > 0:
        return np.array([record.start_t])
    budget = max(MIN_FRAMES, MAX_POSITIONS // max(1, len(record.robots)))
    n = int(min(max_frames, budget, max(2, math.floor(span / MIN_STEP) + 1)))
    return np.linspace(record.start_t, record.end_t, n)


def _ints(a: np.ndarray) -> list[int | None]:
    return [None if not math.isfinite(v) else round(v * CM) for v in a.tolist()]


def obstacles_doc(obstacles: Sequence[Obstacle]) -> list[dict[str, Any]]:
    """Obstacles as the replay draws them (thesis frame, metres): discs {c, r}, polygons {v}."""
    out: list[dict[str, Any]] = []
    for ob in obstacles:
        if isinstance(ob, Disc):
            out.append({"kind": "disc", "c": [float(ob.center[0]), float(ob.center[1])], "r": float(ob.radius_m)})
        elif isinstance(ob, ConvexPolygon):
            out.append({"kind": "polygon", "v": [[float(x), float(y)] for x, y in ob.vertices]})
    return out


def sensing_range(record: RunRecord) -> float | None:
    """The range within which a robot sees others, when the run has one (chapter 7's r, a radio's range)."""
    for key in ("range_m", "interaction_range_m", "sensing_range_m"):
        v = record.params.get(key)
        if isinstance(v, int | float) and math.isfinite(v) and v > 0:
            return float(v)
    v = (record.perception or {}).get("range_m")
    return float(v) if isinstance(v, int | float) and math.isfinite(v) and v > 0 else None


def _leader_series(record: RunRecord, times: np.ndarray) -> list[list[float]]:
    """[t, robot] where the believed leader changes: at each frame, the leader most correct robots'
    latest beliefs name (ties to the smaller id), as review's formation figure picks it."""
    by_robot: dict[int, list[Any]] = {}
    for a in sorted((a for a in record.activations if a.leader is not None), key=lambda a: a.t_report):
        by_robot.setdefault(a.robot, []).append(a)
    per = {r: (np.array([a.t_report for a in mine]), [a.leader for a in mine]) for r, mine in by_robot.items()}
    if not per:
        return []
    crash = record.crash_times
    idx = {r: np.searchsorted(ts, times, side="right") - 1 for r, (ts, _) in per.items()}
    out: list[list[float]] = []
    for k, t in enumerate(times.tolist()):
        votes = Counter(per[r][1][int(idx[r][k])] for r in per if idx[r][k] >= 0 and crash.get(r, math.inf) > t)
        if not votes:
            continue
        top = max(votes.values())
        leader = min(v for v, c in votes.items() if c == top and v is not None)
        if not out or out[-1][1] != leader:
            out.append([round(float(t), 3), int(leader)])
    return out


def _suspicions(review: Review, end_t: float) -> list[list[float]]:
    """[observer, suspect, from, to] for every interval an observer suspected someone (to = OPEN_END
    when the suspicion still holds at the run's end)."""
    timeline = (review.series.get("detection") or {}).get("timeline") or {}
    out: list[list[float]] = []
    for p, per in timeline.items():
        for q, spans in per.items():
            for a, b in spans:
                out.append([int(p), int(q), round(float(a), 3), OPEN_END if b >= end_t else round(float(b), 3)])
    return out


def _targets(record: RunRecord, times: np.ndarray) -> dict[str, list[list[int | None]]] | None:
    """Each robot's latest believed target at each frame (sample and hold), or None if none is known."""
    per: dict[int, list[tuple[float, tuple[float, float]]]] = {}
    for a in record.activations:
        if a.target is not None:
            per.setdefault(a.robot, []).append((a.t_report, a.target))
    if not per:
        return None
    tx, ty = [], []
    for r in record.robots:
        lst = sorted(per.get(r, []))
        if not lst:
            tx.append([None] * len(times))
            ty.append([None] * len(times))
            continue
        ts = np.array([t for t, _ in lst])
        xy = np.array([p for _, p in lst], dtype=np.float64)
        i = np.searchsorted(ts, times, side="right") - 1
        gx = np.where(i >= 0, xy[np.clip(i, 0, None), 0], np.nan)
        gy = np.where(i >= 0, xy[np.clip(i, 0, None), 1], np.nan)
        crash = record.crash_times.get(r, math.inf)
        gx[times >= crash] = np.nan
        gy[times >= crash] = np.nan
        tx.append(_ints(gx))
        ty.append(_ints(gy))
    return {"x": tx, "y": ty}


def replay_data(review: Review, events: list[dict[str, Any]] | None = None,
                max_frames: int = MAX_FRAMES) -> dict[str, Any]:
    """The replay's data document (JSON-able): frames, crashes, suspicions, leader, targets, map.
    A run without positions has nothing to replay: ParameterError, not an empty animation."""
    rec = review.record
    if not rec.tracks:
        raise ParameterError("--replay", "these logs hold no vehicle positions (GLOBAL_POSITION_INT, "
                             "LOCAL_POSITION_NED or the simulator's ground truth): nothing to replay",
                             ", ".join(Path(p).name for p in rec.paths) or None)
    times = frame_times(rec, max_frames)
    pos = rec.positions_at(times) if rec.robots else np.zeros((len(times), 0, 2))
    doc: dict[str, Any] = {
        "format": REPLAY_FORMAT, "version": REPLAY_VERSION, "time_unit": rec.time_unit,
        # the page shows mission time (0 at the handover) where the run has one: t - t0
        "time_base": "mission" if rec.handover_t is not None and rec.time_unit == "s" else "log",
        "t0": round(float(rec.handover_t), 3) if rec.handover_t is not None and rec.time_unit == "s" else 0.0,
        "robots": list(rec.robots), "labels": [rec.label(r) for r in rec.robots],
        "t": [round(float(t), 3) for t in times],
        "x": [_ints(pos[:, i, 0]) for i in range(len(rec.robots))],
        "y": [_ints(pos[:, i, 1]) for i in range(len(rec.robots))],
        "scale": CM,
        "crashes": [{"robot": c.robot, "t": round(c.t, 3)} for c in rec.crashes],
        "collisions": [{"robot": c.robot, "other": c.other, "t": round(c.t, 3)} for c in rec.collisions[:200]],
        "suspicions": _suspicions(review, rec.end_t),
        "leader": _leader_series(rec, times),
        "targets": _targets(rec, times),
        "obstacles": obstacles_doc(rec.obstacles),
        "path": [[float(x), float(y)] for x, y in rec.path],
        "range_m": sensing_range(rec),
        "events": [e for e in (mission_events(review) if events is None else events) if e["kind"] != "crash"],
    }
    return doc


def style() -> str:
    """The replay's style sheet (once per page)."""
    return replay_assets.STYLE


def script() -> str:
    """The replay's script (once per page): it starts every `.replay` block of the page."""
    return replay_assets.SCRIPT


def data_json(doc: dict[str, Any]) -> str:
    """The document as compact JSON, safe inside a <script> element (every "<" escaped as JSON allows)."""
    return json.dumps(doc, separators=(",", ":"), allow_nan=False).replace("<", "\\u003c")


def size_text(n_bytes: int) -> str:
    """A size for people: 812 B, 45.3 KB, 1.2 MB."""
    if n_bytes < 1000:
        return f"{n_bytes} B"
    if n_bytes < 1_000_000:
        return f"{n_bytes / 1000:.1f} KB"
    return f"{n_bytes / 1e6:.2f} MB"


def block(doc: dict[str, Any], index: int = 0, live_url: str | None = None, title: str = "replay") -> str:
    """One replay block: canvas, controls and its data (or, live, the URL it polls)."""
    data = data_json(doc)
    n, t = len(doc["t"]), doc["t"]
    if live_url is None:
        step = (t[-1] - t[0]) / (n - 1) if n > 1 else 0.0
        unit = " s" if doc["time_unit"] == "s" else " time units"
        caption = (f"{len(doc['robots'])} {'vehicles' if doc['time_unit'] == 's' else 'robots'}, {n} frames, "
                   f"one every {step:.3g}{unit}; replay data {size_text(len(data.encode()))}")
    else:
        caption = "live: ground truth from the simulator, while the mission flies"
    live = f" data-live='{html.escape(live_url)}'" if live_url else ""
    return (f"<section class='replay' id='replay-{index}' data-probe='replay'{live}>"
            f"<h3>{html.escape(title)} <span class='replay-caption'>{html.escape(caption)}</span></h3>"
            "<div class='replay-stage'><canvas class='replay-canvas' width='900' height='560'></canvas>"
            "<div class='replay-side'><div class='replay-legend'></div><ul class='replay-events'></ul></div></div>"
            "<div class='replay-controls'><button type='button' class='replay-play'>&#9654; play</button>"
            "<button type='button' class='replay-step' title='next frame'>step</button>"
            "<label>speed <select class='replay-speed'>"
            + "".join(f"<option value='{v}'{' selected' if v == 10 else ''}>{v}x</option>"
                      for v in (1, 2, 5, 10, 20, 50, 100))
            + "</select></label><input type='range' class='replay-slider' min='0' value='0' step='1'>"
            "<span class='replay-time'></span></div>"
            f"<pre class='replay-state' id='replay-state-{index}' hidden></pre>"
            f"<script type='application/json' class='replay-data'>{data}</script></section>")


def page(doc: dict[str, Any], title: str) -> str:
    """A whole page with the replay alone (`flock-mav review RUN --replay out.html`)."""
    return (f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
            f"<style>{style()}</style></head><body class='replay-page'>{block(doc, title=title)}"
            f"<script>{script()}</script></body></html>")
