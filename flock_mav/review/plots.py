"""PNG plots of a reviewed run (matplotlib's Agg canvas: files only, no display, no pyplot state).

trajectories (obstacles, starts, ends, crash and detection markers), formation error over time with
its tolerance, each observer's suspicion timeline, minimum separation over time, and each vehicle's
timeline (flight mode, armed, STATUSTEXT, altitude, battery). Every time plot marks the mission's
events (takeoff, handover, crashes, detections, mission end, landing).
"""

from __future__ import annotations

import io
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter, MaxNLocator

from flock_mav.plot import draw_obstacles
from flock_mav.review.analyze import Review
from flock_mav.review.events import mission_events
from flock_mav.review.replay_assets import VEHICLE_COLORS

DPI = 100


def _figure(w: float, h: float) -> Figure:
    fig = Figure(figsize=(w, h), dpi=DPI)
    FigureCanvasAgg(fig)
    return fig


def _time_axis(ax, review: Review, note: str = "") -> None:  # type: ignore[no-untyped-def]
    """Label a time axis with its base: mission time (0 at the handover) where the run has one, the
    ticks shifted from record time, else log or engine time."""
    handover = review.record.handover_t if review.record.time_unit == "s" else None
    if handover is None:
        base = "engine time" if review.record.time_unit != "s" else "log t (s), 0 at the first record"
    else:  # ticks at round mission times, placed in record time
        lo, hi = ax.get_xlim()
        ticks = [t for t in MaxNLocator(8).tick_values(lo - handover, hi - handover) if lo <= t + handover <= hi]
        ax.set_xticks([t + handover for t in ticks])
        ax.xaxis.set_major_formatter(FuncFormatter(lambda t, _pos: f"{t - handover:g}"))
        base = "mission t (s), 0 at the handover"
    ax.set_xlabel(base + (f"; {note}" if note else ""))


EVENT_STYLE = {"takeoff": ("tab:blue", ":"), "handover": ("tab:green", "-."), "crash": ("tab:red", "--"),
               "detection": ("black", ":"), "mission end": ("0.45", "-."), "landing": ("tab:purple", ":")}
"""How each mission event kind is drawn on time plots: colour, line style."""


def _event_lines(ax, review: Review, labels: bool = True) -> None:  # type: ignore[no-untyped-def]
    """Memory-corruption windows and every mission event as a vertical line (labelled at the top)."""
    for k, w in enumerate(review.record.corruptions):
        ax.axvspan(w.start_t, w.end_t, color="tab:purple", alpha=0.12, zorder=0,
                   label="memory corruption" if k == 0 else None)
    for k, e in enumerate(mission_events(review)):
        color, ls = EVENT_STYLE[e["kind"]]
        ax.axvline(e["t"], color=color, lw=0.8, ls=ls, zorder=1)
        if labels:
            short = {"crash": f"crash {e.get('robot')}", "detection": f"all detect {e.get('robot')}"}
            ax.text(e["t"], 1.0 - 0.07 * (k % 3), " " + short.get(e["kind"], e["kind"]), color=color, fontsize=7,
                    va="top",
                    transform=ax.get_xaxis_transform())


def trajectories(review: Review) -> Figure | None:
    """Every robot's track, obstacles, starts (o), ends (>), crashes (x) and when all correct detected them."""
    rec = review.record
    if not rec.tracks:
        return None
    fig = _figure(7.0, 6.0)
    ax = fig.add_subplot(1, 1, 1)
    draw_obstacles(ax, rec.obstacles)
    many = len(rec.robots) > 12
    for i, r in enumerate(rec.robots):
        tr = rec.tracks.get(r)
        if tr is None or len(tr.t) == 0:
            continue
        line = ax.plot(tr.xy_m[:, 0], tr.xy_m[:, 1], lw=0.8, zorder=2, label=None if many else rec.label(r),
                       color=VEHICLE_COLORS[i % len(VEHICLE_COLORS)])[0]
        ax.scatter(*tr.xy_m[0], s=14, color=line.get_color(), zorder=3)
        ax.scatter(*tr.xy_m[-1], marker=">", s=20, color=line.get_color(), zorder=3)
    det = (review.metrics.get("detection") or {}).get("per_crash", [])
    after = {d["robot"]: d["all_correct_detect_after"] for d in det}
    for c in rec.crashes:
        if c.position is None:
            tr = rec.tracks.get(c.robot)
            if tr is None or len(tr.t) == 0:
                continue
            pos = (float(np.interp(c.t, tr.t, tr.xy_m[:, 0])), float(np.interp(c.t, tr.t, tr.xy_m[:, 1])))
        else:
            pos = c.position
        ax.scatter(*pos, marker="x", s=80, color="tab:red", zorder=4)
        a = after.get(c.robot)
        t0 = rec.handover_t if rec.handover_t is not None and rec.time_unit == "s" else 0.0
        note = f"crash {rec.label(c.robot)} @ {c.t - t0:.3g}" + ("" if c.robot not in after else
                                                  (f", all detect +{a:.3g}" if a is not None else ", not all detect"))
        ax.annotate(note, pos, xytext=(4, 4), textcoords="offset points", fontsize=7, color="tab:red")
    for k, col in enumerate(rec.collisions[:50]):
        tr = rec.tracks.get(col.robot)
        if tr is None or len(tr.t) == 0:
            continue
        at = (float(np.interp(col.t, tr.t, tr.xy_m[:, 0])), float(np.interp(col.t, tr.t, tr.xy_m[:, 1])))
        ax.scatter(*at, marker="*", s=90, color="black", zorder=5, label="collision" if k == 0 else None)
    if rec.path:
        w = np.asarray(rec.path)
        ax.plot(w[:, 0], w[:, 1], ls=":", color="0.4", marker="+", lw=0.8, label="leader path")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    ax.set_title("trajectories", fontsize=10)
    if not many:
        ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    return fig


