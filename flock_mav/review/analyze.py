"""Run record -> metrics (a JSON-able dict) and the time series the plots draw.

Only translation lives here: which record fields feed which metric function, with which
parameters. Every formula is in `flock_mav.metrics`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import importlib
import math
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from flock_mav.errors import FlockMavError
from flock_mav.geometry import EPS_M
from flock_mav.metrics import agreement as agr
from flock_mav.metrics import detection as det
from flock_mav.metrics import formation as form
from flock_mav.metrics import link_health, motion, safety
from flock_mav.metrics import perception as perc
from flock_mav.metrics import schedule_audit as sched
from flock_mav.review.link_security import run_refusals
from flock_mav.review.record import RunRecord

REVIEW_FORMAT = "flock-mav-review"
REVIEW_VERSION = 1


@dataclass(frozen=True)
class ReviewOptions:
    """Knobs of a review; None means "from the run's own parameters" (or the default stated)."""

    max_samples: int = 4000
    """Samples of the trajectories for separation and clearance series."""
    formation_samples: int = 400
    """Samples for the formation series (each one solves assignments over rotations)."""
    d_m: float | None = None
    eps_r_m: float | None = None
    xi_m: float | None = None
    k: int | None = None
    suspect_after: int | None = None
    """Algorithm 1's threshold; default from the algorithm's parameters, else k (as printed)."""
    contact_m: float | None = None
    """Distance that counts as a contact (default: EPS_M for engine runs; none for logs)."""
    zero_move_m: float | None = None
    """Moves shorter than this count as zero-length (default: EPS_M for engine runs, 0.01 m for logs)."""
    heartbeat_gap_s: float = 2.0


@dataclass
class Review:
    """A reviewed run: its record, the metrics, and the series behind the plots."""

    record: RunRecord
    metrics: dict[str, Any]
    series: dict[str, Any] = field(default_factory=dict)


def _first(params: dict[str, Any], *names: str) -> Any:
    for n in names:
        if params.get(n) is not None:
            return params[n]
    return None


def _plain(value: Any) -> Any:
    """JSON-able copy: dataclasses to dicts, numpy to Python, non-finite floats to None."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, set, frozenset)):
        items = sorted(value) if isinstance(value, (set, frozenset)) else value
        return [_plain(v) for v in items]
    if isinstance(value, np.ndarray):
        return [_plain(v) for v in value.tolist()]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def detector_threshold(record: RunRecord, options: ReviewOptions) -> int | None:
    """Algorithm 1's suspicion threshold for this run: the option, the algorithm's own rule, or k."""
    if options.suspect_after is not None:
        return options.suspect_after
    p = record.params
    if p.get("suspect_after") is not None:
        return int(p["suspect_after"])
    said = {a.values.get("suspect_after") for a in record.activations if "suspect_after" in a.values}
    if len(said) == 1:
        return int(said.pop())  # the algorithm's own statement of its threshold
    k = options.k or p.get("k") or record.k
    if k is None:
        return None
    if record.algorithm and p:
        # the algorithm's own params know their threshold (F_T: k or 2k by model; F_R: k + 1)
        with contextlib.suppress(FlockMavError, TypeError, ValueError, KeyError):
            from flock_mav import algorithms
            from flock_mav.algorithms.base import params_from_mapping

            params = params_from_mapping(algorithms.get(record.algorithm).Params, {**p, "k": int(k)})
            if getattr(params, "suspect_after", None) is not None:
                return int(params.suspect_after)
    if p.get("detector") is not None:
        try:
            ft = importlib.import_module("flock_mav.algorithms.ft.params")
            return int(ft.suspicion_threshold(int(k), str(p.get("model") or record.model), str(p["detector"])))
        except (ImportError, AttributeError):
            pass
    return int(k)


class _Beliefs:
    """Each robot's latest belief at given times (sample-and-hold from its report times)."""

    def __init__(self, record: RunRecord) -> None:
        per: dict[int, list[Any]] = {}
        for a in sorted(record.activations, key=lambda a: a.t_report):
            per.setdefault(a.robot, []).append(a)
        self.per = per
        self.times = {r: np.array([a.t_report for a in lst]) for r, lst in per.items()}

    def at(self, robot: int, t: float) -> Any:
        ts = self.times.get(robot)
        if ts is None:
            return None
        i = int(np.searchsorted(ts, t, side="right")) - 1
        return self.per[robot][i] if i >= 0 else None


