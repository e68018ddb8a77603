"""Where to attach to a running mission: the lines `flock-mav run` prints once the simulator is up."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from flock_mav.protocol.identity import MAVSDK_GCS_SYSID
from flock_mav.protocol.ports import GCS_PORT


def attach_lines(ready: dict[str, Any], out_dir: Path) -> list[str]:
    """The ports of a run (from its ready.json, docs/ready-file.md) and how a ground station can watch it."""
    vehicles = ready.get("vehicles") or []
    bind = ready.get("bind", "127.0.0.1")
    sysids = [int(v["sysid"]) for v in vehicles]
    lines = [f"simulator up: {len(vehicles)} vehicles, sysids {_span(sysids)} (index i is sysid i + 1); "
             f"ports in {out_dir / 'ready.json'}"]
    shown = vehicles[:4]
    lines += [f"  sysid {v['sysid']} (index {v['index']}): ground udp {bind}:{v['ground_port']} (paired with the "
              f"runner's MAVSDK), companion udp {bind}:{v['companion_port']} (its agent)" for v in shown]
    if len(vehicles) > len(shown):
        lines.append(f"  ... {len(vehicles) - len(shown)} more in ready.json")
    outs = ready.get("outs") or []
    if outs:
        lines += [f"ground station: every vehicle streamed to udp {o['host']}:{o['port']} (e.g. `mavproxy.py "
                  f"--master udpin:0.0.0.0:{o['port']}`; QGroundControl listens on {GCS_PORT}); commands are taken "
                  f"only from sysid {MAVSDK_GCS_SYSID} (SYSID_ENFORCE; others get DENIED)" for o in outs]
    else:
        lines.append(f"ground station: none attached; to watch the swarm, run with --gcs udp:127.0.0.1:{GCS_PORT} "
                     f"and listen there (`mavproxy.py --master udpin:0.0.0.0:{GCS_PORT}`)")
    lines.append(f"control interface tcp 127.0.0.1:{ready.get('control_port')} (token in {out_dir / 'control.token'})")
    return lines


def _span(sysids: list[int]) -> str:
    if not sysids:
        return "-"
    if sysids == list(range(sysids[0], sysids[0] + len(sysids))):
        return f"{sysids[0]}-{sysids[-1]}" if len(sysids) > 1 else str(sysids[0])
    return ", ".join(map(str, sysids))
