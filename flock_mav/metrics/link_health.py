"""MAVLink link health from one link's frames: messages by type, lost packets, heartbeat gaps.

Input: per-frame arrays of one link (a tlog) in arrival order: time (s), sender system and
component id, message id and sequence number. MAVLink gives every sender one sequence counter per
link (mod 256), so a jump of d > 1 between two consecutive frames of a sender means d - 1 frames
were lost on the way to the logger; d = 0 is a duplicate.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

HEARTBEAT_ID = 0
"""MAVLink's HEARTBEAT message id."""


@dataclass(frozen=True)
class SenderHealth:
    """One sender (sysid, compid) on one link."""

    sysid: int
    compid: int
    messages: int
    lost: int
    duplicates: int
    loss_ratio: float
    heartbeats: int
    heartbeat_period_s: float | None
    """Median interval between heartbeats."""
    heartbeat_max_gap_s: float | None
    heartbeat_max_gap_at_s: float | None
    """Time (s, log clock) of the heartbeat that ended the longest gap."""
    heartbeat_gaps_over: int
    """Intervals between heartbeats longer than the gap threshold."""
    first_s: float
    last_s: float
    sent_elsewhere: int = 0
    """Sequence gaps that are this sender's frames on its other links (one counter across them, as
    MAVSDK numbers every frame it sends whatever the connection): not lost; `lost` excludes them."""
    clock_speedup: float = 1.0
    """The sim seconds per wall second of a sender that heartbeats on the wall clock (a ground station):
    its heartbeat period and gaps here are in sim seconds, speedup times the wall's."""


def messages_by_type(msgid: np.ndarray, names: Mapping[int, str]) -> dict[str, int]:
    """Message counts by name (UNKNOWN_<id> for ids without a name), most frequent first."""
    ids, counts = np.unique(np.asarray(msgid, dtype=np.int64), return_counts=True)
    pairs = [(names.get(int(i), f"UNKNOWN_{int(i)}"), int(c)) for i, c in zip(ids, counts, strict=True)]
    return dict(sorted(pairs, key=lambda p: (-p[1], p[0])))


def sequence_gaps(seq: np.ndarray) -> tuple[int, int]:
    """(lost, duplicates) in one sender's sequence numbers, in arrival order."""
    s = np.asarray(seq, dtype=np.int64)
    if len(s) < 2:
        return 0, 0
    d = np.diff(s) % 256
    return int((d[d > 0] - 1).sum()), int((d == 0).sum())


def heartbeat_gaps(t_s: np.ndarray, gap_s: float) -> tuple[float | None, float | None, float | None, int]:
    """(median period, longest gap, time the longest gap ended, gaps longer than gap_s) of heartbeat times."""
    t = np.asarray(t_s, dtype=np.float64)
    if len(t) < 2:
        return None, None, None, 0
    d = np.diff(t)
    k = int(np.argmax(d))
    return float(np.median(d)), float(d[k]), float(t[k + 1]), int((d > gap_s).sum())


def sender_health(t_s: np.ndarray, sysid: np.ndarray, compid: np.ndarray, msgid: np.ndarray, seq: np.ndarray,
                  gap_s: float = 2.0) -> list[SenderHealth]:
    """Health of every sender on the link, ordered by (sysid, compid)."""
    t_s = np.asarray(t_s, dtype=np.float64)
    key = np.asarray(sysid, dtype=np.int64) * 256 + np.asarray(compid, dtype=np.int64)
    out: list[SenderHealth] = []
    for k in np.unique(key):
        sel = key == k
        lost, dup = sequence_gaps(np.asarray(seq)[sel])
        n = int(sel.sum())
        hb = t_s[sel & (np.asarray(msgid) == HEARTBEAT_ID)]
        period, gmax, gat, over = heartbeat_gaps(hb, gap_s)
        ts = t_s[sel]
        out.append(SenderHealth(int(k) // 256, int(k) % 256, n, lost, dup, lost / (lost + n), len(hb), period,
                                gmax, gat, over, float(ts[0]), float(ts[-1])))
    return out


def shared_counter_gaps(links: list[tuple[np.ndarray, np.ndarray]]) -> list[int] | None:
    """One sender seen on several links, as (times, sequence numbers) per link: the gaps on each link
    that are its frames on the other links, if it numbers them with one counter (None if it does not).

    Its frames on every link merged by time form one sequence when the counter is shared: the gaps
    left there are frames lost on the way (attributed to the link of the frame after the gap);
    a link's own gaps beyond those are frames sent elsewhere. With one counter per link, merging
    makes more gaps than the links have apart, and None says so.
    """
    if len(links) < 2:
        return None
    own = [sequence_gaps(seq)[0] for _, seq in links]
    t = np.concatenate([np.asarray(ts, dtype=np.float64) for ts, _ in links])
    seq = np.concatenate([np.asarray(q, dtype=np.int64) for _, q in links])
    which = np.concatenate([np.full(len(q), k) for k, (_, q) in enumerate(links)])
    order = np.lexsort((which, t))
    d = np.diff(seq[order]) % 256
    gap = np.where((d >= 1) & (d <= 128), d - 1, 0)  # d > 128: a frame logged a little out of order
    if int(gap.sum()) >= sum(own):
        return None
    genuine = np.bincount(which[order][1:], weights=gap, minlength=len(links))
    return [max(0, o - int(g)) for o, g in zip(own, genuine, strict=True)]