def _formation(record: RunRecord, opts: ReviewOptions, beliefs: _Beliefs,
               detected: dict[int, float | None]) -> tuple[dict[str, Any] | None, dict[str, Any]]:
    p = record.params
    d_m = opts.d_m or _first(p, "d_m", "d")
    eps_r = opts.eps_r_m or _first(p, "eps_r_m", "epsilon_r_m", "epsilon_r", "eps_r")
    xi = opts.xi_m or _first(p, "xi_m", "xi")
    if d_m is None:
        return None, {}
    grid = record.sample_times(opts.max_samples)
    if len(grid) == 0:
        return None, {}
    idx = np.unique(np.linspace(0, len(grid) - 1, min(len(grid), opts.formation_samples)).round().astype(int))
    ts = grid[idx]
    frames = record.positions_at(ts)
    crash_t = record.crash_times
    cols = {r: c for c, r in enumerate(record.robots)}
    n_t = len(ts)
    d_opt = np.full(n_t, np.nan)
    d_rank = np.full(n_t, np.nan)
    d_topt = np.full(n_t, np.nan)
    max_err = np.full(n_t, np.nan)
    leaders = np.full(n_t, -1, dtype=np.int64)
    angle: float | None = None
    for i, t in enumerate(ts):
        correct = [r for r in record.robots if crash_t.get(r, math.inf) > t and np.isfinite(frames[i, cols[r]]).all()]
        if not correct:
            continue
        pos = frames[i, [cols[r] for r in correct]]
        latest = [beliefs.at(r, t) for r in correct]
        votes = Counter(b.leader for b in latest if b is not None and b.leader is not None)
        if votes:
            top = max(votes.values())
            leader = min(r for r, c in votes.items() if c == top)
        else:
            leader = correct[form.rule_leader(pos)]
        leaders[i] = leader
        lpos = frames[i, cols[leader]] if leader in cols else None
        if lpos is not None and np.isfinite(lpos).all():
            d_opt[i], angle = form.best_rotation_d(pos, lpos, float(d_m), angle)
        targets = [b.target if b is not None else None for b in latest]
        if all(tg is not None for tg in targets):
            g = np.asarray(targets, dtype=np.float64)
            d_rank[i] = form.d_assigned(pos, g)
            d_topt[i] = form.d_distance(pos, g)
            max_err[i] = float(np.hypot(*(pos - g).T).max())
    criteria = []
    ok = np.ones(n_t, dtype=bool)
    if eps_r is not None and np.isfinite(max_err).any():
        ok &= np.nan_to_num(max_err, nan=math.inf) <= float(eps_r)
        criteria.append(f"every correct robot within eps_r = {eps_r:g} m of its target (Definition 15)")
    if xi is not None:
        ok &= np.nan_to_num(d_opt, nan=math.inf) <= float(xi)
        criteria.append(f"D(E, T) <= xi = {xi:g} m (Definition 12)")
    crashes = sorted(record.crashes, key=lambda c: c.t)
    out: dict[str, Any] = {
        "d_m": d_m, "eps_r_m": eps_r, "xi_m": xi, "samples": n_t,
        "d_opt_final_m": _last_finite(d_opt), "d_opt_mean_m": _nanmean(d_opt), "d_opt_max_m": _nanmax(d_opt),
        "d_rank_final_m": _last_finite(d_rank), "d_rank_mean_m": _nanmean(d_rank),
        "d_targets_opt_final_m": _last_finite(d_topt),
        "assignment_gap_final_m": _last_finite(d_rank - d_topt), "assignment_gap_max_m": _nanmax(d_rank - d_topt),
        "max_target_error_final_m": _last_finite(max_err),
        "criterion": " and ".join(criteria) or None,
    }
    if criteria:
        out["time_to_form"] = _minus(form.first_time(ts, ok), record.start_t)
        out["formed_from"] = form.stable_from(ts, ok)
        out["share_within_tolerance"] = form.share_within(ts, ok)
        re = form.reform_times(ts, ok, [c.t for c in crashes], [detected.get(c.robot) for c in crashes])
        out["reform_after_crash"] = [{"robot": c.robot, "t_crash": c.t, "reform_time": r} for c, r in zip(crashes, re,
                                                                                                           strict=True)]
    series = {"t": ts, "d_opt": d_opt, "d_rank": d_rank, "d_targets_opt": d_topt, "max_target_error": max_err,
              "ok": ok if criteria else None, "eps_r_m": eps_r, "xi_m": xi, "leader": leaders}
    return out, series


