"""`flock-mav dialect [--install | --uninstall]`: let pymavlink's tools read our logs (FLOCK_* decoded)."""

from __future__ import annotations

import argparse
from pathlib import Path

from flock_mav.protocol import dialect_install as di
from flock_mav.protocol.dialect import DIALECT_NAME


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Options of `flock-mav dialect`."""
    what = p.add_mutually_exclusive_group()
    what.add_argument("--install", action="store_true",
                      help=f"write the dialect into pymavlink's dialects (then: mavlogdump.py --dialect {DIALECT_NAME} "
                      "world.tlog, or MAVLINK_DIALECT=flockmav for every tool)")
    what.add_argument("--uninstall", action="store_true", help="remove what --install wrote")
    p.add_argument("--dialects-dir", type=Path, metavar="DIR",
                   help="a pymavlink `dialects` directory (default: the installed pymavlink's)")


def run(args: argparse.Namespace) -> int:
    """Install, uninstall or report; exit 0 (1 if asked for the state and it is not installed)."""
    target = args.dialects_dir or di.pymavlink_dialects()
    if args.install:
        for f in di.install(target):
            print(f"wrote {f}")
        print(f"pymavlink's tools now read our logs: mavlogdump.py --dialect {DIALECT_NAME} RUN/world.tlog, "
              f"or export MAVLINK_DIALECT={DIALECT_NAME} (docs/interop.md)")
        return 0
    if args.uninstall:
        removed = di.uninstall(target)
        print("\n".join(f"removed {f}" for f in removed) or "nothing to remove")
        return 0
    ok = di.is_current(target)
    print(f"dialect {DIALECT_NAME} in {target}: " + ("installed, current" if ok else
          "not installed or out of date (flock-mav dialect --install)"))
    return 0 if ok else 1
