"""`flock-mav run MISSION --live`: the replay view served on 127.0.0.1 while the mission flies.

`LiveFeed` (no I/O) turns the simulator's status (ground truth, as the runner polls it) and the
agents' latest beliefs into replay frames on the mission's clock (0 at the handover): positions in
the thesis frame about the mission origin (flock_mav.mission.live), crashes, the believed leader,
each agent's number of suspects, mission events. `LiveView` serves it: a
ThreadingHTTPServer on 127.0.0.1 at a free port, a random token in the printed URL (every request
without it is refused with 403), the page at `/` and the frames at `/feed?since=N` (long polling:
the answer waits up to LONG_POLL_S for a new frame). Whom each agent suspects comes from the end of
its companion-link tlog (`latest_suspected`). The runner's loop only hands over each status; frames
are built in the view's own thread, and the server only reads the feed: a page that is closed, slow
or never opened changes nothing in the run.
"""

from __future__ import annotations

import html
import http.server
import json
import secrets
import threading
import time
import urllib.parse
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from flock_mav.mission.live import world_xy
from flock_mav.mission.runner import LINKS_DIR
from flock_mav.mission.spec import Mission
from flock_mav.mission.world import start_positions
from flock_mav.protocol.frames import ned_to_thesis
from flock_mav.review import replay
from flock_mav.review.mavlink_record import MATCH_M
from flock_mav.review.tlog import scan_bytes

FRAME_WALL_S = 0.2
"""A new frame at most this often (wall seconds): five updates a second whatever the speed-up."""
LONG_POLL_S = 1.0
"""How long a /feed request waits for a new frame before answering with none."""
MAX_FRAMES_PER_ANSWER = 2000
CLOSE_GRACE_S = 2.0
"""At the run's end, how long the server waits for a page that polls to be told the run is over."""
TAIL_BYTES = 8192
"""How much of the end of each companion-link tlog is read for the agent's latest suspicions."""
OPEN_END = replay.OPEN_END
"""The end time of a suspicion that still holds."""


def latest_suspected(path: Path, tail_bytes: int = TAIL_BYTES) -> np.ndarray | None:
    """(k, 2) north, east (the agent's LOCAL_NED) of what the agent suspected at its latest complete
    activation in the end of its companion-link tlog, or None when the tail holds no belief of it."""
    try:
        with open(path, "rb") as f:
            f.seek(max(0, path.stat().st_size - tail_bytes))
            data = f.read()
    except OSError:
        return None
    s = scan_bytes(data, str(path))  # starts mid-record: the reader skips to the first whole one
    if not s.has("FLOCK_AGENT_BELIEF"):
        return None
    parts: dict[int, dict[int, np.ndarray]] = {}
    counts: dict[int, int] = {}
    if s.has("FLOCK_AGENT_SUSPECTED"):
        for p in s.decode("FLOCK_AGENT_SUSPECTED"):
            c = int(p["count"])
            parts.setdefault(int(p["snapshot_id"]), {})[int(p["part_index"])] = np.stack(
                [p["x"][:c], p["y"][:c]], axis=1).astype(np.float64)
            counts[int(p["snapshot_id"])] = int(p["part_count"])
    for b in s.decode("FLOCK_AGENT_BELIEF")[::-1]:  # the newest belief whose suspects are all here
        sid, n = int(b["snapshot_id"]), int(b["suspected_count"])
        if n == 0:
            return np.zeros((0, 2))
        if sid in parts and len(parts[sid]) == counts.get(sid, -1):
            return np.concatenate([parts[sid][i] for i in sorted(parts[sid])])[:n]
    return None


def matched(points_xy: np.ndarray, xy: np.ndarray, within_m: float = MATCH_M) -> set[int]:
    """Indexes of the vehicles (rows of `xy`, thesis frame) nearest each point, when within `within_m`."""
    out: set[int] = set()
    for p in points_xy:
        d = np.hypot(*(xy - p).T)
        d = np.where(np.isfinite(d), d, np.inf)
        j = int(np.argmin(d)) if len(d) else -1
        if j >= 0 and d[j] <= within_m:
            out.add(j)
    return out