def _minus(a: float | None, b: float) -> float | None:
    return None if a is None else a - b


def _nanmean(x: np.ndarray) -> float | None:
    return float(np.nanmean(x)) if np.isfinite(x).any() else None


def _nanmax(x: np.ndarray) -> float | None:
    return float(np.nanmax(x)) if np.isfinite(x).any() else None


def _last_finite(x: np.ndarray) -> float | None:
    idx = np.flatnonzero(np.isfinite(x))
    return float(x[idx[-1]]) if len(idx) else None


def _observations(record: RunRecord) -> tuple[list[det.Observation], int]:
    out = []
    unmatched = 0
    for a in record.activations:
        if a.suspected is None:
            continue
        unmatched += sum(1 for s in a.suspected if s is None)
        out.append(det.Observation(a.t_report, a.t_look, a.robot, frozenset(s for s in a.suspected if s is not None)))
    return out, unmatched


def _link_health(record: RunRecord, opts: ReviewOptions) -> list[dict[str, Any]]:
    """Each link's health per sender: gaps that are a sender's frames on its other links (MAVSDK's one
    sequence counter) are not loss, and a ground station's wall-clock heartbeats are judged at the speed-up."""
    vehicles = {r + 1 for r in record.robots}
    speedup = record.speedup if record.speedup and math.isfinite(record.speedup) else 1.0
    links = []
    for link in record.links:
        signed = None if link.signed is None else int(link.signed.sum())
        senders = link_health.sender_health(link.t_s, link.sysid, link.compid, link.msgid, link.seq,
                                            opts.heartbeat_gap_s)
        ground = link_health.sender_health(link.t_s, link.sysid, link.compid, link.msgid, link.seq,
                                           opts.heartbeat_gap_s * speedup)  # wall-clock heartbeats
        senders = [g if s.sysid not in vehicles and speedup != 1.0 else s for s, g in zip(senders, ground, strict=True)]
        senders = [dataclasses.replace(s, clock_speedup=speedup) if s.sysid not in vehicles else s for s in senders]
        links.append({"path": link.path, "messages": int(len(link.msgid)), "signed": signed,
                      "by_type": link_health.messages_by_type(link.msgid, link.names), "senders": senders})
    by_sender: dict[tuple[int, int], list[tuple[int, int]]] = {}
    for li, out in enumerate(links):
        for si, s in enumerate(out["senders"]):
            by_sender.setdefault((s.sysid, s.compid), []).append((li, si))
    for (sysid, compid), where in by_sender.items():
        if len(where) < 2:
            continue
        per_link = []
        for li, _ in where:
            link = record.links[li]
            mine = (link.sysid == sysid) & (link.compid == compid)
            per_link.append((link.t_s[mine], link.seq[mine]))
        elsewhere = link_health.shared_counter_gaps(per_link)
        if elsewhere is None:
            continue
        for (li, si), e in zip(where, elsewhere, strict=True):
            s = links[li]["senders"][si]
            links[li]["senders"][si] = dataclasses.replace(s, sent_elsewhere=e, lost=s.lost - e,
                                                           loss_ratio=(s.lost - e) / (s.lost - e + s.messages))
    return links


def _detection(record: RunRecord, opts: ReviewOptions) -> tuple[dict[str, Any] | None, dict[str, Any],
                                                                   dict[int, float | None]]:
    obs, unmatched = _observations(record)
    if not obs:
        return None, {}, {}
    crashes = record.crash_times
    threshold = detector_threshold(record, opts)
    bound = None if threshold is None else threshold + 1
    dets = det.detections(obs, crashes, record.end_t, bound)
    ms = det.mistakes(obs, crashes, record.end_t)
    q = det.qos(obs, crashes, record.end_t, record.robots)
    ag = det.agreement(obs, crashes, record.end_t)
    all_after = {c: det.all_detected_after(dets, c) for c in crashes}
    detected_at = {c: (None if v is None else crashes[c] + v) for c, v in all_after.items()}
    out = {
        "suspicion_threshold": threshold,
        "bound_activations": bound,
        "detections": dets,
        "per_crash": [{"robot": c, "t_crash": crashes[c], "all_correct_detect_after": all_after[c],
                       "worst_activations": max((d.activations for d in dets if d.crashed == c and
                                                 d.activations is not None), default=None),
                       "undetected_by": [d.observer for d in dets if d.crashed == c and d.status == "not detected"]}
                      for c in sorted(crashes, key=lambda r: crashes[r])],
        "all_within_bound": (all(d.within_bound for d in dets if d.status == "detected")
                             and not any(d.status == "not detected" for d in dets)) if bound else None,
        "mistakes": ms[:200],
        "mistakes_total": len(ms),
        "qos": q,
        "agreement": ag,
        "unmatched_suspicions": unmatched,
    }
    per = det.by_observer(obs)
    timeline = {p: {s: det.suspicion_intervals(lst, s, record.end_t) for s in sorted(set().union(*(o.suspected
                for o in lst)))} for p, lst in per.items()}
    return out, {"timeline": timeline, "detections": dets, "mistakes": ms}, detected_at


