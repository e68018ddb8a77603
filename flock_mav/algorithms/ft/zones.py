"""Movement zones of Algorithms 5 and 6, and the choice of a destination inside one.

A zone is centred at the robot: a circle, a half circle above or below it (closed: the horizontal
diameter belongs to it), or the segment to its right. Its radius is
min(eps_r, gap to the previous robot, gap to the next robot)/(k+1)(k+2), where the gap is the full
distance to a neighbour on the same horizontal line and the y distance (dist to proj) otherwise.

Inside the zone the destination must (Lemma 6, Assumption 3, Lemma 8): differ from the current
position by an observable amount; keep the straight path clear of robots known to have crashed
(by a clearance); not cross the robot's own path of its last k+1 activations (HistoryMove).
`choose_destination` searches 24 directions around the preferred one and keeps the feasible move
that ends nearest the goal, so a robot blocked by a crashed robot goes round it and a robot already
on its target still moves.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flock_mav.geometry import EPS_M

MIN_MOVE_M: float = 1000 * EPS_M
"""The shortest move we ever make: far above EPS_M, so the failure detector sees every move."""

CIRCLE, HALF_ABOVE, HALF_BELOW, SEGMENT = "circle", "half_above", "half_below", "segment"
ZONE_KINDS: tuple[str, ...] = (CIRCLE, HALF_ABOVE, HALF_BELOW, SEGMENT)

_STEPS = 12  # directions every pi/12 on each side of the preferred one
_OFFSETS = np.array([0.0] + [s * j * math.pi / _STEPS for j in range(1, _STEPS) for s in (1, -1)] + [math.pi])
_BACKTRACK_SIN = math.sin(math.pi / 24)
_BACKTRACK_COS = math.cos(math.pi / 24)
_TOUCH_M = MIN_MOVE_M / 10
_VERTEX_CLEARANCE_M = 10 * EPS_M
_NO_POINTS = np.zeros((0, 2))
_NO_SEGMENTS = np.zeros((0, 2, 2))
_NO_SEGMENTS.setflags(write=False)


@dataclass(frozen=True, slots=True, eq=False)
class Zone:
    """Zone(r_i), centred at the robot: the moves d allowed are |d| <= reach_m and normals @ d <= bounds.

    kind: the thesis case (one of ZONE_KINDS); radius_m: the thesis radius
    min(eps_r, gaps)/(k+1)(k+2), reported for traces. With rule "thesis" the region is exactly the
    thesis's circle, half circle or segment; with "directional" only moving *towards* a neighbour
    (its y level, or its position) is bounded by the gap, which contains the thesis zone.
    """

    kind: str
    radius_m: float
    reach_m: float
    normals: np.ndarray
    bounds: np.ndarray


def movement_zone(
    own: np.ndarray,
    prev: np.ndarray | None,
    nxt: np.ndarray | None,
    eps_r_m: float,
    k: int,
    *,
    rule: str = "directional",
) -> Zone:
    """Zone of a robot from its neighbours in the rank sequence (None: leader / last robot).

    Algorithm 5 (leader: no prev), Algorithm 6 (followers) and the last robot's zone described after
    it. With rule "directional" a neighbour whose y gap is so small that a gap-based bound would
    fall below MIN_MOVE_M is treated as on the same line (half circle or segment), which keeps that
    gap from shrinking; with rule "thesis" the same line is the thesis's: y equal within EPS_M.
    """
    denom = (k + 1) * (k + 2)
    tight = EPS_M if rule == "thesis" else max(EPS_M, MIN_MOVE_M * denom)
    reach = eps_r_m
    normals: list[tuple[float, float]] = []
    bounds: list[float] = []
    same = {}
    ox, oy = float(own[0]), float(own[1])
    for name, q, up in (("prev", prev, 1.0), ("next", nxt, -1.0)):
        if q is None:
            same[name] = False
            continue
        vx, vy = float(q[0]) - ox, float(q[1]) - oy
        dist = math.hypot(vx, vy)
        dy = abs(vy)
        same[name] = dy <= tight if rule == "thesis" else dy < tight
        gap = dist if same[name] else dy
        reach = min(reach, gap)
        # Never towards the neighbour's y level by more than gap/(k+1)(k+2) (0 on the same line)...
        normals.append((0.0, up))
        bounds.append(0.0 if same[name] else dy / denom)
        # ...nor towards the neighbour itself by more than dist/(k+1)(k+2) (Lemma 6).
        if dist > 0:
            normals.append((vx / dist, vy / dist))
            bounds.append(dist / denom)
    if same["prev"] and same["next"]:
        kind = SEGMENT
    elif same["next"]:
        kind = HALF_ABOVE
    elif same["prev"]:
        kind = HALF_BELOW
    else:
        kind = CIRCLE
    radius = reach / denom
    if rule == "thesis":
        normals, bounds = _thesis_constraints(kind)
        return Zone(kind, radius, radius, np.array(normals).reshape(-1, 2), np.array(bounds))
    return Zone(kind, radius, eps_r_m / denom, np.array(normals).reshape(-1, 2), np.array(bounds))


def _thesis_constraints(kind: str) -> tuple[list[tuple[float, float]], list[float]]:
    if kind == HALF_ABOVE:
        return [(0.0, -1.0)], [0.0]
    if kind == HALF_BELOW:
        return [(0.0, 1.0)], [0.0]
    if kind == SEGMENT:  # Right(r_i) only
        return [(0.0, 1.0), (0.0, -1.0), (-1.0, 0.0)], [0.0, 0.0, 0.0]
    return [], []


def zone_contains(zone: Zone, own: np.ndarray, point: np.ndarray, tol: float = EPS_M) -> bool:
    """True when `point` lies in the zone centred at `own` (with tolerance)."""
    v = np.asarray(point, dtype=np.float64) - own
    if float(np.hypot(*v)) > zone.reach_m + tol:
        return False
    return bool(np.all(zone.normals @ v <= zone.bounds + tol))


@dataclass(frozen=True, slots=True)
class Choice:
    """A chosen destination and how it was found (for the activation's report)."""

    destination: np.ndarray
    fallback: int  # 0: normal; 1: shorter moves; 2: clearance waived; 3: no feasible move at all


def choose_destination(
    own: np.ndarray,
    zone: Zone,
    goal: np.ndarray,
    *,
    max_len: float,
    floor: float,
    crashed: np.ndarray,
    clearance: float,
    history: np.ndarray,
    rest_direction: float = 0.0,
    fast: bool = True,
) -> Choice:
    """The feasible destination in `zone` ending nearest `goal`, moving at most max_len.

    floor: the shortest acceptable move (clipped to [MIN_MOVE_M, zone radius]). crashed: (q, 2)
    positions of suspected robots, kept `clearance` away from the path. history: (h, 2, 2) own
    path segments of the last k+1 activations, never crossed again. rest_direction: the direction
    tried first when the robot already sits on its goal (0: Right(r_i), as Algorithm 3). fast: try
    the straight move first (the best possible when it is feasible at full length and max_len is at
    most the goal's distance, as the callers pass it), then the search's first try direction by
    direction (_nearest_feasible: the full search's choice, to the bit); fast=False runs the full
    numpy search alone (the reference the tests compare with).
    """
    gx, gy = float(goal[0] - own[0]), float(goal[1] - own[1])
    aimed = math.hypot(gx, gy) > EPS_M
    base = math.atan2(gy, gx) if aimed else rest_direction
    cap = min(max_len, zone.reach_m)
    floor = min(max(floor, MIN_MOVE_M), zone.reach_m)
    cap = max(cap, floor)
    near = crashed
    if len(crashed):
        near = crashed[np.hypot(*(crashed - own).T) < cap + clearance]
    if fast and aimed:
        ux, uy = math.cos(base), math.sin(base)
        if _straight_ok(own, ux, uy, cap, zone, near, clearance, history):
            return Choice(np.array([own[0] + cap * ux, own[1] + cap * uy]), 0)
    dirs = _directions(base)
    if fast:
        end = _nearest_feasible(own, dirs, zone, goal, cap, min(floor, cap) * (1 - 1e-9), near, clearance, history,
                                aimed)
        if end is not None:
            return Choice(end, 0)
    room = np.minimum(_zone_limits(dirs, zone), cap)
    if len(history):
        room = np.minimum(room, _history_limits(own, dirs, history))
        vertices = _history_vertices(own, history)
        if len(vertices):
            room = np.minimum(room, _obstacle_limits(own, dirs, vertices, _VERTEX_CLEARANCE_M))
    # relaxations, in order: the floor, then a floor of MIN_MOVE_M, then the crash clearance too
    relaxations = ((floor, clearance), (MIN_MOVE_M, clearance), (MIN_MOVE_M, MIN_MOVE_M))
    lengths = clear = None
    for fallback, (fl, cl) in enumerate(relaxations):
        if fallback != 1:  # the second try only lowers the floor: same lengths
            if fallback == 2 and not len(near):
                break  # waiving the clearance changes nothing without crashed robots nearby
            lengths = np.minimum(room, _obstacle_limits(own, dirs, near, cl)) if len(near) else room
            clear = _clear_of_history(own, dirs, lengths, history)
        ok = (lengths >= min(fl, cap) * (1 - 1e-9)) & clear
        if ok.any():
            ends = own + dirs[ok] * lengths[ok, None]
            best = int(np.argmin(np.hypot(*(ends - goal).T)))
            return Choice(ends[best], fallback)
    return Choice(own + dirs[0] * MIN_MOVE_M, 3)


def _history_vertices(own: np.ndarray, history: np.ndarray) -> np.ndarray:
    """End points of the history segments, but the current position (where the last move ended).

    Two segments that do not cross are closest at an end point of one of them, so keeping the path
    clear of these points (and its own end clear of the segments) keeps it clear of the history.
    """
    if len(history) == 0:
        return _NO_POINTS
    ox, oy = float(own[0]), float(own[1])
    kept = [q for seg in history.tolist() for q in seg
            if max(abs(q[0] - ox), abs(q[1] - oy)) > _TOUCH_M and q[0] == q[0] and q[1] == q[1]]  # NaN: out
    return np.array(kept) if kept else _NO_POINTS


def _straight_ok(
    own: np.ndarray,
    ux: float,
    uy: float,
    length: float,
    zone: Zone,
    crashed: np.ndarray,
    clearance: float,
    history: np.ndarray,
) -> bool:
    """Whether the move of `length` along (ux, uy) passes every test of the full search unshortened.

    Scalar twin of _zone_limits, _obstacle_limits (crashed robots and history vertices),
    _history_limits and _clear_of_history for one direction (numpy's per-call cost dominates for
    a handful of segments).
    """
    px, py = float(own[0]), float(own[1])
    short = length * (1 - 1e-9)
    for (nx, ny), b in zip(zone.normals.tolist(), zone.bounds.tolist(), strict=True):
        dot = ux * nx + uy * ny
        if dot > 1e-12 and b / dot < short:
            return False
    segs = history.tolist()
    vertices = [q for seg in segs for q in seg if max(abs(q[0] - px), abs(q[1] - py)) > _TOUCH_M]
    for points, c in ((crashed.tolist(), clearance), (vertices, _VERTEX_CLEARANCE_M)):
        c2 = c * c
        for qx, qy in points:
            wx, wy = qx - px, qy - py
            proj = ux * wx + uy * wy
            if proj <= 0:
                continue
            d2 = wx * wx + wy * wy
            if d2 < c2:
                return False
            perp2 = d2 - proj * proj
            if perp2 < c2 and proj - math.sqrt(c2 - perp2) < short:
                return False
    ex, ey = px + length * ux, py + length * uy
    tol_t = MIN_MOVE_M / 10
    for (ax, ay), (bx, by) in segs:
        sx, sy = bx - ax, by - ay
        seg2 = sx * sx + sy * sy
        seg_len = math.sqrt(seg2)
        # touching the current position: no leaving (almost) along the segment
        t_own = min(max(((px - ax) * sx + (py - ay) * sy) / max(seg2, EPS_M**2), 0.0), 1.0)
        if math.hypot(px - ax - t_own * sx, py - ay - t_own * sy) <= _TOUCH_M:
            for qx, qy in ((ax, ay), (bx, by)):
                far = math.hypot(qx - px, qy - py)
                if far > EPS_M and (ux * (qx - px) + uy * (qy - py)) / far > _BACKTRACK_COS:
                    return False
        wx, wy = ax - px, ay - py
        denom = ux * sy - uy * sx
        cross_wu = wx * uy - wy * ux
        if abs(denom) <= 1e-12 * max(seg_len, EPS_M):
            if abs(cross_wu) <= EPS_M:
                ta = wx * ux + wy * uy
                tb = (bx - px) * ux + (by - py) * uy
                if max(ta, tb) > tol_t and max(min(ta, tb), 0.0) / 2 < short:
                    return False
        else:
            t = (wx * sy - wy * sx) / denom
            sp = cross_wu / denom
            if -1e-9 <= sp <= 1 + 1e-9 and t > tol_t and t / 2 < short:
                return False
        t_end = min(max(((ex - ax) * sx + (ey - ay) * sy) / max(seg2, EPS_M**2), 0.0), 1.0)
        if math.hypot(ex - ax - t_end * sx, ey - ay - t_end * sy) < length * _BACKTRACK_SIN:
            return False
    return True


def _point_limits(dirs: np.ndarray, w: np.ndarray, clearance: float, cap: float) -> _PointLimits | None:
    """What _obstacle_limits needs per direction, for the points (`w`: minus own) that could bound a
    move of at most `cap` (a farther point's limit exceeds cap): None when there are none."""
    c = clearance
    dist2 = [wx * wx + wy * wy for wx, wy in w.tolist()]
    reach2 = (cap + c) ** 2 * (1 + 1e-6)
    keep = [q for q, d2 in enumerate(dist2) if d2 <= reach2]
    if not keep:
        return None
    return _PointLimits((dirs @ w.T).tolist(), [dist2[q] for q in keep], keep, c**2)


@dataclass(slots=True)
class _PointLimits:
    """The matrix product of _obstacle_limits (computed whole, as there) and the points kept."""

    proj: list[list[float]]
    dist2: list[float]
    keep: list[int]
    c2: float

    def limit(self, j: int, length: float) -> float:
        """min(length, direction j's limit), the same IEEE operations as _obstacle_limits."""
        row, c2 = self.proj[j], self.c2
        for q, d2 in zip(self.keep, self.dist2, strict=True):
            proj = row[q]
            if proj > 0:
                perp2 = d2 - proj * proj
                if d2 < c2:
                    length = min(length, 0.0)
                elif perp2 < c2:
                    length = min(length, max(proj - math.sqrt(max(c2 - perp2, 0.0)), 0.0))
        return length


def _nearest_feasible(
    own: np.ndarray,
    dirs: np.ndarray,
    zone: Zone,
    goal: np.ndarray,
    cap: float,
    least: float,
    near: np.ndarray,
    clearance: float,
    history: np.ndarray,
    aimed: bool,
) -> np.ndarray | None:
    """The search's first try (moves of at least `least`, crash clearance kept), direction by
    direction, nearest-possible first, until no direction left could end nearer the goal: the end
    the full search picks, or None when no direction passes (the full search then relaxes).

    Scalar twin of _zone_limits, _history_limits, _obstacle_limits and _clear_of_history: the same
    IEEE operations per direction and segment, numpy's matrix products (computed whole, as there)
    and numpy's hypot wherever its rounding could differ from math.hypot's.
    """
    ox, oy = float(own[0]), float(own[1])
    gx, gy = float(goal[0]), float(goal[1])
    dl = dirs.tolist()
    ndir = len(dl)
    reach = zone.reach_m
    bounds = zone.bounds.tolist()
    dots = (dirs @ zone.normals.T).tolist() if bounds else None
    segs = history.tolist()
    checked = ox + oy + gx + gy + reach + cap + clearance + sum(v for seg in segs for q in seg for v in q)
    checked += sum(bounds) + (sum(map(sum, dots)) if dots else 0.0) + (float(np.sum(near)) if len(near) else 0.0)
    if not math.isfinite(checked):
        return None  # NaN or infinity somewhere (or a sum too large): left to the full search
    edges = [(bx - ax, by - ay) for (ax, ay), (bx, by) in segs]  # as history[:, 1] - history[:, 0]
    seg_len = np.hypot(*zip(*edges, strict=True)) if segs else None
    crossing, ending = [], []  # per segment: what the crossing test and the end's clearance use
    for ((ax, ay), (bx, by)), (e0, e1), sl in zip(segs, edges, seg_len.tolist() if segs else (), strict=True):
        w0, w1 = ax - ox, ay - oy
        crossing.append((e0, e1, w0, w1, bx - ox, by - oy, w0 * e1 - w1 * e0, 1e-12 * max(sl, EPS_M)))
        ending.append((ax, ay, e0, e1, max(e0 * e0 + e1 * e1, EPS_M**2)))
    backtrack = [(dirs @ along.T).tolist() for along in _backtrack_directions(own, history, seg_len)] if segs else []
    # _history_vertices less own, as one array (what _obstacle_limits's pts - own gives)
    away = [(qx - ox, qy - oy) for seg in segs for qx, qy in seg
            if max(abs(qx - ox), abs(qy - oy)) > _TOUCH_M]
    limits = [lim for w, c in ((np.array(away) if away else None, _VERTEX_CLEARANCE_M),
                               (near - own if len(near) else None, clearance))
              if w is not None and (lim := _point_limits(dirs, w, c, cap)) is not None]
    tol_t = MIN_MOVE_M / 10

    def evaluate(j: int, within: float) -> tuple[int, float, float, float] | None:
        """Direction j's end and its distance to the goal, if the first try accepts it and it may
        end within `within` of the goal."""
        ux, uy = dl[j]
        length = reach
        if dots is not None:
            for b, d in zip(bounds, dots[j], strict=True):
                if d > 1e-12 and b / d < length:
                    length = b / d
        length = min(length, cap)
        for e0, e1, w0, w1, b0, b1, cross_we, par in crossing:
            denom = ux * e1 - uy * e0
            cross_wu = w0 * uy - w1 * ux
            if abs(denom) <= par:
                if abs(cross_wu) <= EPS_M:
                    ta = w0 * ux + w1 * uy
                    tb = b0 * ux + b1 * uy
                    if max(ta, tb) > tol_t:
                        length = min(length, max(min(ta, tb), 0.0) / 2)
            else:
                t = cross_we / denom
                s = cross_wu / denom
                if s >= -1e-9 and s <= 1 + 1e-9 and t > tol_t and t / 2 < length:
                    length = t / 2
        if length < least:
            return None
        if length < cap:  # the zone and the history alone may keep this direction from ending near enough
            t = min(max(vx * ux + vy * uy, least), length)
            if math.hypot(vx - t * ux, vy - t * uy) > within:
                return None
        if backtrack and any(max(rows[j]) > _BACKTRACK_COS for rows in backtrack):  # finite: max is any
            length = min(length, 0.0)  # what _history_limits gives a backtracking direction
        for lim in limits:
            length = lim.limit(j, length)
        if length < least:
            return None
        if not math.isfinite(length):
            raise OverflowError  # an unbounded zone: left to the full search
        ex, ey = ox + ux * length, oy + uy * length
        dist = math.hypot(ex - gx, ey - gy)
        if dist > within:
            return None
        thr = length * _BACKTRACK_SIN
        tol = 1e-9 * thr + 1e-300
        for ax, ay, e0, e1, ee in ending:
            r0, r1 = ex - ax, ey - ay
            s = (r0 * e0 + r1 * e1) / ee
            if s < 0.0:  # the clip to [0, 1] (a zero's sign cannot reach the gap)
                s = 0.0
            elif s > 1.0:
                s = 1.0
            qx, qy = r0 - s * e0, r1 - s * e1
            gap = math.hypot(qx, qy)  # numpy's hypot decides when the two could differ
            if (gap < thr) if abs(gap - thr) > tol else not np.hypot(qx, qy) >= thr:
                return None
        return j, ex, ey, dist

    # A lower bound on how near the goal a direction's end can be (a move in [least, cap]), with a
    # slack far above the rounding of the ends and distances: no direction whose bound exceeds the
    # nearest end found (plus the slack) can be the search's choice.
    vx, vy = gx - ox, gy - oy
    slack = 2e-9 * (math.hypot(vx, vy) + cap) + 2e-12 * (1 + abs(ox) + abs(oy) + abs(gx) + abs(gy))

    def bound(j: int) -> float:
        ux, uy = dl[j]
        t = min(max(vx * ux + vy * uy, least), cap)
        return math.hypot(vx - t * ux, vy - t * uy)

    found: list[tuple[int, float, float, float]] = []
    best = math.inf

    def visit(j: int, lb: float) -> bool:
        """Evaluate direction j unless its bound `lb` rules it out; False when it does."""
        nonlocal best
        within = best * (1 + 1e-9) + slack
        if lb > within:
            return False
        if (hit := evaluate(j, within)) is not None:
            found.append(hit)
            best = min(best, hit[3])
        return True

    try:
        if aimed:
            # the bound grows with the angle from the goal's direction and |_OFFSETS| never
            # decreases: the first direction ruled out rules out the rest; the two horizontals go
            # in where their bounds put them
            spare = sorted((bound(j), j) for j in range(len(_OFFSETS), ndir))
            for j in range(len(_OFFSETS)):
                lb = bound(j)
                while spare and spare[0][0] <= lb:
                    visit(spare[0][1], spare.pop(0)[0])
                if not visit(j, lb):
                    break
            for lb, h in spare:
                visit(h, lb)
        else:
            bounds_all = [bound(j) for j in range(ndir)]
            for j in sorted(range(ndir), key=bounds_all.__getitem__):
                if not visit(j, bounds_all[j]):
                    break
    except OverflowError:
        return None
    if not found:
        return None
    close = sorted(f for f in found if f[3] <= best * (1 + 1e-9) + slack)
    if len(close) > 1:
        ends = np.array([f[1:3] for f in close])
        pick = close[int(np.argmin(np.hypot(*(ends - goal).T)))]
    else:
        pick = close[0]
    return np.array([pick[1], pick[2]])


_HORIZ = np.array([[1.0, 0.0], [-1.0, 0.0]])
_HORIZ_REV = _HORIZ[::-1].copy()


def _directions(base: float) -> np.ndarray:
    """Unit directions to try, nearest the preferred one first, then both horizontals (a half
    circle's diameter and the segment cases need them exactly)."""
    ang = base + _OFFSETS
    d = np.empty((len(_OFFSETS) + 2, 2))
    d[:-2, 0] = np.cos(ang)  # contiguous in and out: the same cos/sin kernels as a plain call
    d[:-2, 1] = np.sin(ang)
    d[-2:] = _HORIZ_REV if math.cos(base) < 0 else _HORIZ
    return d


def _zone_limits(dirs: np.ndarray, zone: Zone) -> np.ndarray:
    """Per direction, how far the zone lets the robot go (normals @ d <= bounds, |d| <= reach)."""
    if len(zone.bounds) == 0:
        return np.full(len(dirs), zone.reach_m)
    dots = dirs @ zone.normals.T  # (D, c)
    t = np.full(dots.shape, np.inf)
    np.divide(zone.bounds[None, :], dots, out=t, where=dots > 1e-12)
    return np.minimum(zone.reach_m, t.min(axis=1))


def _obstacle_limits(own: np.ndarray, dirs: np.ndarray, pts: np.ndarray, clearance: float) -> np.ndarray:
    """Per direction, how far one can go before coming within `clearance` of a point."""
    if len(pts) == 0:
        return np.full(len(dirs), np.inf)
    w = pts - own  # (q, 2)
    proj = dirs @ w.T  # (D, q)
    dist2 = (w**2).sum(axis=1)[None, :]
    c2 = clearance**2
    perp2 = dist2 - proj**2
    inside = dist2 < c2
    close = perp2 < c2
    some_inside = bool(inside.any())
    if not (some_inside or close.any()):
        return np.full(len(dirs), np.inf)  # no path comes within clearance of any point
    ahead = proj > 0
    # Already within clearance: only moves that do not approach the point are allowed.
    hit = ahead & close & ~inside
    t_enter = proj - np.sqrt(np.maximum(c2 - perp2, 0.0))
    t = np.where(hit, np.maximum(t_enter, 0.0), np.where(inside & ahead, 0.0, np.inf) if some_inside else np.inf)
    return t.min(axis=1)


def _history_limits(own: np.ndarray, dirs: np.ndarray, segs: np.ndarray) -> np.ndarray:
    """Per direction, how far one can go (half way to the first crossing) without crossing `segs`."""
    if len(segs) == 0:
        return np.full(len(dirs), np.inf)
    a = segs[:, 0, :]  # (h, 2)
    e = segs[:, 1, :] - a
    w = a - own
    e0, e1, w0, w1 = e[:, 0], e[:, 1], w[:, 0], w[:, 1]
    seg_len = np.hypot(e0, e1)
    ux, uy = dirs[:, 0:1], dirs[:, 1:2]  # (D, 1)
    denom = ux * e1 - uy * e0  # cross(u, e): (D, h)
    cross_we = w0 * e1 - w1 * e0  # (h,)
    cross_wu = w0 * uy - w1 * ux  # cross(w, u): (D, h)
    parallel = np.abs(denom) <= 1e-12 * np.maximum(seg_len, EPS_M)
    tol_t = MIN_MOVE_M / 10
    if parallel.any():
        safe = np.where(parallel, 1.0, denom)
        t = cross_we / safe
        s = cross_wu / safe
        crossing = (~parallel) & (s >= -1e-9) & (s <= 1 + 1e-9) & (t > tol_t)
        t_cross = np.where(crossing, t / 2, np.inf)
        # Collinear overlap: moving along a segment of the history.
        collinear = parallel & (np.abs(cross_wu) <= EPS_M)
        ta = w0 * ux + w1 * uy
        tb = (segs[None, :, 1, 0] - own[0]) * ux + (segs[None, :, 1, 1] - own[1]) * uy
        t_lo, t_hi = np.minimum(ta, tb), np.maximum(ta, tb)
        overlap = collinear & (t_hi > tol_t)
        t_col = np.where(overlap, np.maximum(t_lo, 0.0) / 2, np.inf)
        t_hist = np.minimum(t_cross, t_col).min(axis=1)
    else:  # the common case: no collinear overlap to look for
        t = cross_we / denom
        s = cross_wu / denom
        crossing = (s >= -1e-9) & (s <= 1 + 1e-9) & (t > tol_t)
        t_hist = np.where(crossing, t / 2, np.inf).min(axis=1)
    # A segment through the current position (the last move ends here): leaving along it, even
    # almost, walks back over points just visited, which the crossing test cannot see.
    for along in _backtrack_directions(own, segs, seg_len):
        t_hist[(dirs @ along.T > _BACKTRACK_COS).any(axis=1)] = 0.0
    return t_hist


def _le_hypot(dx: float, dy: float, limit: float) -> bool:
    """np.hypot(dx, dy) <= limit, from math.hypot unless the two could fall on different sides."""
    value = math.hypot(dx, dy)
    if abs(value - limit) > 1e-9 * limit + 1e-300:
        return value <= limit
    return bool(np.hypot(dx, dy) <= limit)


def _backtrack_directions(own: np.ndarray, segs: np.ndarray, seg_len: np.ndarray) -> list[np.ndarray]:
    """Unit vectors (q, 2) from `own` to the start points, then to the end points, of the segments
    passing within _TOUCH_M of it (end points within EPS_M of `own` left out; empty groups dropped).

    Scalar twin of a numpy pass over the (few) segments: the same operations in the same order,
    numpy's hypot wherever its rounding could matter.
    """
    ox, oy = float(own[0]), float(own[1])
    floor2 = EPS_M**2
    starts: list[tuple[float, float]] = []
    ends: list[tuple[float, float]] = []
    for ((ax, ay), (bx, by)), sl in zip(segs.tolist(), seg_len.tolist(), strict=True):
        ex, ey = bx - ax, by - ay
        rx, ry = ox - ax, oy - ay
        s_own = min(max((rx * ex + ry * ey) / max(sl * sl, floor2), 0.0), 1.0)
        dx, dy = rx - s_own * ex, ry - s_own * ey
        if _le_hypot(dx, dy, _TOUCH_M):
            for group, (qx, qy) in ((starts, (ax, ay)), (ends, (bx, by))):
                wx, wy = qx - ox, qy - oy
                if not _le_hypot(wx, wy, EPS_M):
                    group.append((wx, wy))
    out = []
    for group in (starts, ends):
        if group:
            unit = []
            for x, y in group:
                h = float(np.hypot(x, y))  # the divisor: numpy's rounding, as the array pass had it
                unit.append((x / h, y / h))
            out.append(np.array(unit))
    return out


def _clear_of_history(own: np.ndarray, dirs: np.ndarray, lengths: np.ndarray, segs: np.ndarray) -> np.ndarray:
    """Per direction, whether the move's end keeps length*sin(7.5 deg) away from every history segment.

    The crossing test alone lets a move that heads almost straight back along the last segment (it
    only touches it at the start) end next to a point visited one activation ago.
    """
    if len(segs) == 0:
        return np.ones(len(dirs), dtype=bool)
    ends = own + dirs * np.where(np.isfinite(lengths), lengths, 0.0)[:, None]  # (D, 2)
    a = segs[:, 0, :]
    e = segs[:, 1, :] - a
    floor2 = EPS_M**2
    ee = np.array([max(ex * ex + ey * ey, floor2) for ex, ey in e.tolist()])  # squares: no signed zeros
    rel = ends[:, None, :] - a[None, :, :]  # (D, h, 2)
    s = np.minimum(np.maximum((rel * e[None]).sum(axis=2) / ee[None], 0.0), 1.0)
    gap = np.hypot(*(rel - s[..., None] * e[None]).transpose(2, 0, 1)).min(axis=1)
    return gap >= lengths * _BACKTRACK_SIN


def history_after_look(history: np.ndarray, own: np.ndarray) -> np.ndarray:
    """HistoryMove with its last segment ending where the robot actually stopped (moves may be cut short).

    A history of the wrong shape (corrupted memory, thesis ch. 6) is dropped.
    """
    history = np.asarray(history, dtype=np.float64)
    if history.ndim != 3 or history.shape[1:] != (2, 2):
        return _NO_SEGMENTS
    # a finite sum needs every term finite (an overflow only sends it to the elementwise check)
    if not math.isfinite(sum(history.ravel().tolist())) and not np.isfinite(history).all():
        return _NO_SEGMENTS
    if len(history) == 0:
        return history
    out = history.copy()
    out[-1, 1] = own
    out.setflags(write=False)
    return out


def history_push(history: np.ndarray, start: np.ndarray, end: np.ndarray, keep: int) -> np.ndarray:
    """HistoryMove after this activation's move (CurrMove), keeping the last `keep` segments."""
    kept = history[len(history) - keep + 1 :] if len(history) >= keep else history
    out = np.empty((len(kept) + 1, 2, 2))
    out[:-1] = kept
    out[-1, 0] = start
    out[-1, 1] = end
    out.setflags(write=False)
    return out


EMPTY_HISTORY = _NO_SEGMENTS
