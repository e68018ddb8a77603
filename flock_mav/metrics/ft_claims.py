"""The figures behind thesis chapter 4's claims, measured from an engine trace of an F_T run.

Every function reads the trace's events (docs/trace-format.md) and the run's configuration; none
trusts what the algorithm says about itself except where the claim is about its beliefs (what it
suspected, the rank sequence it computed). Positions are the true global ones the engine logged.

- Lemma 2 / Theorem 1: detection latency of each crash by each correct robot, in the observer's
  own activations counted from its first Look after the crash, against the bounds k+1 (Lemma 2 as
  printed) and suspect_after+1 (what the detector's threshold allows).
- Theorem 2: false suspicions (a robot suspected at a Look before it crashed).
- Theorems 3-4: rank sequences after each robot's first k activations: the order of correct robots
  never differs from the initial order; when every crash so far has been detected by every correct
  robot ("settled"), all sequences and leaders are identical. The initial order is the robots' own:
  Algorithm 2 applied to what each robot saw at its first Look, in its own frame (the trace
  header's frame offsets); when they disagree, `initial_orders_agree` is False and each robot is
  judged against its own.
- Theorem 5: collisions and minimum separation (the engine's continuous-time figures), and how close
  a correct robot's path came to a crashed robot.
- Lemma 9 / Theorem 6: time to form and to re-form after each crash (from when on every robot
  stays within eps_r of its target), how long the formation then held (in activations: Looks of
  all robots) and how far the leader went meanwhile (path length, and farthest from its start).
- Lemma 6 / Assumption 3: zero-length moves, moves crossing the robot's own path of its last k+1
  moves, and moves crossing another robot's path of that robot's last k+1 moves.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from flock_mav.algorithms.ft.formation import formation_targets
from flock_mav.algorithms.ft.params import FTParams, suspicion_threshold
from flock_mav.algorithms.ft.ranking import rank_order
from flock_mav.geometry import EPS_M

_TRIM_M = 1e-7  # a move's first 0.1 um is not checked against the segment it starts from


@dataclass
class _Trace:
    """The events of one run, indexed the way the claims need them."""

    n: int
    k: int
    model: str
    params: FTParams
    start: np.ndarray
    offsets: np.ndarray | None = None  # each robot's frame offset (global = own + offset), if traced
    crash_index: dict[int, int] = field(default_factory=dict)  # robot -> event index of its crash
    crash_ordinal: dict[int, int] = field(default_factory=dict)  # robot -> Looks before its crash
    crash_position: dict[int, np.ndarray] = field(default_factory=dict)
    looks: list[tuple[int, int, int, np.ndarray]] = field(default_factory=list)  # (index, robot, act, pos)
    look_index: dict[tuple[int, int], int] = field(default_factory=dict)  # (robot, act) -> event index
    computes: list[tuple[int, int, int, dict[str, Any]]] = field(default_factory=list)  # (idx, robot, act, rep)
    moves: list[tuple[int, int, np.ndarray, np.ndarray]] = field(default_factory=list)  # (idx, robot, from, to)

    @property
    def correct(self) -> list[int]:
        """Robots that never crash in this run (the thesis's correct robots)."""
        return [r for r in range(self.n) if r not in self.crash_index]


def _index(events: Iterable[Mapping[str, Any]], config: Any) -> _Trace:
    events = list(events)
    header = next((e for e in events if e.get("event") == "header"), None)
    if config is not None:
        n, k, model, params = config.n, config.k, config.model, config.params or FTParams()
    elif header is not None:
        c = header["config"]
        n, k, model = c["n"], c["k"], c["model"]
        params = FTParams(**c["params"]) if c.get("params") else FTParams()
    else:
        raise ValueError("ft_claims needs the run's config or a trace with its header")
    start = np.asarray(header["start"], dtype=np.float64) if header else None
    tr = _Trace(n, k, model, params, start if start is not None else np.zeros((n, 2)))
    if header is not None and header.get("frame_offsets") is not None:
        tr.offsets = np.asarray(header["frame_offsets"], dtype=np.float64)
    n_looks = 0
    for i, e in enumerate(events):
        kind = e.get("event")
        if kind == "look":
            pos = np.asarray(e["positions"], dtype=np.float64)
            if start is None and not tr.looks:
                tr.start = pos
            tr.looks.append((i, e["robot"], e["activation"], pos))
            tr.look_index[(e["robot"], e["activation"])] = i
            n_looks += 1
        elif kind == "compute":
            tr.computes.append((i, e["robot"], e["activation"], e.get("report") or {}))
        elif kind == "move_start":
            tr.moves.append((i, e["robot"], np.asarray(e["from"], float), np.asarray(e["to"], float)))
        elif kind == "crash":
            tr.crash_index[e["robot"]] = i
            tr.crash_ordinal[e["robot"]] = n_looks
            tr.crash_position[e["robot"]] = np.asarray(e["position"], dtype=np.float64)
    return tr


def claims(events: Iterable[Mapping[str, Any]], config: Any = None) -> dict[str, Any]:
    """All chapter 4 figures of one run (the `flock-mav lcm --algorithm ft` hook)."""
    tr = _index(events, config)
    out: dict[str, Any] = {}
    det = detection(tr)
    out.update(det.pop("summary"))
    out.update(false_suspicions(tr))
    out.update(rank_agreement(tr, det["detected_at"]))
    out.update(crash_clearance(tr))
    out.update(formation_times(tr))
    out.update(assumption3(tr))
    return out


def detection(tr: _Trace) -> dict[str, Any]:
    """Lemma 2 / Theorem 1: per (crash, correct observer) latency in the observer's activations."""
    threshold = suspicion_threshold(tr.k, tr.params.model, tr.params.detector)
    by_robot: dict[int, list[tuple[int, int, dict[str, Any]]]] = {}
    for idx, r, act, rep in tr.computes:
        by_robot.setdefault(r, []).append((idx, act, rep))
    looks_of: dict[int, list[int]] = {}
    for idx, r, _act, _pos in tr.looks:
        looks_of.setdefault(r, []).append(idx)
    latencies: list[int] = []
    per_crash: dict[int, dict[int, int | None]] = {}
    detected_at: dict[tuple[int, int], int] = {}  # (crashed, observer) -> look index of detection
    pending = missed = lapses = 0
    for c, ic in tr.crash_index.items():
        per_crash[c] = {}
        for o in tr.correct:
            a0 = int(np.searchsorted(np.asarray(looks_of.get(o, []), dtype=np.int64), ic))
            found: int | None = None
            for _idx, act, rep in by_robot.get(o, []):
                if act <= a0:
                    continue
                has = c in (rep.get("suspected") or [])
                if found is None and has:
                    found = act - a0
                    detected_at[(c, o)] = tr.look_index[(o, act)]
                elif found is not None and not has:
                    lapses += 1
            per_crash[c][o] = found
            if found is not None:
                latencies.append(found)
            elif len(looks_of.get(o, [])) - a0 > threshold:
                missed += 1
            else:
                pending += 1
    summary = {
        "suspect_after": threshold,
        "detections": len(latencies),
        "detection_worst_latency": max(latencies) if latencies else None,
        "detection_bound_lemma2": tr.k + 1,
        "detection_bound_threshold": threshold + 1,
        "detections_missed": missed,
        "detections_pending": pending,
        "suspicion_lapses": lapses,
    }
    return {"summary": summary, "per_crash": per_crash, "detected_at": detected_at}


def false_suspicions(tr: _Trace) -> dict[str, Any]:
    """Theorem 2: suspicions of a robot that had not crashed at the suspecting Look."""
    count = unmatched = 0
    first: dict[str, Any] | None = None
    for _idx, r, act, rep in tr.computes:
        look = tr.look_index[(r, act)]
        for s in rep.get("suspected") or []:
            if s is None:
                unmatched += 1
            elif tr.crash_index.get(s, len(tr.looks) * 10**6) > look:
                count += 1
                if first is None:
                    first = {"observer": r, "activation": act, "suspected": s}
    return {"false_suspicions": count, "false_suspicion_first": first, "suspected_unmatched": unmatched}


def initial_orders(tr: _Trace) -> dict[int, list[int]]:
    """Each robot's initial rank order: Algorithm 2 on the positions of its first Look, in its own
    frame (the global one when the trace has no frame offsets)."""
    out: dict[int, list[int]] = {}
    for _idx, r, _act, pos in tr.looks:
        if r not in out:
            own = pos - tr.offsets[r] if tr.offsets is not None else pos
            out[r] = [int(i) for i in rank_order(own)]
    return out


def reference_order(tr: _Trace) -> tuple[list[int], bool]:
    """The initial rank order the figures are judged against, and whether the robots' own initial
    orders agree: the common one; failing agreement, the most frequent (the global frame's order
    when no robot Looked)."""
    firsts = initial_orders(tr)
    glob = tuple(int(i) for i in rank_order(tr.start))
    if not firsts:
        return list(glob), True
    seqs = [tuple(v) for v in firsts.values()]
    best = max(set(seqs), key=lambda q: (seqs.count(q), q == glob))
    return list(best), len(set(seqs)) == 1


def rank_agreement(tr: _Trace, detected_at: Mapping[tuple[int, int], int]) -> dict[str, Any]:
    """Theorems 3-4 over correct robots' compute events after their first k activations, against
    the robots' own initial order (`reference_order`); each robot's order against its own first."""
    initial, agreed = reference_order(tr)
    own_first = initial_orders(tr)
    correct = set(tr.correct)
    settled_from: dict[int, int] = {}
    for c in tr.crash_index:
        times = [detected_at.get((c, o)) for o in tr.correct]
        settled_from[c] = max(times) if times and all(t is not None for t in times) else 1 << 62  # type: ignore[type-var]
    order_violations = disagree_settled = leader_settled = disagree_unsettled = checked = 0
    first: dict[str, Any] | None = None
    for _idx, r, act, rep in tr.computes:
        if act <= tr.k or "rank_sequence" not in rep or r not in correct:
            continue
        checked += 1
        seq = rep["rank_sequence"]
        look = tr.look_index[(r, act)]
        present = [x for x in seq if x in correct]
        mine = own_first.get(r, initial)
        if present != [x for x in mine if x in correct and x in present]:
            order_violations += 1
            if first is None:
                first = {"robot": r, "activation": act, "rank_sequence": seq}
        crashed = {c for c, ic in tr.crash_index.items() if ic < look}
        if all(settled_from[c] < look for c in crashed):
            expected = [x for x in initial if x not in crashed]
            if seq != expected:
                disagree_settled += 1
            if rep.get("leader") != expected[0]:
                leader_settled += 1
        elif seq != [x for x in initial if x not in crashed]:
            disagree_unsettled += 1
    return {
        "initial_orders_agree": agreed,
        "rank_checked": checked,
        "rank_order_violations": order_violations,
        "rank_order_violation_first": first,
        "rank_disagreements_settled": disagree_settled,
        "leader_disagreements_settled": leader_settled,
        "rank_disagreements_while_detecting": disagree_unsettled,
    }


def crash_clearance(tr: _Trace) -> dict[str, Any]:
    """Theorem 5, crashed robots: the closest any later move's path came to a crashed robot."""
    best = float("inf")
    for idx, r, a, b in tr.moves:
        for c, ic in tr.crash_index.items():
            if c != r and ic < idx:
                best = min(best, float(_point_segment_distance(tr.crash_position[c], a, b)))
    return {"min_distance_to_crashed_m": None if best == float("inf") else best}


def formation_times(tr: _Trace) -> dict[str, Any]:
    """Lemma 9 / Theorem 6 from the true positions at every Look, in the robots' initial rank order.

    The formation is the one the surviving robots must build: the polygon of the robots that have
    not crashed, led by the highest-ranked of them. Crashes cut the run into windows; in each, the
    formation is *formed* from the first Look after which every Look has all robots within eps_r
    (the t_1 of Definition 16) until the window ends. Times are in activations (Looks of all robots)
    from the window's start: the run's start, or the crash.
    """
    initial, _agreed = reference_order(tr)
    eps, d = tr.params.eps_r_m, tr.params.d_m
    cuts = sorted((tr.crash_index[c], c) for c in tr.crash_index)
    windows: list[list[tuple[float, np.ndarray]]] = [[]]  # per window: (error, leader position)
    crashed: set[int] = set()
    ci = 0
    for idx, _r, _act, pos in tr.looks:
        opened = False
        while ci < len(cuts) and cuts[ci][0] < idx:
            crashed.add(cuts[ci][1])
            ci += 1
            opened = True
        if opened and windows[-1]:
            windows.append([])
        order = [x for x in initial if x not in crashed]
        pts = pos[order]
        err = float(np.hypot(*(pts - formation_targets(pts[0], len(order), d)).T).max())
        windows[-1].append((err, pts[0]))
    settle: list[int | None] = []
    exits = 0
    for w in windows:
        errs = np.array([e for e, _ in w])
        bad = np.flatnonzero(errs > eps)
        settle.append(None if len(bad) and bad[-1] == len(errs) - 1 else (int(bad[-1]) + 2 if len(bad) else 1))
        inside = errs <= eps
        exits += int(np.count_nonzero(inside[:-1] & ~inside[1:]))
    last = windows[-1]
    held = 0 if settle[-1] is None else len(last) - settle[-1] + 1
    travel = span = 0.0
    if held > 1:
        lead = np.array([p for _, p in last[-held:]])
        travel = float(np.hypot(*np.diff(lead, axis=0).T).sum())
        span = float(np.hypot(*(lead - lead[0]).T).max())
    return {
        "time_to_form": settle[0],
        "time_to_reform": settle[1:],
        "formation_exits": exits,
        "formed_at_end": settle[-1] is not None,
        "held_activations": held,
        "leader_travel_held_m": travel,
        "leader_span_held_m": span,
        "final_error_m": last[-1][0] if last else None,
    }


def assumption3(tr: _Trace) -> dict[str, Any]:
    """Lemma 6: every move changes position and crosses neither its robot's path of its last k+1
    moves nor another robot's path of that robot's last k+1 moves (start points included).

    A crashed robot's path stops counting once every live robot has Looked after the crash (from
    then on no observer can have seen it there at its previous Look, which is all Algorithm 1
    needs); the point where it rests counts for ever (docs/thesis-notes.md, Assumption 3).
    """
    keep = tr.k + 1
    paths = [deque([np.stack([tr.start[r], tr.start[r]])], maxlen=keep) for r in range(tr.n)]
    zero = own = other = 0
    first: dict[str, Any] | None = None
    fading: dict[int, set[int]] = {}  # crashed robot -> live robots that have not Looked since
    crash_at = {ic: c for c, ic in tr.crash_index.items()}
    crashed: set[int] = set()
    looks = iter(tr.looks)
    nxt_look = next(looks, None)
    for idx, r, a, b in tr.moves:
        while nxt_look is not None and nxt_look[0] < idx:
            li, lr = nxt_look[0], nxt_look[1]
            for c in [c for ic, c in crash_at.items() if ic < li and c not in crashed]:
                crashed.add(c)
                fading[c] = {j for j in range(tr.n) if j not in crashed}
            for c in list(fading):
                fading[c].discard(lr)
                if not fading[c]:
                    rest = tr.crash_position[c]
                    paths[c] = deque([np.stack([rest, rest])], maxlen=keep)
                    del fading[c]
            nxt_look = next(looks, None)
        length = float(np.hypot(*(b - a)))
        if length <= EPS_M:
            zero += 1
            continue
        u = (b - a) / length
        trimmed = a + u * min(_TRIM_M, length / 2)
        mine = np.stack(list(paths[r]))
        if (_segment_distances(trimmed, b, mine) <= EPS_M).any():
            own += 1
            first = first or {"robot": r, "kind": "own", "from": a.tolist(), "to": b.tolist()}
        others = [s for j in range(tr.n) if j != r for s in paths[j]]
        if others and (_segment_distances(a, b, np.stack(others)) <= EPS_M).any():
            other += 1
            first = first or {"robot": r, "kind": "other", "from": a.tolist(), "to": b.tolist()}
        paths[r].append(np.stack([a, b]))
    return {
        "zero_moves": zero,
        "assumption3_own_violations": own,
        "assumption3_other_violations": other,
        "assumption3_violation_first": first,
    }


def _point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    e = b - a
    ee = float(e @ e)
    s = 0.0 if ee == 0 else min(max(float((p - a) @ e) / ee, 0.0), 1.0)
    return float(np.hypot(*(p - (a + s * e))))


def _segment_distances(p: np.ndarray, q: np.ndarray, segs: np.ndarray) -> np.ndarray:
    """Distance from segment pq to each of segs (s, 2, 2)."""
    a, b = segs[:, 0, :], segs[:, 1, :]

    def pt_seg(x: np.ndarray, s0: np.ndarray, s1: np.ndarray) -> np.ndarray:
        e = s1 - s0
        ee = (e**2).sum(axis=-1)
        t = np.where(ee > 0, ((x - s0) * e).sum(axis=-1) / np.where(ee > 0, ee, 1.0), 0.0)
        t = np.clip(t, 0.0, 1.0)
        return np.hypot(*(x - (s0 + t[..., None] * e)).T)

    pq = np.broadcast_to(p, a.shape), np.broadcast_to(q, a.shape)
    d = np.minimum.reduce([pt_seg(pq[0], a, b), pt_seg(pq[1], a, b), pt_seg(a, *pq), pt_seg(b, *pq)])

    def cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
        return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]

    r, s = q - p, b - a
    denom = cross(np.broadcast_to(r, s.shape), s)
    # parallel segments are measured by their end points alone (their crossing test is noise)
    ok = np.abs(denom) > 1e-9 * np.hypot(*r) * np.hypot(*s.T)
    safe = np.where(ok, denom, 1.0)
    t = cross(a - p, s) / safe
    w = cross(a - p, np.broadcast_to(r, s.shape)) / safe
    hit = ok & (t >= 0) & (t <= 1) & (w >= 0) & (w <= 1)
    return np.where(hit, 0.0, d)