class LiveFeed:
    """Replay frames built from status dicts, thread-safe, with a wait for the next frame."""

    def __init__(self, mission: Mission) -> None:
        self.m = mission
        n = mission.vehicles.count
        self.meta: dict[str, Any] = {
            "format": replay.REPLAY_FORMAT, "version": replay.REPLAY_VERSION, "time_unit": "s",
            "time_base": "mission", "t0": 0.0,  # its frames are on the mission's clock already
            "robots": list(range(n)), "labels": [f"vehicle {i} (sysid {i + 1})" for i in range(n)],
            "scale": replay.CM, "obstacles": replay.obstacles_doc(mission.obstacles),
            "path": [[float(x), float(y)] for x, y in mission.leader.waypoints],
            "range_m": _finite(mission.sensing.range_m), "name": mission.name,
        }
        self.t: list[float] = []
        self.x: list[list[int | None]] = [[] for _ in range(n)]
        self.y: list[list[int | None]] = [[] for _ in range(n)]
        self.crashes: list[dict[str, Any]] = []
        self.leader: list[list[float]] = []
        self.events: list[dict[str, Any]] = []
        self.suspected: list[int | None] = [None] * n
        self.suspicions: list[list[float]] = []
        """[observer, suspect, from, to] as the replay draws them (to = OPEN_END while it holds)."""
        self._open: dict[tuple[int, int], int] = {}
        self._starts = start_positions(mission)
        self.done = False
        self._last_wall = -float("inf")
        self._cond = threading.Condition()

    def add(self, status: dict[str, Any], t_s: float, beliefs: Callable[[], dict[int, dict[str, Any]]] | None = None,
            now: float | None = None, links: Path | None = None) -> bool:
        """Take one status (mission time `t_s`); a frame is kept at most every FRAME_WALL_S. True if kept.
        `links`: the run's link tlogs, whose companion links tell whom each agent suspects."""
        now = time.monotonic() if now is None else now
        if now - self._last_wall < FRAME_WALL_S or (self.t and t_s <= self.t[-1]):
            return False
        self._last_wall = now
        xy = world_xy(self.m, status)
        seen = {c["robot"] for c in self.crashes}
        said = beliefs() if beliefs is not None else {}
        suspects = self._suspects(status, xy, links) if links is not None else {}
        with self._cond:
            if not self.t:
                self.events.append({"t": 0.0, "kind": "handover", "label": "handover to the agents"})
            self.t.append(round(float(t_s), 3))
            for i, v in enumerate(status["vehicles"]):
                for arr, val in ((self.x[i], xy[i, 0]), (self.y[i], xy[i, 1])):
                    arr.append(round(float(val) * replay.CM) if np.isfinite(val) else None)
                if v["crashed"] and i not in seen:
                    self.crashes.append({"robot": i, "t": round(float(t_s), 3)})
            live = [i for i, v in enumerate(status["vehicles"]) if not v["crashed"]]
            leaders = sorted(i for i in live if said.get(i, {}).get("is_leader"))
            if leaders and (not self.leader or self.leader[-1][1] != leaders[0]):
                self.leader.append([round(float(t_s), 3), leaders[0]])
            for i in range(len(self.suspected)):
                self.suspected[i] = said.get(i, {}).get("suspected")
            self._update_suspicions(suspects, round(float(t_s), 3))
            self._cond.notify_all()
        return True

    def _suspects(self, status: dict[str, Any], xy: np.ndarray, links: Path) -> dict[int, set[int]]:
        """observer -> the vehicles it suspects now (its latest activation's list, matched to ground truth)."""
        out: dict[int, set[int]] = {}
        for i, v in enumerate(status["vehicles"]):
            if v["crashed"]:
                continue
            ned = latest_suspected(links / f"vehicle{i:03d}-companion.tlog")
            if ned is not None:
                out[i] = matched(self._starts[i] + ned_to_thesis(ned), xy) - {i}
        return out

    def _update_suspicions(self, suspects: dict[int, set[int]], t: float) -> None:
        for (p, q), k in list(self._open.items()):
            if p in suspects and q not in suspects[p]:
                self.suspicions[k][3] = t
                del self._open[(p, q)]
        for p, qs in suspects.items():
            for q in sorted(qs):
                if (p, q) not in self._open:
                    self._open[(p, q)] = len(self.suspicions)
                    self.suspicions.append([p, q, t, OPEN_END])

    def finish(self, t_s: float | None = None, label: str = "mission over") -> None:
        """The run is over: pages stop polling after their next answer."""
        with self._cond:
            if t_s is not None:
                self.events.append({"t": round(t_s, 3), "kind": "mission end", "label": label})
            self.done = True
            self._cond.notify_all()

    def delta(self, since: int, wait_s: float = 0.0) -> dict[str, Any]:
        """Frames from index `since` on (waiting up to `wait_s` for one), the lists that change, and
        `next`, the index to ask from next time; the first answer (since 0) carries the map too."""
        with self._cond:
            if wait_s > 0 and len(self.t) <= since and not self.done:
                self._cond.wait(wait_s)
            end = min(len(self.t), since + MAX_FRAMES_PER_ANSWER)
            out: dict[str, Any] = {
                "t": self.t[since:end], "x": [xs[since:end] for xs in self.x], "y": [ys[since:end] for ys in self.y],
                "crashes": list(self.crashes), "leader": [list(p) for p in self.leader], "events": list(self.events),
                "suspicions": [list(x) for x in self.suspicions],
                "suspected": list(self.suspected), "next": end, "done": self.done and end == len(self.t),
            }
            if since == 0:
                out["meta"] = dict(self.meta)
            return out


def _finite(v: float | None) -> float | None:
    return float(v) if v is not None and np.isfinite(v) else None


def page(feed: LiveFeed, feed_url: str) -> str:
    """The live page: the replay block, empty, fed from `feed_url`."""
    empty = {**feed.meta, "t": [], "x": [[] for _ in feed.meta["robots"]], "y": [[] for _ in feed.meta["robots"]],
             "crashes": [], "collisions": [], "suspicions": [], "leader": [], "targets": None, "events": []}
    title = f"{feed.m.name}: live"
    return (f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
            f"<style>{replay.style()}</style></head><body class='replay-page'>"
            f"{replay.block(empty, live_url=feed_url, title=title)}<script>{replay.script()}</script></body></html>")


