"""`flock-mav agent` / `python -m flock_mav.agent`: one onboard flocking agent for one vehicle."""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import TYPE_CHECKING

from flock_mav import algorithms
from flock_mav.agent.neighbours import DEFAULT_SILENCE_S
from flock_mav.algorithms.base import key_values, params_from_mapping
from flock_mav.errors import ParameterError

if TYPE_CHECKING:
    from flock_mav.agent.core import AgentCore


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Options of `flock-mav agent`."""
    p.add_argument("--connect", required=True, help="pymavlink connection, e.g. udpout:127.0.0.1:5761")
    p.add_argument("--algorithm", required=True, help=f"one of: {', '.join(algorithms.names())}")
    p.add_argument("--param", action="append", default=[], metavar="KEY=VALUE", help="algorithm parameter")
    p.add_argument("--params-json", help="algorithm parameters as a JSON object (the mission runner uses this)")
    p.add_argument("--altitude", type=float, required=True, help="mission altitude, metres above home")
    p.add_argument("--path", default="", help="leader path waypoints 'lat,lon;lat,lon;...' (degrees)")
    p.add_argument("--sysid", type=int, help="the vehicle's system id (learned from its HEARTBEAT if not given)")
    p.add_argument("--perception", choices=("sensor", "telemetry"), default="sensor",
                   help="sensor: the simulator's FLOCK_SNAPSHOT (default); telemetry: neighbours' GLOBAL_POSITION_INT "
                   "heard on --swarm")
    p.add_argument("--swarm", help="with telemetry: pymavlink connection of the swarm channel, e.g. "
                   "udpin:0.0.0.0:14600 (a radio, a router's output) or udpout:127.0.0.1:PORT (the simulator's)")
    p.add_argument("--look", choices=("scheduler", "own-clock"), default="scheduler",
                   help="with telemetry: Look at the simulator's FLOCK_LOOK (default), or on the vehicle's clock")
    p.add_argument("--look-rate", type=float, default=0.0, help="own-clock Looks per second of vehicle time")
    p.add_argument("--look-jitter", type=float, default=0.0, help="own-clock: each period times 1 +- this share")
    p.add_argument("--silence", type=float, default=DEFAULT_SILENCE_S,
                   help="seconds without a fix after which a neighbour is silent (kept motionless at its last fix)")
    p.add_argument("--latency-ms", type=float, default=0.0,
                   help="the swarm channel's latency bound: a Look waits for fixes received this much after it began")
    p.add_argument("--forget-silent", action="store_true", help="drop silent neighbours instead of keeping them")
    p.add_argument("--range", type=float, default=math.inf, help="with telemetry: only neighbours within this (m)")
    p.add_argument("--seed", type=int, default=0, help="seed of the own-clock jitter")
    p.add_argument("--shared-origin", default="", metavar="LAT,LON,ALT",
                   help="with telemetry: every vehicle's LOCAL_NED origin, if they share one (then neighbours' "
                   "LOCAL_POSITION_NED are fixes too)")
    p.add_argument("--obstacles-json", default="[]", help="with telemetry: the obstacle map, a JSON list of "
                   '{"type": "disc", "lat_deg", "lon_deg", "radius_m"} or {"type": "polygon", "vertices_latlon"}')
    p.add_argument("--look-interval", default="", metavar="T_MIN,T_MAX,TOLERANCE",
                   help="seconds: the Look intervals this agent's k was derived from (free-running agents); each "
                   "Look outside [T_min - tolerance, T_max + tolerance] is logged as a warning")
    p.add_argument("--signing-key", metavar="FILE",
                   help="sign and verify the vehicle link (MAVLink 2 signing); FILE holds one passphrase line, "
                   "mode 600 (the key is its SHA-256, as MAVProxy's `signing setup`); needs udpout: or udpin:")
    p.add_argument("--log", help="append JSON Lines status records to this file")
    p.add_argument("--duration", type=float, help="stop after this many wall seconds")
    p.add_argument("--profile", metavar="FILE", help="write cProfile statistics of the run to FILE when the agent "
                   "stops (read with `python -m pstats FILE`)")


def parse_path(text: str) -> tuple[tuple[float, float], ...]:
    """'lat,lon;lat,lon' -> ((lat, lon), ...), ParameterError naming --path otherwise."""
    out = []
    for item in filter(None, (s.strip() for s in text.split(";"))):
        try:
            lat_s, lon_s = item.split(",")
            out.append((float(lat_s), float(lon_s)))
        except ValueError:
            raise ParameterError("--path", "use 'lat,lon;lat,lon;...' in degrees", item) from None
    return tuple(out)


def build_core(args: argparse.Namespace) -> AgentCore:
    """The agent's core from its options (all validation happens here, before any socket opens)."""
    from flock_mav.agent.core import AgentConfig, AgentCore

    alg = algorithms.get(args.algorithm)
    values: dict[str, object] = {}
    if args.params_json:
        try:
            values.update(json.loads(args.params_json))
        except json.JSONDecodeError as exc:
            raise ParameterError("--params-json", f"not valid JSON: {exc}") from None
    values.update(key_values(args.param))
    params = params_from_mapping(alg.Params, values, where="--param") if values else alg.Params()
    if not args.altitude > 0:
        raise ParameterError("--altitude", "must be > 0", args.altitude)
    telemetry = args.perception == "telemetry"
    if telemetry and not args.swarm:
        raise ParameterError("--swarm", "telemetry perception needs the swarm channel's connection string")
    if args.swarm and not telemetry:
        raise ParameterError("--swarm", "is for --perception telemetry")
    if telemetry and args.look == "own-clock" and not (math.isfinite(args.look_rate) and 0 < args.look_rate <= 100):
        raise ParameterError("--look-rate", "own-clock Looks need a rate within (0, 100] Hz", args.look_rate)
    if not (math.isfinite(args.look_jitter) and 0 <= args.look_jitter < 1):
        raise ParameterError("--look-jitter", "must be within [0, 1)", args.look_jitter)
    if not (math.isfinite(args.silence) and args.silence > 0):
        raise ParameterError("--silence", "must be a finite number of seconds > 0", args.silence)
    if not (math.isfinite(args.latency_ms) and 0 <= args.latency_ms <= 10_000):
        raise ParameterError("--latency-ms", "must be within [0, 10000] ms", args.latency_ms)
    if not args.range > 0:
        raise ParameterError("--range", "must be > 0 (inf: unlimited)", args.range)
    obstacles = _obstacles(args.obstacles_json)
    shared = None
    if args.shared_origin:
        from flock_mav.protocol.geodesy import GeoPoint

        try:
            lat, lon, alt = (float(v) for v in args.shared_origin.split(","))
            shared = GeoPoint(lat, lon, alt)
        except (ValueError, ParameterError):
            raise ParameterError("--shared-origin", "use LAT,LON,ALT (degrees, metres)", args.shared_origin) from None
    interval = _look_interval(args.look_interval)
    config = AgentConfig(altitude_m=args.altitude, path_latlon=parse_path(args.path), sysid=args.sysid,
                         perception=args.perception, look=args.look, look_rate_hz=args.look_rate,
                         look_jitter=args.look_jitter, silence_s=args.silence,
                         latency_s=args.latency_ms / 1000.0, keep_silent=not args.forget_silent,
                         range_m=args.range, seed=args.seed, obstacles_latlon=obstacles,
                         shared_origin=shared, look_interval_s=interval[:2] if interval else None,
                         look_tolerance_s=interval[2] if interval else 0.0)
    return AgentCore(alg, params, config)


