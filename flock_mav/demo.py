"""`flock-mav demo` / `make demo`: the main job, a shipped SITL mission flown end to end.

Mission `ft-async-crash`: seven simulated ArduCopters (one pymunk world, MAVLink over UDP), one
F_T agent process each under a k-bounded ASYNC schedule, a MAVSDK ground station; a follower
crashes, then the leader; the rest re-form and go on. Prints the progress and the summary.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from flock_mav.errors import FlockMavError
from flock_mav.mission.run_cmd import fly_and_finish, print_summary

DEMO_MISSION = "ft-async-crash.toml"


def mission_path(name: str = DEMO_MISSION) -> Path:
    """A shipped mission file, from the source tree's missions/ (the demo runs from a checkout)."""
    path = Path(__file__).resolve().parent.parent / "missions" / name
    if not path.exists():
        raise FlockMavError(f"{path}: the demo mission is not there; run the demo from a flock-mav checkout")
    return path


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Options of `flock-mav demo`."""
    p.add_argument("--out", default="runs/demo", help="run folder (default runs/demo; the previous demo run in it is "
                                                      "replaced)")


def run(args: argparse.Namespace) -> int:
    """Fly the demo mission, review it, print the summary; exit 0 when its criteria hold."""
    path = mission_path()
    print(f"flock-mav demo: mission {path.name} in SITL (simulator, 7 agent processes, MAVSDK)\n", flush=True)
    doc, state = fly_and_finish(path, args.out, progress=lambda s: print(s, flush=True), overwrite=True)
    print()
    print_summary(doc)
    print(f"\nrun folder: {state.out_dir}  (flock-mav review {state.out_dir} --html report.html)", file=sys.stderr)
    return 0 if doc["ok"] else 1
