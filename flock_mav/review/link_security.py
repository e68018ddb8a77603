"""Review's view of link security: signed and unsigned frames in a link's log, and what the run refused.

A tlog holds what passed a link (frames a vehicle sent, and those it took in): each frame's signed
flag is counted here. What was refused never reaches a tlog; the run's own counts (the simulator's
link-security counters and refused control requests, in summary.json's final status) are read back.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from flock_mav.protocol.codec import INCOMPAT_SIGNED

INCOMPAT_BEFORE_PAYLOAD = 8
"""In a MAVLink 2 frame the incompatibility flags are 8 bytes before the payload."""


def signed_mask(data: bytes, payload_at: np.ndarray, version: np.ndarray) -> np.ndarray:
    """Per record of a tlog scan: whether its frame is a signed MAVLink 2 frame."""
    raw = np.frombuffer(data, dtype=np.uint8)
    out = np.zeros(len(payload_at), dtype=bool)
    v2 = version == 2
    if v2.any():
        out[v2] = (raw[payload_at[v2] - INCOMPAT_BEFORE_PAYLOAD] & INCOMPAT_SIGNED).astype(bool)
    return out


def run_refusals(run_summary: dict[str, Any] | None) -> dict[str, Any] | None:
    """What a run's simulator refused, from its summary.json (None for logs without one)."""
    final = (run_summary or {}).get("final_status") or {}
    counts = final.get("link_security")
    if not isinstance(counts, dict):
        return None
    refused = counts.get("refused") or {}
    return {"refused_total": int(sum(refused.values())), "refused": refused,
            "noise_datagrams": counts.get("noise", 0), "commands_denied": counts.get("denied_commands", 0),
            "signed_in": counts.get("signed_in", 0), "unsigned_in": counts.get("unsigned_in", 0),
            "control_requests_refused": final.get("control_refused", 0)}