def check_connection(option: str, text: str) -> None:
    """A connection string pymavlink would choke on (`bogus:xx`) is one ParameterError naming `option`:
    udpout/udpin go through parse_address; another with a colon must end in a port number."""
    from flock_mav.agent.companion_link import SCHEMES, parse_address

    if text.partition(":")[0] in SCHEMES:
        parse_address(text, option)
        return
    _, colon, port = text.rpartition(":")
    if colon and not (port.isdigit() and 0 < int(port) < 65536):
        ours = ", ".join(f"{s}:HOST:PORT" for s in SCHEMES)
        raise ParameterError(option, f"use {ours}, or a pymavlink connection such as tcp:HOST:PORT "
                             "(a port within 1..65535) or a serial device", text)


def _look_interval(text: str) -> tuple[float, float, float] | None:
    """--look-interval T_MIN,T_MAX,TOLERANCE, checked as the monitor checks it."""
    if not text:
        return None
    from flock_mav.schedule.rate_bound import LookRateMonitor

    try:
        t_min, t_max, tol = (float(v) for v in text.split(","))
        LookRateMonitor(t_min, t_max, tol)
    except (ValueError, ParameterError):
        raise ParameterError("--look-interval", "use T_MIN,T_MAX,TOLERANCE: seconds, 0 < T_MIN <= T_MAX, "
                             "0 <= TOLERANCE < T_MIN", text) from None
    return t_min, t_max, tol


def _obstacles(text: str) -> tuple[dict[str, object], ...]:
    """--obstacles-json as a tuple of obstacle tables, each checked by placing it about its own first point."""
    from flock_mav.agent.core import place_obstacle
    from flock_mav.protocol.geodesy import GeoPoint, TangentPlane

    try:
        items = json.loads(text)
        if not isinstance(items, list):
            raise TypeError("not a list")
        for o in items:
            first = o["vertices_latlon"][0] if o.get("type") == "polygon" else (o["lat_deg"], o["lon_deg"])
            place_obstacle(o, TangentPlane(GeoPoint(float(first[0]), float(first[1]), 0.0)))
    except (ValueError, TypeError, KeyError, IndexError, ParameterError) as exc:
        raise ParameterError("--obstacles-json", f"not an obstacle list: {exc}") from None
    return tuple(items)


def run(args: argparse.Namespace) -> int:
    """Run the agent until SIGTERM/SIGINT (or --duration); print a last status line."""
    from flock_mav.agent.shell import AgentProcess, status_line, write_line
    from flock_mav.protocol.link_security import read_key

    check_connection("--connect", args.connect)
    if args.swarm:
        check_connection("--swarm", args.swarm)
    core = build_core(args)
    key = read_key(args.signing_key) if args.signing_key else None
    agent = AgentProcess(core, args.connect, args.log, swarm=args.swarm, signing_key=key)
    # no vehicle may ever answer: say at once what it waits for, not only at the end
    print(f"flock-mav agent: on {args.connect}, waiting for the vehicle's heartbeat (SIGTERM or Ctrl-C stops it)",
          file=sys.stderr, flush=True)
    if args.profile:
        import cProfile

        profiler = cProfile.Profile()
        try:
            last = profiler.runcall(agent.run, args.duration)
        finally:
            profiler.dump_stats(args.profile)
    else:
        last = agent.run(args.duration)
    write_line(status_line(last))
    return 0