def formation_error(review: Review) -> Figure | None:
    """D of Definition 12 (optimal assignment), the rank assignment's D and the largest target error."""
    s = review.series.get("formation") or {}
    if not s:
        return None
    t = s["t"]
    fig = _figure(7.0, 3.6)
    ax = fig.add_subplot(1, 1, 1)
    ax.plot(t, s["d_opt"], lw=1.0, label="D optimal assignment, ideal polygon (Def. 12)")
    if np.isfinite(s["d_rank"]).any():
        ax.plot(t, s["d_rank"], lw=1.0, label="D rank assignment (own targets)")
        ax.plot(t, s["d_targets_opt"], lw=0.8, ls="--", label="D optimal assignment (own targets)")
        ax.plot(t, s["max_target_error"], lw=0.8, label="largest distance to own target")
    if s.get("xi_m") is not None:
        ax.axhline(float(s["xi_m"]), color="k", lw=0.8, ls=":", label=f"xi = {s['xi_m']:g} m")
    if s.get("eps_r_m") is not None:
        ax.axhline(float(s["eps_r_m"]), color="tab:green", lw=0.8, ls=":", label=f"eps_r = {s['eps_r_m']:g} m")
    _event_lines(ax, review)
    finite = np.concatenate([v[np.isfinite(v)] for v in (s["d_opt"], s["d_rank"]) if np.isfinite(v).any()] or
                            [np.ones(1)])
    if finite.size and finite.min() > 0 and finite.max() / max(finite.min(), 1e-12) > 100:
        ax.set_yscale("log")
    _time_axis(ax, review)
    ax.set_ylabel("metres")
    ax.set_title("formation error", fontsize=10)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    return fig


def detection_timeline(review: Review) -> Figure | None:
    """One row per observer: when it suspected whom (red: a crashed robot, orange: a mistake)."""
    s = review.series.get("detection") or {}
    timeline = s.get("timeline")
    if not timeline:
        return None
    rec = review.record
    crash_t = rec.crash_times
    observers = sorted(timeline)
    fig = _figure(7.0, max(2.2, 0.35 * len(observers) + 1.2))
    ax = fig.add_subplot(1, 1, 1)
    for row, p in enumerate(observers):
        own_end = crash_t.get(p, math.inf)  # an observer's output ends with its own crash
        for q, spans in timeline[p].items():
            for a, b in spans:
                b = min(b, own_end)
                if b <= a:
                    continue
                tc = crash_t.get(q, math.inf)
                if a < tc:
                    ax.broken_barh([(a, min(b, tc) - a)], (row - 0.4, 0.8), color="tab:orange", alpha=0.8)
                if b > tc:
                    ax.broken_barh([(max(a, tc), b - max(a, tc))], (row - 0.4, 0.8), color="tab:red", alpha=0.6)
    for d in s.get("detections", []):
        if d.t_detect is not None and d.observer in observers:
            ax.scatter(d.t_detect, observers.index(d.observer), marker="|", s=120, color="k", zorder=3)
    _event_lines(ax, review)
    ax.set_yticks(range(len(observers)), [str(o) for o in observers], fontsize=7)
    ax.set_ylim(-0.6, len(observers) - 0.4)
    ax.set_xlim(rec.start_t, max(rec.end_t, rec.start_t + 1e-9))
    _time_axis(ax, review, "red: suspects a crashed robot, orange: false suspicion, |: detection")
    ax.set_ylabel("observer")
    ax.set_title("failure detection", fontsize=10)
    fig.tight_layout()
    return fig


def separation(review: Review) -> Figure | None:
    """Minimum robot-robot distance (and obstacle clearance) over time."""
    t = review.series.get("t")
    sep = review.series.get("separation")
    if t is None or len(t) == 0 or sep is None or not np.isfinite(sep).any():
        return None
    fig = _figure(7.0, 3.2)
    ax = fig.add_subplot(1, 1, 1)
    ax.plot(t, np.where(np.isfinite(sep), sep, np.nan), lw=0.9, label="closest two robots")
    clr = review.series.get("clearance")
    if clr is not None and np.isfinite(clr).any():
        ax.plot(t, np.where(np.isfinite(clr), clr, np.nan), lw=0.9, label="closest robot to an obstacle")
    thr = (review.metrics.get("safety") or {}).get("contact_threshold_m")
    if thr:
        ax.axhline(thr, color="tab:red", lw=0.8, ls=":", label=f"contact {thr:g} m")
    _event_lines(ax, review)
    _time_axis(ax, review)
    ax.set_ylabel("metres")
    ax.set_title("minimum separation", fontsize=10)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    return fig