class LiveView:
    """The HTTP server of one run's live view (127.0.0.1, a free port, a token)."""

    def __init__(self, mission: Mission, host: str = "127.0.0.1") -> None:
        self.feed = LiveFeed(mission)
        self.token = secrets.token_urlsafe(16)
        view = self

        class Handler(http.server.BaseHTTPRequestHandler):
            def log_message(self, format: str, *args: Any) -> None:  # the base class names it `format`
                return  # the run's own output stays the progress lines

            def do_GET(self) -> None:
                view._answer(self)

        self.server = http.server.ThreadingHTTPServer((host, 0), Handler)
        self.server.daemon_threads = True
        self._thread = threading.Thread(target=self.server.serve_forever, name="live-view", daemon=True)
        self._latest: tuple[Any, ...] | None = None
        self._news = threading.Event()
        self._stop = threading.Event()
        self._worker = threading.Thread(target=self._frames, name="live-view-frames", daemon=True)
        self.error: str | None = None
        """Why the frames stopped, if they did (the run goes on either way)."""
        self._polled = -float("inf")
        """When a page last asked for frames (monotonic seconds)."""
        self._told_done = threading.Event()

    @property
    def url(self) -> str:
        """The page's address, token included (print it; nothing else grants access)."""
        host, port = self.server.server_address[:2]
        return f"http://{host}:{port}/?token={self.token}"

    def start(self) -> LiveView:
        """Serve, and build frames, in background threads."""
        self._thread.start()
        self._worker.start()
        return self

    def observe(self, status: dict[str, Any], t_s: float,
                beliefs: Callable[[], dict[int, dict[str, Any]]] | None = None, out_dir: Path | None = None) -> None:
        """The runner's status hook: one status at mission time `t_s` (`out_dir`: the run folder). It only
        keeps the status: the frame, with its file reads, is built in the view's own thread, so the runner's
        loop (fault times, supervision) never waits for the view."""
        self._latest = (status, t_s, beliefs, out_dir)
        self._news.set()

    def _frames(self) -> None:
        while not self._stop.is_set():
            self._news.wait(FRAME_WALL_S)
            self._news.clear()
            latest = self._latest
            if latest is None:
                continue
            status, t_s, beliefs, out_dir = latest
            try:
                self.feed.add(status, t_s, beliefs, links=None if out_dir is None else Path(out_dir) / LINKS_DIR)
            except Exception as exc:  # a view of the run never stops the run
                self.error = f"{type(exc).__name__}: {exc}"
                return
            self._stop.wait(FRAME_WALL_S / 2)

    def close(self) -> None:
        """Tell pages the run is over, stop serving and free the port. A page that polled lately (it may be
        between two requests) gets up to CLOSE_GRACE_S to hear it; with none open, nothing waits."""
        self._stop.set()
        self._news.set()
        self._worker.join(timeout=5)
        self.feed.finish(self.feed.t[-1] if self.feed.t else None, "run over")
        if time.monotonic() - self._polled < LONG_POLL_S + CLOSE_GRACE_S:
            self._told_done.wait(CLOSE_GRACE_S)
        self.server.shutdown()
        self.server.server_close()
        self._thread.join(timeout=5)

    def _answer(self, h: http.server.BaseHTTPRequestHandler) -> None:
        url = urllib.parse.urlsplit(h.path)
        q = urllib.parse.parse_qs(url.query)
        if not secrets.compare_digest((q.get("token") or [""])[0].encode("utf-8"), self.token.encode("ascii")):
            self._send(h, 403, "text/plain", b"forbidden: the live view's URL carries its token\n")
            return
        if url.path == "/":
            self._send(h, 200, "text/html; charset=utf-8",
                       page(self.feed, f"/feed?token={self.token}").encode("utf-8"))
        elif url.path == "/feed":
            try:
                since = max(0, int((q.get("since") or ["0"])[0]))
            except ValueError:
                self._send(h, 400, "text/plain", b"since: an integer frame index\n")
                return
            self._polled = time.monotonic()
            answer = self.feed.delta(since, LONG_POLL_S)
            self._send(h, 200, "application/json", json.dumps(answer, separators=(",", ":")).encode("utf-8"))
            if answer["done"]:
                self._told_done.set()
            self._polled = time.monotonic()
        else:
            self._send(h, 404, "text/plain", b"not found\n")

    @staticmethod
    def _send(h: http.server.BaseHTTPRequestHandler, code: int, kind: str, body: bytes) -> None:
        try:
            h.send_response(code)
            h.send_header("Content-Type", kind)
            h.send_header("Content-Length", str(len(body)))
            h.send_header("Cache-Control", "no-store")
            h.end_headers()
            h.wfile.write(body)
        except (BrokenPipeError, ConnectionResetError):
            pass  # the page went away: nothing in the run depends on it
