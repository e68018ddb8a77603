"""`flock-mav` command line: wires subcommands, holds no logic of its own."""

from __future__ import annotations

import argparse
import functools
import importlib
import sys
from collections.abc import Sequence
from typing import Any, TextIO

from flock_mav import __version__
from flock_mav.errors import FlockMavError
from flock_mav.lifeline import GRACE_S, watch_parent
from flock_mav.protocol.ports import GCS_PORT

# subcommand -> (module, one-line help). Each module has add_arguments(parser) and run(args) -> int.
_COMMANDS: dict[str, tuple[str, str]] = {
    "lcm": ("flock_mav.lcm.cli", "run an algorithm in the Look-Compute-Move engine"),
    "demo": ("flock_mav.demo", "the main job: the best shipped run, with a summary"),
    "agent": ("flock_mav.agent.cli", "one onboard flocking agent for one vehicle (MAVLink companion link)"),
    "run": ("flock_mav.mission.run_cmd", "fly a mission in SITL: simulator, agents, MAVSDK ground station"),
    "check": ("flock_mav.mission.check", "validate mission files (nothing is started)"),
    "stabilization-table": ("flock_mav.lcm.stabilization", "thesis ch. 6: self-stabilization, model x algorithm"),
    "search": ("flock_mav.search.cli", "worst k-bounded schedule for a figure (exhaustive or beam search, replayable)"),
    "rotation-table": ("flock_mav.lcm.rotation_table", "thesis ch. 5: F_R's claims over seeded runs, per model"),
    "flocking-table": ("flock_mav.lcm.flocking_summary", "chapter 7 scenarios: algorithm x metric table over seeds"),
    "review": ("flock_mav.review.cli", "metrics, plots and a report from MAVLink logs or engine traces"),
    "sweep": ("flock_mav.sweep.cli", "many runs over parameters and seeds (process pool or Ray); `sweep report DIR`"),
    "dialect": ("flock_mav.dialect_cmd", "let pymavlink's tools (mavlogdump.py, mavloss.py ...) decode our logs"),
}


DESCRIPTION = ("Fault-tolerant flocking for drone swarms over MAVLink: fly a swarm of simulated ArduCopters "
               "with one onboard agent each, watch it in your ground station, and review its logs.")
EPILOG = f"""examples:
  flock-mav demo                                          the shipped crash mission, with its summary
  flock-mav check missions/*.toml                         validate mission files
  flock-mav run missions/ft-async-crash.toml --out runs/ft1
  flock-mav run MISSION --gcs udp:127.0.0.1:{GCS_PORT}         ...and watch it in QGroundControl or
                                                          `mavproxy.py --master udpin:0.0.0.0:{GCS_PORT}`
  flock-mav review runs/ft1 --html report.html            metrics and a report from the run's logs
  flock-mav dialect --install                             let pymavlink's tools (mavlogdump.py ...) read our logs
  sim-vehicle --count 3 --out udp:127.0.0.1:{GCS_PORT}           the simulator alone (vehicle i: sysid i + 1)

`flock-mav COMMAND --help` gives each command's options; README.md walks through them."""


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The parser; imports the module of `only` (of every subcommand when None, of none when "")."""
    parser = argparse.ArgumentParser(prog="flock-mav", description=DESCRIPTION, epilog=EPILOG,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"flock-mav {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, (module, help_text) in _COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        if only is None or name == only:
            mod = importlib.import_module(module)
            mod.add_arguments(p)
            p.set_defaults(_run=mod.run)
    return parser


@functools.cache
def _guarded_stream_class() -> type:
    """StatusStream (the sweeps' rule, imported here so that --help stays instant) that also passes
    fileno, encoding, buffer ... through to the real stream."""
    from flock_mav.sweep.progress import StatusStream

    class GuardedStream(StatusStream):
        def __getattr__(self, name: str) -> Any:
            return getattr(self.stream, name)

    return GuardedStream


def guard_output() -> None:
    """The one place for the rule "stdout (or stderr) went away" (`| head`, `| tee` then Ctrl-C): from the
    first failed write on, output goes nowhere and the command goes on to its normal end and exit code."""
    cls = _guarded_stream_class()
    for name in ("stdout", "stderr"):
        stream: TextIO | None = getattr(sys, name)
        if stream is not None and not isinstance(stream, cls):
            setattr(sys, name, cls(stream))


ORPHANED_RUN_GRACE_S = 120.0
"""How long `flock-mav run` whose parent died may take to review its flight and write its summary."""


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the `flock-mav` script; returns the process exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    command = next((a for a in argv if not a.startswith("-")), None)
    # Started by a runner, a sweep or a benchmark: end with it. An orphaned run stops its processes
    # at once, then gets time to review its logs and write its summary.
    watch_parent(ORPHANED_RUN_GRACE_S if command == "run" else GRACE_S)
    prog = f"flock-mav {command}" if command in _COMMANDS else "flock-mav"
    try:  # building the parser imports the subcommand's module (seconds): a Ctrl-C there is one line too
        # no command (--help, --version, a typo): import no subcommand's module, so the answer is instant
        args = build_parser(command if command in _COMMANDS else "").parse_args(argv)
        guard_output()
        return int(args._run(args) or 0)
    except FlockMavError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