def _agreement(record: RunRecord) -> tuple[dict[str, Any] | None, dict[str, Any]]:
    obs = [agr.RankObservation(a.t_report, a.robot, a.leader, a.rank_sequence, a.rank) for a in record.activations
           if a.leader is not None or a.rank_sequence is not None or a.rank is not None]
    if not obs:
        return None, {}
    crashes = record.crash_times
    leaders = agr.leader_series(obs, crashes, record.end_t)
    out: dict[str, Any] = {
        "leaders_max": leaders.max,
        "one_leader_share": leaders.share_at_most(1),
        "last_leader_disagreement_end": leaders.last_above(1),
        "rank_changes": sum(agr.rank_changes(obs).values()),
    }
    series: dict[str, Any] = {"leaders": leaders}
    if any(o.rank_sequence is not None for o in obs):
        seqs = agr.rank_sequence_series(obs, crashes, record.end_t)
        swaps = agr.rank_swaps(obs, ignore=list(crashes))
        out.update(rank_sequences_max=seqs.max, one_rank_sequence_share=seqs.share_at_most(1),
                   last_rank_disagreement_end=seqs.last_above(1), rank_swaps=len(swaps), rank_swap_events=swaps[:50])
        series["rank_sequences"] = seqs
    elif any(o.rank is not None for o in obs):
        conf = agr.rank_conflict_series(obs, crashes, record.end_t)
        out.update(rank_conflicts_max=conf.max, no_rank_conflict_share=conf.share_at_most(0),
                   last_rank_conflict_end=conf.last_above(0))
        series["rank_conflicts"] = conf
    return out, series


def _moves(record: RunRecord) -> list[sched.MoveRecord]:
    moves = [sched.MoveRecord(a.robot, a.t_look, a.t_move, a.start, a.end) for a in record.activations
             if a.t_move is not None and a.start is not None and a.end is not None]
    if moves or not record.activations:
        return moves
    tracks = {r: (tr.t, tr.xy_m) for r, tr in record.tracks.items() if len(tr.t)}
    return sched.moves_from_looks([(a.t_look, a.robot, a.t_move) for a in record.activations], tracks)


def _schedule(record: RunRecord, opts: ReviewOptions, moves: list[sched.MoveRecord]) -> dict[str, Any] | None:
    if not record.activations:
        return None
    zero = opts.zero_move_m if opts.zero_move_m is not None else (EPS_M if record.source == "engine trace" else 0.01)
    k = opts.k or record.params.get("k") or record.k
    looks = record.looks if record.looks is not None else [(x.t_look, x.robot) for x in record.activations]
    a = sched.audit(looks, moves, record.robots, record.crash_times, None if k is None else int(k), zero)
    out = _plain(a)
    out["looks_from"] = "world" if record.looks is not None else "activations"
    out["unreported_looks"] = record.unreported_looks
    out["zero_move_threshold_m"] = zero
    out["activations"] = {record.label(r): v for r, v in a.activations.items()}
    return out


