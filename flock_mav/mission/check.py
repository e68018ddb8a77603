"""`flock-mav check MISSION...`: validate mission files only; nothing is started."""

from __future__ import annotations

import argparse
import sys

from flock_mav.mission.spec import MissionError, load_mission


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Options of `flock-mav check`."""
    p.add_argument("missions", nargs="+", metavar="MISSION", help="mission TOML files")


def run(args: argparse.Namespace) -> int:
    """One line per file, `ok` on stdout or its error on stderr; exit code 2 if any file is invalid."""
    bad = 0
    for path in args.missions:
        try:
            m = load_mission(path)
        except MissionError as exc:
            bad += 1
            print(f"flock-mav check: error: {exc}", file=sys.stderr, flush=True)
            continue
        faults = ", ".join(f"{f.kind}@{f.at_s:g}s" for f in m.faults) or "no faults"
        print(f"{path}: ok: {m.name}: {m.vehicles.count} vehicles, {m.algorithm} under {m.schedule.kind}"
              f"{' k=' + str(m.schedule.k) if m.schedule.kind in ('ssync', 'async') else ''}, "
              f"{m.duration_s:g} s, {faults}", flush=True)
    if bad and len(args.missions) > 1:
        print(f"flock-mav check: {bad} of {len(args.missions)} files invalid", file=sys.stderr)
    return 2 if bad else 0
