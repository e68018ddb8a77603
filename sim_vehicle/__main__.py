"""`sim-vehicle` (also `python -m sim_vehicle`): run N simulated ArduCopters in one pymunk world."""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from flock_mav import __version__
from flock_mav.errors import FlockMavError, ParameterError
from flock_mav.lifeline import watch_parent
from flock_mav.protocol.ports import DEFAULT_BASE_PORT, GCS_PORT, LOCALHOST, control_port
from sim_vehicle.config import (
    LOOK_TRIGGERS,
    PERCEPTION_SOURCES,
    SCHEDULES,
    Security,
    SimConfig,
    is_loopback,
    load_world,
    world_from_mapping,
)
from sim_vehicle.param_file import load_parm, merged


def _speedup(text: str) -> float:
    if text.lower() in ("max", "inf"):
        return math.inf
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number or 'max': {text!r}") from None
    if not value > 0:
        raise argparse.ArgumentTypeError("must be > 0")
    return value


def _out(text: str) -> tuple[str, int]:
    from sim_vehicle.gcs_out import parse_out

    try:
        return parse_out(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def build_parser() -> argparse.ArgumentParser:
    """The command line."""
    p = argparse.ArgumentParser(
        prog="sim-vehicle",
        description="N simulated ArduCopters in one pymunk world, each a MAVLink autopilot on UDP. "
        "Vehicle i has sysid i+1, a ground link on P+10i and a companion link on P+10i+1 "
        f"(P = {DEFAULT_BASE_PORT}, as ArduPilot SITL); the control interface (JSON lines over TCP) is on P+2. "
        f"A ground station on {GCS_PORT} sees the whole fleet with --out udp:127.0.0.1:{GCS_PORT}.",
    )
    p.add_argument("--version", action="version", version=f"sim-vehicle (flock-mav) {__version__}")
    p.add_argument("--count", "-n", type=int, help="number of vehicles (default 1, or the world file's)")
    p.add_argument(
        "--base-port",
        type=int,
        default=None,
        help=f"P (default {DEFAULT_BASE_PORT}); 0 lets the OS choose every port (see --ready-file)",
    )
    clock = p.add_mutually_exclusive_group()
    clock.add_argument("--speedup", type=_speedup, help="sim seconds per wall second, or 'max' (default 1)")
    clock.add_argument(
        "--lockstep",
        action="store_true",
        help="the clock waits for each activation's answer (as fast as possible otherwise)",
    )
    p.add_argument("--lockstep-speedup", type=_speedup, help="with --lockstep: a speed cap (default max)")
    p.add_argument("--world", type=Path, help="world file (TOML; see sim_vehicle/README.md)")
    p.add_argument("--defaults", type=Path, action="append", default=[], metavar="FILE",
                   help="ArduPilot .parm parameter file (NAME VALUE per line, # comments) applied to every "
                   "vehicle at start, after the world's [params]; repeatable")
    p.add_argument("--seed", type=int, help="seed of every random draw (default 0)")
    p.add_argument("--schedule", choices=SCHEDULES, help="activation schedule (default free)")
    p.add_argument("--k", type=int, help="k of the async / ssync k-bounded schedule")
    p.add_argument("--rate", type=float, help="activation rate per vehicle, Hz")
    p.add_argument("--start", choices=("ground", "hover"), help="on the ground disarmed, or hovering in GUIDED")
    p.add_argument("--perception", choices=PERCEPTION_SOURCES,
                   help="sensor (FLOCK_SNAPSHOT) or telemetry (the swarm radio; see sim_vehicle/README.md)")
    p.add_argument("--look", choices=LOOK_TRIGGERS, help="with telemetry: FLOCK_LOOK from the schedule, or own-clock")
    p.add_argument("--no-dialect", action="store_true",
                   help="send no FLOCK_* message on any companion link (a stock autopilot's view)")
    p.add_argument("--bind", default=None, help=f"address to bind (default {LOCALHOST})")
    p.add_argument(
        "--out",
        action="append",
        type=_out,
        default=[],
        metavar="udp:HOST:PORT",
        help="stream every vehicle's ground link (each its own sysid) to this one address through one socket, "
        "and route the commands it sends back by target system, as MAVProxy --out does (repeatable; unsigned, "
        "pinned to that address: docs/security.md)",
    )
    p.add_argument("--tlog", type=Path, help="write the world's ground-truth tlog here")
    p.add_argument("--link-tlogs", type=Path, metavar="DIR", help="record every link to DIR/vehicleNNN-LINK.tlog")
    p.add_argument("--ready-file", type=Path, help="write the ports (JSON) here once listening")
    p.add_argument("--duration", type=float, help="stop after this many sim seconds")
    p.add_argument("--paused", action="store_true", help="start paused (resume through the control interface)")
    sec = p.add_argument_group("security (docs/security.md)")
    sec.add_argument("--signing-key", type=Path, metavar="FILE",
                     help="sign and verify every vehicle link with MAVLink 2 signing; FILE holds one passphrase "
                     "line (the key is its SHA-256, as MAVProxy's `signing setup PASSPHRASE`), mode 600; its "
                     "folder is the vehicles' storage (a key set by SETUP_SIGNING: signing-vehicleNNN.key)")
    sec.add_argument("--unsigned-ground", action="store_true",
                     help="with --signing-key: ground links stay unsigned (MAVSDK 4 cannot sign) but each is "
                     "pinned to the one station that paired first")
    sec.add_argument("--sysid-enforce", action="store_true",
                     help="SYSID_ENFORCE: take frames only from SYSID_MYGCS and the vehicle's own system id; "
                     "others' commands get MAV_RESULT_DENIED")
    sec.add_argument("--sysid-mygcs", type=int, default=255, metavar="SYSID",
                     help="SYSID_MYGCS: the ground station's system id (default 255; MAVSDK's is 245)")
    sec.add_argument("--control-token", type=Path, metavar="FILE",
                     help="every control request must carry the token in FILE (one line, mode 600)")
    sec.add_argument("--insecure", action="store_true",
                     help="allow a non-loopback --bind without --signing-key (anyone on that network can fly)")
    return p


def security_from_args(args: argparse.Namespace) -> Security:
    """The security flags, with the key and token read from their files (KeyFileError if they cannot be)."""
    from flock_mav.protocol.link_security import read_key, read_secret

    if args.unsigned_ground and args.signing_key is None:
        raise ParameterError("--unsigned-ground", "only means something with --signing-key")
    return Security(
        signing_key=read_key(args.signing_key) if args.signing_key is not None else None,
        unsigned_ground=args.unsigned_ground,
        sysid_enforce=args.sysid_enforce,
        sysid_mygcs=args.sysid_mygcs,
        control_token=read_secret(args.control_token, "control token") if args.control_token is not None else None,
        insecure=args.insecure,
        storage=args.signing_key.parent if args.signing_key is not None else None,  # the run folder
    )


def config_from_args(args: argparse.Namespace) -> SimConfig:
    """The run's config: world file (if any), then command-line flags."""
    overrides: dict[str, Any] = {
        "count": args.count,
        "seed": args.seed,
        "base_port": args.base_port,
        "bind": args.bind,
        "truth_tlog": args.tlog,
        "link_tlog_dir": args.link_tlogs,
        "ready_file": args.ready_file,
        "duration_s": args.duration,
        "outs": tuple(args.out) or None,
        "start": args.start,
        "security": security_from_args(args),
    }
    if args.lockstep:
        overrides["lockstep"] = True
        overrides["speedup"] = args.lockstep_speedup or math.inf
    elif args.speedup is not None:
        overrides["speedup"] = args.speedup
    if args.paused:
        overrides["start_paused"] = True
    schedule: dict[str, Any] = {}
    for key, value in (("model", args.schedule), ("k", args.k), ("rate_hz", args.rate)):
        if value is not None:
            schedule[key] = value
    cfg = load_world(args.world, **overrides) if args.world is not None else world_from_mapping({}, **overrides)
    from dataclasses import replace

    if schedule:
        cfg = replace(cfg, schedule=replace(cfg.schedule, **schedule))
    perception: dict[str, Any] = {k: v for k, v in (("source", args.perception), ("look", args.look)) if v}
    if args.no_dialect:
        perception["dialect"] = False
    if perception:
        cfg = replace(cfg, perception=replace(cfg.perception, **perception))
    if args.defaults:
        files = [load_parm(path) for path in args.defaults]
        for path, parm in zip(args.defaults, files, strict=True):
            for line, name in parm.skipped:
                print(f"sim-vehicle: {path}:{line}: {name} is read-only here, skipped", file=sys.stderr)
        cfg = replace(cfg, params=merged(cfg.params, *(parm.values for parm in files)))
    return cfg


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of `sim-vehicle`; returns the exit code."""
    watch_parent()
    args = build_parser().parse_args(argv)
    try:
        cfg = config_from_args(args)
    except FlockMavError as exc:
        print(f"sim-vehicle: error: {exc}", file=sys.stderr)
        return 2
    from sim_vehicle.sim import Simulation, write_ready_file

    sec = cfg.security
    if not is_loopback(cfg.bind) and (sec.signing_key is None or sec.unsigned_ground):
        what = "every link is unsigned" if sec.signing_key is None else "the ground links are unsigned"
        print(f"sim-vehicle: warning: bound to {cfg.bind} and {what}: anyone on that network who can send from "
              "(or forge) a paired station's address can fly the vehicles (docs/security.md)", file=sys.stderr)
    for host, port in cfg.outs:
        if sec.signing_key is not None:
            print(f"sim-vehicle: warning: --out udp:{host}:{port} is unsigned: whoever can send from (or forge) "
                  "that address can fly every vehicle (docs/security.md)", file=sys.stderr)

    try:
        sim = Simulation(cfg)
    except FlockMavError as exc:
        print(f"sim-vehicle: error: {exc}", file=sys.stderr)
        return 2

    def ready(info: dict[str, Any]) -> None:
        if cfg.ready_file is not None:
            write_ready_file(cfg.ready_file, info)
        shown = info["vehicles"][:8]
        for v in shown:
            print(
                f"sysid {v['sysid']} (index {v['index']}): ground udp {info['bind']}:{v['ground_port']}, "
                f"companion udp {info['bind']}:{v['companion_port']}"
            )
        if len(info["vehicles"]) > len(shown):
            print(f"... and {len(info['vehicles']) - len(shown)} more (ports every 10)")
        for out in info["outs"]:
            print(f"ground-station out: every vehicle to udp {out['host']}:{out['port']} (from udp "
                  f"{out['bind']}:{out['local_port']}; unsigned, pinned to that address)")
        speed = "lockstep" if cfg.lockstep else ("max" if math.isinf(cfg.speedup) else f"{cfg.speedup:g}x")
        expected = control_port(cfg.base_port) if cfg.base_port else info["control_port"]
        sec = cfg.security
        auth = "token required" if sec.control_token is not None else "unauthenticated: any local process may use it"
        links = ("signed" + (", ground links unsigned but pinned" if sec.unsigned_ground else "")
                 if sec.signing_key is not None else "unsigned")
        print(
            f"control interface tcp {LOCALHOST}:{expected} ({auth}); clock {speed}; schedule {cfg.schedule.model}; "
            f"links {links}; SYSID_ENFORCE {int(sec.sysid_enforce)} SYSID_MYGCS {sec.sysid_mygcs}",
            flush=True,
        )

    try:
        sim.run(on_ready=ready)
    finally:
        sim.close()
        print(sim.summary(), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