def _motion(record: RunRecord, opts: ReviewOptions, moves: list[sched.MoveRecord], grid: np.ndarray,
            frames: np.ndarray) -> dict[str, Any]:
    out: dict[str, Any] = {}
    speeds = {}
    for r, tr in record.tracks.items():
        if len(tr.t) < 2:
            continue
        if tr.velocity_mps is not None:
            v = np.hypot(*tr.velocity_mps.T)
        else:
            dt = np.diff(tr.t)
            good = dt > 0
            v = np.hypot(*(np.diff(tr.xy_m, axis=0)[good] / dt[good, None]).T)
        if len(v):
            speeds[record.label(r)] = {"max": float(np.nanmax(v)), "mean": float(np.nanmean(v))}
    out["speed_per_robot"] = speeds
    if moves and len(grid):
        crash_t = record.crash_times
        correct = np.array([[crash_t.get(r, math.inf) > t for r in record.robots] for t in grid])
        masked = np.where(correct[..., None], frames, np.nan)
        with np.errstate(invalid="ignore"):
            centre = np.nanmean(masked, axis=1)
        counts = correct.sum(axis=1)
        tl = np.array([m.t_look for m in moves])
        cx = np.interp(tl, grid, np.nan_to_num(centre[:, 0]))
        cy = np.interp(tl, grid, np.nan_to_num(centre[:, 1]))
        lengths = np.array([m.length_m for m in moves])
        angles = motion.turn_angles(np.array([m.start for m in moves]), np.array([m.end for m in moves]),
                                    np.stack([cx, cy], axis=1))
        p = record.params
        d_m = opts.d_m or _first(p, "d_m", "d")
        xi = opts.xi_m or _first(p, "xi_m", "xi")
        k = opts.k or p.get("k") or record.k
        vb = wb = None
        if d_m and xi and k:
            n_at = np.maximum(1, counts[np.clip(np.searchsorted(grid, tl, side="right") - 1, 0, len(grid) - 1)])
            vb = np.array([motion.speed_bound(int(n), int(k), float(d_m), float(xi)) for n in n_at])
            wb = np.array([motion.angular_bound(int(n), int(k), float(d_m), float(xi)) for n in n_at])
            out["theorem12"] = "V_act <= min(d/2k(k+1), xi/nk), theta_act <= min(pi/nk(k+1), 2 pi xi/n^2 k d)"
        out["per_activation"] = motion.check(lengths, angles, vb, wb)
    return out


def _flocking(record: RunRecord, grid: np.ndarray, frames: np.ndarray, opts: ReviewOptions) -> dict[str, Any] | None:
    p = record.params
    r_m, d_m, f = p.get("range_m"), p.get("desired_distance_m"), p.get("flocking_vector_m")
    if r_m is None or d_m is None or len(grid) == 0:
        return None
    from flock_mav.metrics.flocking import flocking_series

    idx = np.unique(np.linspace(0, len(grid) - 1, min(len(grid), opts.formation_samples)).round().astype(int))
    fr = [np.nan_to_num(frames[i]) for i in idx]
    s = flocking_series(fr, record.obstacles, range_m=float(r_m), d_m=float(d_m), flocking_vector=f or (1.0, 0.0))
    return {
        "samples": len(idx),
        "distance_error_mean_final_m": float(s.distance_error_mean_m[-1]),
        "distance_error_max_final_m": float(s.distance_error_max_m[-1]),
        "deviation_energy_final": float(s.deviation_energy[-1]),
        "groups_final": int(s.groups[-1]), "groups_max": int(s.groups.max()),
        "largest_group_share_final": float(s.largest_group_share[-1]),
        "polarization_final": _plain(float(s.polarization[-1])),
        "progress_final_m": float(s.progress_m[-1]),
    }


def _perception(record: RunRecord, opts: ReviewOptions, mistakes: list[det.Mistake]) -> dict[str, Any] | None:
    """The perception source and, for telemetry, fix ages at Looks and the false suspicions after stale fixes."""
    p = record.perception
    if p is None:
        return None
    out: dict[str, Any] = {"source": p["source"]}
    if p["source"] != "telemetry":
        return out
    out.update({n: p[n] for n in ("look", "rate_hz", "latency_ms", "loss", "range_m", "silence_s")})
    looks = sorted(record.agent_looks, key=lambda lk: (lk.observer, lk.t_s))
    figs = perc.look_figures(looks)
    for o, f in figs["per_observer"].items():
        acts = record.agent_activations.get(o)
        f["activations_logged"] = acts
        f["looks_unrecorded"] = None if acts is None else acts - f["looks"]
    figs["overall"]["looks_unrecorded"] = sum(f["looks_unrecorded"] or 0 for f in figs["per_observer"].values())
    out["looks"] = {**figs, "per_observer": {record.label(o): v for o, v in figs["per_observer"].items()}}
    times: dict[int, list[float]] = {}
    silent: dict[int, list[int]] = {}
    for lk in looks:
        times.setdefault(lk.observer, []).append(lk.t_s)
        silent.setdefault(lk.observer, []).append(lk.silent)
    threshold = detector_threshold(record, opts) or 1
    checks = perc.stale_checks(mistakes, times, silent, record.swarm_fixes, float(p["silence_s"]), threshold)
    out["false_suspicions_checked"] = len(checks)
    out["suspicions_after_stale_fixes"] = sum(1 for c in checks if c.stale)
    out["suspicions_unknown_fixes"] = sum(1 for c in checks if c.stale is None)
    out["stale_rule"] = (f"the suspect's latest fix at the observer aged >= silence_s = {p['silence_s']:g} s at some "
                         f"time in the {threshold} Looks before the suspicion (its swarm tlog)")
    out["suspicions"] = checks[:200]
    return out


