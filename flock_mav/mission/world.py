"""A mission's world, as the simulator's world file wants it (sim_vehicle/README.md).

Mission files speak the thesis frame (metres east, north of the origin); world files speak NED
(north, east). The conversion is flock_mav.protocol.frames', the layouts are the engine's.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from flock_mav.mission.spec import Mission
from flock_mav.obstacles import ConvexPolygon, Disc
from flock_mav.protocol.frames import thesis_to_ned
from flock_mav.protocol.geodesy import GeoPoint, TangentPlane


def start_positions(m: Mission) -> np.ndarray:
    """(n, 2) start (= home) of each vehicle, thesis frame (east, north) about the mission origin."""
    return m.vehicles.positions()


def path_latlon(m: Mission) -> list[tuple[float, float]]:
    """The leader path's waypoints as (lat, lon): every agent converts them into its own frame."""
    if not m.leader.waypoints:
        return []
    plane = TangentPlane(GeoPoint(m.origin.lat_deg, m.origin.lon_deg, m.origin.alt_m))
    ned = thesis_to_ned(np.asarray(m.leader.waypoints, dtype=np.float64))
    lat, lon, _ = plane.to_global(ned[:, 0], ned[:, 1], 0.0)
    return list(zip(np.atleast_1d(lat).tolist(), np.atleast_1d(lon).tolist(), strict=True))


def obstacles_latlon(m: Mission) -> list[dict[str, Any]]:
    """The mission's obstacles as a map in latitude/longitude, for agents with telemetry perception
    (each places it in its own frame, as it does the leader path)."""
    plane = TangentPlane(GeoPoint(m.origin.lat_deg, m.origin.lon_deg, m.origin.alt_m))

    def latlon(xy: Any) -> list[float]:
        n, e = thesis_to_ned(np.asarray(xy, dtype=np.float64))
        lat, lon, _ = plane.to_global(float(n), float(e), 0.0)
        return [lat, lon]

    out: list[dict[str, Any]] = []
    for ob in m.obstacles:
        if isinstance(ob, Disc):
            lat, lon = latlon(ob.center)
            out.append({"type": "disc", "lat_deg": lat, "lon_deg": lon, "radius_m": ob.radius_m})
        elif isinstance(ob, ConvexPolygon):
            out.append({"type": "polygon", "vertices_latlon": [latlon(v) for v in ob.vertices]})
    return out


def world_document(m: Mission, seed: int | None = None) -> dict[str, Any]:
    """The world file's content for mission `m`."""
    starts = thesis_to_ned(start_positions(m))
    obstacles: list[dict[str, Any]] = []
    for ob in m.obstacles:
        if isinstance(ob, Disc):
            n, e = thesis_to_ned(np.asarray(ob.center, dtype=np.float64))
            obstacles.append({"kind": "disc", "north_m": float(n), "east_m": float(e), "radius_m": ob.radius_m})
        elif isinstance(ob, ConvexPolygon):
            ne = thesis_to_ned(np.asarray(ob.vertices, dtype=np.float64))
            obstacles.append({"kind": "polygon", "vertices_ne_m": ne.tolist()})
    s = m.schedule
    doc: dict[str, Any] = {
        "seed": s.seed if seed is None else seed,
        "origin": {"lat_deg": m.origin.lat_deg, "lon_deg": m.origin.lon_deg, "alt_m": m.origin.alt_m},
        "vehicles": {"count": m.vehicles.count, "positions_ne_m": starts.tolist(), "start": "ground",
                     "altitude_m": m.vehicles.altitude_m},
        "schedule": {"model": s.kind, "k": s.k, "rate_hz": s.rate_hz, "rate_spread": s.rate_spread,
                     "jitter": s.jitter, "arrive_share": s.arrive_share},
        "sensing": {"noise_m": m.sensing.noise_m,
                    "range_m": "inf" if m.sensing.range_m is None else m.sensing.range_m},
        "obstacles": obstacles,
    }
    p = m.perception
    if p.telemetry:
        doc["perception"] = {"source": p.source, "look": p.look, "rate_hz": p.rate_hz, "latency_ms": p.latency_ms,
                             "loss": p.loss, "range_m": "inf" if p.range_m is None else p.range_m,
                             "dialect": p.dialect}
    if m.autopilot_params:
        doc["params"] = dict(m.autopilot_params)
    return doc


def write_toml(doc: dict[str, Any], path: Path) -> None:
    """Write a small TOML document (tables, arrays of tables, numbers, strings, lists)."""
    lines: list[str] = []
    scalars = {k: v for k, v in doc.items() if not isinstance(v, dict) and not _is_table_array(v)}
    lines.extend(f"{k} = {_value(v)}" for k, v in scalars.items())
    for k, v in doc.items():
        if isinstance(v, dict):
            lines.append(f"\n[{k}]")
            lines.extend(f"{kk} = {_value(vv)}" for kk, vv in v.items())
        elif _is_table_array(v):
            for item in v:
                lines.append(f"\n[[{k}]]")
                lines.extend(f"{kk} = {_value(vv)}" for kk, vv in item.items())
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def _is_table_array(v: Any) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "inf" if math.isinf(v) else repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")