SEVERE = 3
"""STATUSTEXT severities up to this (MAV_SEVERITY_ERROR) are drawn red, WARNING orange, the rest grey."""


def timeline(review: Review) -> Figure | None:
    """Per vehicle: flight mode (bands, named), armed (black bar), STATUSTEXT (ticks); altitude; battery."""
    tls = review.record.timelines
    if not tls:
        return None
    vids = sorted(tls)
    has_batt = any(len(tl.battery_t) for tl in tls.values())
    heights = [min(12.0, max(1.4, 0.42 * len(vids) + 0.6)), 2.0] + ([1.5] if has_batt else [])
    fig = _figure(13.0, sum(heights) + 0.9)
    axes = fig.subplots(len(heights), 1, sharex=True, gridspec_kw={"height_ratios": heights})
    ax = axes[0]
    names = sorted({m for tl in tls.values() for _, m in tl.modes})
    cmap = {m: f"C{i % 10}" for i, m in enumerate(names)}
    span = max(review.record.end_t - review.record.start_t, 1e-9)
    for row, v in enumerate(vids):
        tl = tls[v]
        for mode, a, b in tl.mode_spans():
            ax.broken_barh([(a, max(b - a, 1e-9))], (row - 0.32, 0.64), color=cmap[mode], alpha=0.55, lw=0)
            if (b - a) / span > 0.045:
                ax.text((a + b) / 2, row, mode, ha="center", va="center", fontsize=7)
        armed = [(t, a) for t, a in tl.armed]
        for k, (t, a) in enumerate(armed):
            if a:
                end = armed[k + 1][0] if k + 1 < len(armed) else tl.end_t
                ax.broken_barh([(t, max(end - t, 1e-9))], (row - 0.44, 0.1), color="black")
        crash = review.record.crash_times.get(v)
        if crash is not None:
            ax.broken_barh([(crash, max(tl.end_t, review.record.end_t) - crash)], (row - 0.32, 0.64),
                           facecolor="none", edgecolor="tab:red", hatch="xx", lw=0)
            ax.text(crash, row, " crashed", color="tab:red", fontsize=7, va="center")
        for t, sev, _ in tl.texts:
            color = "tab:red" if sev <= SEVERE else "tab:orange" if sev == SEVERE + 1 else "0.5"
            ax.plot([t], [row + 0.38], marker="v", ms=5, color=color, ls="none")
    ax.set_yticks(range(len(vids)), [f"sysid {tls[v].sysid}" for v in vids], fontsize=7 if len(vids) <= 30 else 4)
    ax.set_ylim(-0.6, len(vids) - 0.4)
    ax.invert_yaxis()
    ax.set_title("flight mode per vehicle (black bar: armed; v: STATUSTEXT, red error, orange warning)", fontsize=9)
    _event_lines(ax, review)
    ax = axes[1]
    many = len(vids) > 10
    for v in vids:
        tl = tls[v]
        if len(tl.altitude_t):
            ax.plot(tl.altitude_t, tl.altitude_m, lw=0.9, label=None if many else f"sysid {tl.sysid}")
    ax.set_ylabel("altitude (m)", fontsize=8)
    if not many and any(len(tls[v].altitude_t) for v in vids):
        ax.legend(fontsize=6, loc="upper right", ncol=min(len(vids), 8))
    _event_lines(ax, review, labels=False)
    if has_batt:
        ax = axes[2]
        for v in vids:
            tl = tls[v]
            if len(tl.battery_t):
                ax.plot(tl.battery_t, tl.battery_pct, lw=0.9)
        ax.set_ylabel("battery (%)", fontsize=8)
        ax.set_ylim(-3, 103)
        _event_lines(ax, review, labels=False)
    _time_axis(axes[-1], review)
    for a in axes:
        a.tick_params(labelsize=7)
    fig.tight_layout()
    return fig


PLOTS: dict[str, Callable[[Review], Figure | None]] = {
    "trajectories": trajectories,
    "formation": formation_error,
    "detection": detection_timeline,
    "separation": separation,
    "timeline": timeline,
}
"""name -> figure builder; a builder returns None when the run lacks what it draws."""


def render(review: Review) -> dict[str, bytes]:
    """Every plot the run supports, as PNG bytes by name."""
    out: dict[str, bytes] = {}
    for name, build in PLOTS.items():
        fig = build(review)
        if fig is None:
            continue
        buf = io.BytesIO()
        fig.savefig(buf, format="png")
        out[name] = buf.getvalue()
    return out


def write(pngs: dict[str, bytes], directory: str | Path, prefix: str = "") -> list[Path]:
    """Write PNG bytes as DIR/<prefix><name>.png; returns the paths."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, data in pngs.items():
        p = d / f"{prefix}{name}.png"
        p.write_bytes(data)
        paths.append(p)
    return paths