def review(record: RunRecord, options: ReviewOptions | None = None) -> Review:
    """Compute every metric the record supports; sections without the data they need are None."""
    opts = options or ReviewOptions()
    grid = record.sample_times(opts.max_samples)
    frames = record.positions_at(grid) if len(grid) else np.zeros((0, len(record.robots), 2))
    ids = record.robots
    sep, sep_who = safety.separation_series(frames)
    clr, clr_who = safety.clearance_series(frames, record.obstacles)
    contact = opts.contact_m if opts.contact_m is not None else (EPS_M if record.source == "engine trace" else None)
    safety_out: dict[str, Any] = {
        "min_separation": safety.closest(grid, sep, sep_who, ids) if len(grid) else None,
        "min_obstacle_clearance": safety.closest(grid, clr, clr_who, ids) if record.obstacles else None,
        "exact": record.exact_breakpoints and len(grid) < opts.max_samples,
        "contact_threshold_m": contact,
        "reported_collisions": record.collisions[:100],
        "reported_collisions_total": (record.summary or {}).get("collisions", len(record.collisions))
        if record.source == "engine trace" else len(record.collisions),
        "reported_obstacle_collisions_total": sum(1 for c in record.collisions if c.obstacle is not None),
    }
    if safety_out["min_separation"] is not None:
        s = safety_out["min_separation"]
        safety_out["min_separation"] = {"distance_m": s.distance_m, "t": s.t, "robots": [s.a, ids[s.b]]}
    if safety_out["min_obstacle_clearance"] is not None:
        s = safety_out["min_obstacle_clearance"]
        safety_out["min_obstacle_clearance"] = {"distance_m": s.distance_m, "t": s.t, "robot": s.a, "obstacle": s.b}
    if contact is not None and len(grid):
        rc = safety.robot_contacts(grid, frames, contact, ids)
        oc = safety.obstacle_contacts(grid, frames, record.obstacles, contact, ids)
        safety_out.update(robot_contacts=len(rc), robot_contact_events=rc[:100], obstacle_contacts=len(oc),
                          obstacle_contact_events=oc[:100])
    detection, det_series, detected_at = _detection(record, opts)
    formation_out, form_series = _formation(record, opts, _Beliefs(record), detected_at)
    agreement_out, agr_series = _agreement(record)
    moves = _moves(record)
    links = _link_health(record, opts)
    metrics = {
        "source": record.source, "paths": record.paths, "time_unit": record.time_unit,
        "algorithm": record.algorithm, "model": record.model, "k": record.k, "params": record.params,
        "robots": len(record.robots), "start_t": record.start_t, "end_t": record.end_t,
        "duration": record.end_t - record.start_t, "handover_t": record.handover_t,
        "crashes": record.crashes, "corruptions": record.corruptions,
        "logs": record.notes,
        "remarks": record.remarks,
        "reference": record.reference,
        "formation": formation_out,
        "safety": safety_out,
        "detection": detection,
        "agreement": agreement_out,
        "schedule": _schedule(record, opts, moves),
        "motion": _motion(record, opts, moves, grid, frames),
        "flocking": _flocking(record, grid, frames, opts),
        "links": links,
        "link_security": run_refusals((record.summary or {}).get("run_summary")),
        "perception": _perception(record, opts, det_series.get("mistakes", [])),
    }
    series = {"t": grid, "frames": frames, "separation": sep, "clearance": clr, "formation": form_series,
              "detection": det_series, "agreement": agr_series}
    return Review(record, _plain(metrics), series)


def metrics_document(reviews: list[Review]) -> dict[str, Any]:
    """The metrics.json document: format, version and one entry per run."""
    return {"format": REVIEW_FORMAT, "version": REVIEW_VERSION, "runs": [r.metrics for r in reviews]}
