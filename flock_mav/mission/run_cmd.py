"""`flock-mav run MISSION [--out DIR]`: fly a mission in SITL and judge it by its criteria."""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from flock_mav.atomic import write_json_atomic
from flock_mav.mission.runner import (
    METRICS_FILE,
    SUMMARY_FILE,
    RunState,
    StatusObserver,
    run_mission,
    vehicle_list,
    vehicle_name,
)
from flock_mav.mission.spec import Mission, load_mission, speedup_arg, with_overrides
from flock_mav.signals import StopSignals

NOT_FLOWN = "nothing flew"
"""The value of every criterion of a run that ended before the handover."""


CRITERION_MARK = {True: "pass", False: "FAIL", None: "n/j"}
"""How a criterion's verdict reads in the summary: None is not judged (its event never happened)."""
CRITERION_RICH = {True: "[green]pass[/]", False: "[red]FAIL[/]", None: "[yellow]n/j[/]"}


def _gcs_address(text: str) -> tuple[str, int]:
    """--gcs udp:HOST:PORT (or HOST:PORT, as sim-vehicle --out and MAVProxy's --out take it) as (HOST, PORT)."""
    from sim_vehicle.gcs_out import parse_out

    try:
        return parse_out(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Options of `flock-mav run`."""
    p.add_argument("mission", metavar="MISSION", help="mission TOML file (validated before anything starts)")
    p.add_argument("--out", metavar="DIR", help="run folder (default runs/NAME-TIMESTAMP)")
    p.add_argument("--speedup", type=speedup_arg, help="override the mission's speed-up (> 0, or max)")
    p.add_argument("--live", action="store_true",
                   help="serve a live view of the flight on 127.0.0.1 (a free port; the printed URL carries its "
                        "token)")
    p.add_argument("--gcs", action="append", type=_gcs_address, default=[], metavar="udp:HOST:PORT",
                   help="also stream every vehicle (each its own sysid) to a ground station listening there, e.g. "
                        "udp:127.0.0.1:14550 for QGroundControl or `mavproxy.py --master udpin:0.0.0.0:14550` "
                        "(repeatable; unsigned, pinned to that address; docs/security.md)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace the previous run in --out (its files are removed first); without it a used "
                        "run folder is refused")


def review_run(out_dir: Path, m: Mission, handover_t_s: float | None = None) -> Any:
    """Review the run folder with `flock-mav review`'s own code (the same metrics as every review);
    `handover_t_s` (sim time) makes its times mission times."""
    from flock_mav.review.analyze import ReviewOptions, review
    from flock_mav.review.load import load_runs, set_handover

    tol = m.criteria.formation_within_m
    opts = ReviewOptions(eps_r_m=tol) if tol is not None else ReviewOptions()
    record = load_runs([out_dir])[0]
    set_handover(record, handover_t_s)
    return review(record, opts)


def evaluate(m: Mission, state: RunState, reviewed: Any | None) -> dict[str, dict[str, Any]]:
    """Each criterion of the mission: the figure behind it and whether it holds.

    Times are mission times (seconds after the handover)."""
    c = m.criteria
    last = state.statuses[-1] if state.statuses else {}
    checks: dict[str, dict[str, Any]] = {}
    checks["completed"] = {"ok": state.error is None and state.interrupted is None,
                           "value": state.error or (f"interrupted by {state.interrupted}" if state.interrupted
                                                    else "ok")}
    if state.handover_t_s is None:  # no evidence is no pass: nothing flew, so nothing held
        return checks | {name: {"ok": False, "value": NOT_FLOWN} for name in _criteria_names(m)}
    killed = {f.vehicle for f in m.faults if f.kind == "agent_kill"}
    dead = [e["process"] for e in state.process_exits if e["process"].removeprefix("agent").isdigit()
            and int(e["process"].removeprefix("agent")) not in killed]
    checks["agents_ran"] = {"ok": not dead, "value": "every agent ran to the end" if not dead else
                            f"died unexpectedly: {', '.join(dead)}"}
    met = reviewed.metrics if reviewed is not None else {}
    # the handover in review's record time (its 0 is the first log record, the simulator's clock reads
    # zero at sim_epoch_s): mission time = record time - t0
    epoch = getattr(getattr(reviewed, "record", None), "sim_epoch_s", None) or 0.0
    t0 = (state.handover_t_s or 0.0) + epoch
    if c.no_collisions:
        sim_n = int(last.get("collisions") or 0)
        log_n = int(((met.get("safety") or {}).get("reported_collisions_total")) or 0)
        checks["no_collisions"] = {"ok": sim_n == 0 and log_n == 0, "value": max(sim_n, log_n)}
    if c.no_obstacle_collisions:
        n_obs = (met.get("safety") or {}).get("reported_obstacle_collisions_total")
        checks["no_obstacle_collisions"] = {"ok": n_obs == 0, "value": n_obs}
    if c.min_separation_m is not None:
        sep = ((met.get("safety") or {}).get("min_separation") or {}).get("distance_m")
        checks["min_separation"] = {"ok": sep is not None and sep >= c.min_separation_m,
                                    "value": None if sep is None else round(sep, 3)}
    if c.formation_within_m is not None:
        form = met.get("formation") or {}
        first = form.get("time_to_form")
        start = (met.get("start_t") or 0.0)
        formed_at = None if first is None else start + first - t0
        final = form.get("max_target_error_final_m")
        ok = (formed_at is not None and formed_at <= float(c.formation_by_s or 0)
              and final is not None and final <= c.formation_within_m)
        value: dict[str, Any] = {
            "formed_at_mission_s": None if formed_at is None else round(formed_at, 2),
            "final_max_target_error_m": None if final is None else round(final, 3),
            "share_of_time_within": form.get("share_within_tolerance"),
            "reform_after_crash": [{"vehicle": vehicle_name(int(r["robot"])), "robot": r["robot"],
                                    "crash_at_mission_s": None if r.get("t_crash") is None
                                    else round(float(r["t_crash"]) - t0, 2),
                                    "reform_time": r.get("reform_time")}
                                   for r in form.get("reform_after_crash") or []] or None}
        if formed_at is not None and formed_at <= 0:
            value["formed_note"] = (f"already within {c.formation_within_m:g} m at the handover (first within "
                                    f"{-formed_at:.2f} s before it, during take-off)")
        checks["formation"] = {"ok": ok, "value": value}
    detection = met.get("detection") or {}
    if c.detection_within_bound:
        per = detection.get("per_crash") or []
        rows: list[Any] = [
            {"vehicle": vehicle_name(int(p["robot"])), "robot": p["robot"],
             "crash_at_mission_s": None if p.get("t_crash") is None else round(float(p["t_crash"]) - t0, 2),
             "all_detect_after_s": p["all_correct_detect_after"],
             "worst_activations": p["worst_activations"]} for p in per]
        ok_, reason = _detection_verdict(m, state, detection, per)
        checks["detection_within_bound"] = {"ok": ok_, "value": ([reason] if reason else []) + rows
                                            or "no crash observed"}
    if c.no_false_suspicions:
        n = detection.get("mistakes_total")
        checks["no_false_suspicions"] = {"ok": n == 0, "value": n}
    if c.min_rotation_turns is not None:
        turns = formation_turns(reviewed)
        checks["rotation"] = {"ok": turns is not None and abs(turns) >= c.min_rotation_turns, "value": turns}
    if c.stabilized_by_s is not None:
        agree = (detection.get("agreement") or {})
        exact = agree.get("accurate_from") if isinstance(agree, dict) else None
        at = None if exact is None else exact - t0
        unjudged = _stabilized_unjudged(m, state, at)
        checks["stabilized"] = ({"ok": None, "value": unjudged} if unjudged
                                else {"ok": at is not None and at <= c.stabilized_by_s, "value": at})
    return checks


NOT_JUDGED = "not judged: "
"""How a criterion's figure starts when the run ended before the event it judges (its "ok" is None)."""


def _ended_text(state: RunState) -> str:
    """When the run ended, in mission time, for the reasons a criterion gives."""
    t = state.ended_mission_t_s
    return "before the run ended" + ("" if t is None else f" (at mission t = {t:g} s)")


def _detection_verdict(m: Mission, state: RunState, detection: dict[str, Any],
                       per: list[dict[str, Any]]) -> tuple[bool | None, str | None]:
    """detection_within_bound: pass, fail with its reason, or not judged (None) when crashes the
    mission schedules had not happened when an interrupted run ended and those that did were in bound."""
    n_crash = len([f for f in m.faults if f.kind == "crash"])
    missed = len([r for r in state.faults_not_reached if r["kind"] == "crash"])
    undetected = [vehicle_name(int(p["robot"])) for p in per if p["all_correct_detect_after"] is None]
    bound = detection.get("bound_activations")
    if detection.get("all_within_bound") is False:
        return False, ("a crash was detected beyond the bound" + ("" if bound is None else f" of {bound} activations")
                       + ("" if not undetected else f" or not by every live agent ({', '.join(undetected)})"))
    if undetected:
        return False, f"not detected by every live agent: the crash of {', '.join(undetected)}"
    if missed:
        return None, (f"{NOT_JUDGED}{n_crash - missed} of {n_crash} crashes happened {_ended_text(state)}"
                      + ("; those were detected within the bound" if per else ""))
    if detection.get("all_within_bound") is None:
        return False, "no bound to judge by (the schedule gives no activation bound)"
    if len(per) != n_crash:
        return False, f"review saw {len(per)} of the {n_crash} crashes the mission schedules"
    return True, None


def _stabilized_unjudged(m: Mission, state: RunState, at: float | None) -> str | None:
    """Why `stabilized` cannot be judged (None: it can): the run ended before the corruption window
    closed, or before `stabilized_by_s` without having stabilized."""
    ended = state.ended_mission_t_s
    if state.interrupted is None and state.error is None or ended is None:
        return None
    for f in m.faults:
        if f.kind == "corrupt" and ended < float(f.end_s or f.at_s):
            started = "started" if ended < f.at_s else "closed"
            return (f"{NOT_JUDGED}the corruption window (mission t = {f.at_s:g}-{float(f.end_s or f.at_s):g} s) "
                    f"had not {started} {_ended_text(state)}")
    by = m.criteria.stabilized_by_s
    if at is None and by is not None and ended < by:
        return f"{NOT_JUDGED}not stabilized yet {_ended_text(state)}, before the bound of {by:g} s"
    return None


def _criteria_names(m: Mission) -> list[str]:
    """The criteria `evaluate` judges for this mission, besides `completed`."""
    c = m.criteria
    named = {"no_collisions": c.no_collisions, "no_obstacle_collisions": c.no_obstacle_collisions,
             "min_separation": c.min_separation_m is not None, "formation": c.formation_within_m is not None,
             "detection_within_bound": c.detection_within_bound, "no_false_suspicions": c.no_false_suspicions,
             "rotation": c.min_rotation_turns is not None, "stabilized": c.stabilized_by_s is not None}
    return ["agents_ran", *(name for name, asked in named.items() if asked)]


def formation_turns(reviewed: Any | None) -> float | None:
    """Whole turns of the formation about its centroid (clockwise positive, as missions ask), from
    the ground truth at review's formation samples and the leader the agents believed."""
    if reviewed is None:
        return None
    from flock_mav.metrics.rotation import turn_about_centroid

    series = (reviewed.series or {}).get("formation") or {}
    ts, leaders = series.get("t"), series.get("leader")
    if ts is None or leaders is None or len(ts) < 2:
        return None
    record = reviewed.record
    frames = record.positions_at(np.asarray(ts))
    cols = {r: c for c, r in enumerate(record.robots)}
    crash_t = record.crash_times

    def samples() -> Any:
        for t, leader, frame in zip(ts, leaders, frames, strict=True):
            live = [r for r in record.robots if crash_t.get(r, math.inf) > t]
            if leader < 0 or leader not in live:
                continue
            order = [leader] + [r for r in live if r != leader]
            yield int(leader), frame[[cols[r] for r in order]]

    return round(-turn_about_centroid(samples()) / 360.0, 3)


def figures(m: Mission, state: RunState, reviewed: Any | None) -> dict[str, Any]:
    """The run's headline figures, whatever the criteria (the free-running mission lives on these)."""
    last = state.statuses[-1] if state.statuses else {}
    met = reviewed.metrics if reviewed is not None else {}
    det = met.get("detection") or {}
    sched = met.get("schedule") or {}
    sep = ((met.get("safety") or {}).get("min_separation") or {}).get("distance_m")
    own_clock = m.perception.own_clock  # the agents Look on their own: the simulator counts no activation
    record = getattr(reviewed, "record", None)
    agents = record.agent_activations if own_clock and record is not None else {}
    violations = record.agent_look_rate_violations if own_clock and record is not None else {}
    causes = _refused(last)
    return {
        "assumed_k": m.schedule.k,
        "realized_k_simulator": None if own_clock else last.get("realized_k"),
        "realized_k_review": sched.get("realized_k"),
        "activations": (sum(agents.values()) if agents else None) if own_clock else last.get("activations"),
        "look_rate_violations": sum(violations.values()) if violations else (0 if agents else None),
        "collisions": last.get("collisions"),
        "stragglers": last.get("stragglers"),
        "snapshots_resent": last.get("resends"),
        "crashes": last.get("crashes"),
        "false_suspicions": det.get("mistakes_total"),
        "detections_within_bound": det.get("all_within_bound"),
        "min_separation_m": None if sep is None else round(sep, 3),
        "formation_error_final_m": (met.get("formation") or {}).get("max_target_error_final_m"),
        "formation_turns_cw": formation_turns(reviewed),
        "frames_refused": None if causes is None else sum(causes.values()),
        "frames_refused_by_cause": causes or None,
        "control_requests_refused": last.get("control_refused"),
    }


def _refused(status: dict[str, Any]) -> dict[str, int] | None:
    """The simulator's refused frames by cause (only the causes seen), None if it reported none."""
    sec = status.get("link_security")
    if not isinstance(sec, dict):
        return None
    return {k: v for k, v in sec.get("refused", {}).items() if v}


def summary_document(m: Mission, state: RunState, reviewed: Any | None = None) -> dict[str, Any]:
    """summary.json: the run's figures, the criteria and the verdict."""
    checks = evaluate(m, state, reviewed)
    doc = {
        "mission": m.name,
        "ok": all(c["ok"] is True for c in checks.values()),
        "criteria": checks,
        "figures": figures(m, state, reviewed),
        **{k: v for k, v in dataclasses.asdict(state).items() if k not in ("statuses", "out_dir")},
        "final_status": state.statuses[-1] if state.statuses else None,
    }
    return doc


def _times_text(doc: dict[str, Any]) -> str:
    review_s = doc.get("review_s")
    return f"{doc['wall_s']:.1f} s wall" + ("" if review_s is None else f", review {review_s:.1f} s")


def format_summary(doc: dict[str, Any]) -> str:
    """A plain-text summary table."""
    lines = [f"mission {doc['mission']}: {'OK' if doc['ok'] else 'FAILED'} ({_times_text(doc)})"]
    for name, c in doc["criteria"].items():
        lines.append(f"  {CRITERION_MARK[c['ok']]:<4}  {name:<28} {_value_text(c['value'])}")
    lines.extend(f"  {'':4}  {k:<28} {_value_text(v)}" for k, v in doc["figures"].items() if v is not None)
    lines.extend(f"  note  {e['process']} exited with code {e['returncode']} {_when(e)}" for e in doc["process_exits"])
    lines.append(f"  landed {_landed_text(doc['landed'])}")
    return "\n".join(lines)


def _when(exit_record: dict[str, Any]) -> str:
    t = exit_record.get("mission_t_s")
    return "before the handover" if t is None else f"at mission t={t} s"


def _value_text(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}" if abs(v) < 1e4 else f"{v:.0f}"
    if isinstance(v, dict):
        return ", ".join(f"{k} {_value_text(x)}" for k, x in v.items())
    if isinstance(v, list):
        return "; ".join(_value_text(x) for x in v)
    return str(v)


def _landed_text(landed: Any) -> str:
    """The vehicles LAND brought down, as users see them (sysid first); '-' for none."""
    if not isinstance(landed, list):
        return str(landed)
    return vehicle_list([int(i) for i in landed])


def print_summary(doc: dict[str, Any], stream: TextIO | None = None) -> None:
    """The summary table: rich on a terminal, format_summary's plain text otherwise (logs, pipes)."""
    stream = stream or sys.stdout
    if not stream.isatty():
        print(format_summary(doc), file=stream, flush=True)
        return
    from rich.console import Console
    from rich.table import Table

    verdict = "[bold green]OK[/]" if doc["ok"] else "[bold red]FAILED[/]"
    table = Table(title=f"mission {doc['mission']}: {verdict} ({_times_text(doc)})", title_justify="left")
    table.add_column("", no_wrap=True)
    table.add_column("criterion / figure", no_wrap=True)
    table.add_column("value", overflow="fold")
    for name, c in doc["criteria"].items():
        table.add_row(CRITERION_RICH[c["ok"]], name, _value_text(c["value"]))
    for k, v in doc["figures"].items():
        if v is not None:
            table.add_row("", k, _value_text(v))
    for e in doc["process_exits"]:
        table.add_row("[yellow]note[/]", e["process"], f"exited with code {e['returncode']} {_when(e)}")
    table.add_row("", "landed", _landed_text(doc["landed"]))
    Console(file=stream).print(table)


def finish(mission: Mission, state: RunState, signals: StopSignals | None = None,
           progress: Callable[[str], None] = print) -> dict[str, Any]:
    """After the flight: review the run folder (its time in `state.review_s`), write metrics.json and
    summary.json (`signals`: the stop signals, recorded until the summary is written)."""
    reviewed = None
    if state.handover_t_s is not None:
        if state.interrupted or state.error:  # the processes have ended; the summary is not there yet
            progress("stopped; reviewing the logs for the summary ...")
        t0 = time.monotonic()
        try:
            reviewed = review_run(Path(state.out_dir), mission, state.handover_t_s)
        except Exception as exc:  # the flight happened; a review failure is reported, not fatal
            state.error = state.error or f"review failed: {type(exc).__name__}: {exc}"
        state.review_s = round(time.monotonic() - t0, 3)
    if reviewed is not None:
        from flock_mav.review.analyze import metrics_document

        write_json_atomic(Path(state.out_dir, METRICS_FILE), metrics_document([reviewed]))
    if signals is not None:
        state.interrupted, state.signals = signals.first, list(signals.names)
    doc = summary_document(mission, state, reviewed)
    write_json_atomic(Path(state.out_dir, SUMMARY_FILE), doc, indent=2)
    return doc


def fly_and_finish(path: str | Path, out_dir: str | Path | None, progress: Callable[[str], None] = print,
                   speedup: float | None = None, overwrite: bool = False,
                   observer: StatusObserver | None = None,
                   gcs: tuple[tuple[str, int], ...] = ()) -> tuple[dict[str, Any], RunState]:
    """Fly a mission file and write its metrics.json and summary.json; every stop signal from the start
    to the written summary is recorded, none cuts the review or the summary short."""
    with StopSignals() as signals:
        mission, state = run_mission(path, out_dir, progress, speedup=speedup, overwrite=overwrite,
                                     signals=signals, observer=observer, gcs=gcs)
        return finish(mission, state, signals, progress), state


def run(args: argparse.Namespace) -> int:
    """Fly, write summary.json, print the table; exit 0 only when every criterion holds."""
    view = None
    if getattr(args, "live", False):
        from flock_mav.mission.live_view import LiveView

        view = LiveView(with_overrides(load_mission(args.mission), speedup=args.speedup)).start()
        print(f"live view: {view.url}", flush=True)
    try:
        doc, state = fly_and_finish(args.mission, args.out, progress=lambda s: print(s, flush=True),
                                    speedup=args.speedup, overwrite=args.overwrite,
                                    observer=None if view is None else view.observe,
                                    gcs=tuple(getattr(args, "gcs", ()) or ()))
    finally:
        if view is not None:
            view.close()
            if view.error:
                print(f"the live view stopped ({view.error}); the mission went on", file=sys.stderr)
    print_summary(doc)
    print(f"run folder: {state.out_dir}", file=sys.stderr)
    return 0 if doc["ok"] else 1
