"""Soak: the demo mission flown for one simulated hour at its own speed-up, memory and CPU sampled.

Flies `missions/ft-async-crash.toml` (7 vehicles, two crashes) with `duration_s` raised to `--sim-s`
(default 3600), through `flock-mav run` as a user would, and samples every process of the run
(simulator, agents, the runner with MAVSDK's in-process server) from /proc every `--every` wall
seconds. Prints the resident memory of each kind of process at the start of the flight, at its middle
and at its end, the growth per simulated hour, the CPU share, and how long the run folder's logs are.

    python benchmarks/soak.py [--sim-s 3600] [--every 10] [--keep DIR]
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path

from flock_mav.lifeline import Lifeline
from flock_mav.procfs import cmdline, cpu_s, descendants, rss_mb
from flock_mav.sweep.toml_write import dumps

ROOT = Path(__file__).resolve().parent.parent
MISSION = ROOT / "missions" / "ft-async-crash.toml"
KINDS = (("sim", re.compile(r"-m sim_vehicle\b")), ("agent", re.compile(r"-m flock_mav\.agent\b")))
"""The processes of a run below the runner (MAVSDK 4's server runs inside the runner, in-process)."""


def _kind(cmdline: str) -> str:
    return next((name for name, pattern in KINDS if pattern.search(cmdline)), "other")


def _sample(runner_pid: int) -> dict[int, tuple[str, float, float]]:
    """pid -> (kind, RSS MB, CPU s) for the runner and everything below it."""
    out = {}
    below = {pid: cmdline(pid) for pid, _ in descendants(runner_pid)}
    for pid, cmd in {runner_pid: "runner", **below}.items():
        try:
            out[pid] = ("runner" if pid == runner_pid else _kind(cmd), rss_mb(pid), cpu_s(pid))
        except (OSError, ValueError, IndexError):
            continue
    return out


def _by_kind(sample: dict[int, tuple[str, float, float]]) -> dict[str, list[float]]:
    kinds: dict[str, list[float]] = {}
    for kind, rss, _ in sample.values():
        kinds.setdefault(kind, []).append(rss)
    return kinds


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sim-s", type=float, default=3600.0, help="simulated seconds of flight (default 3600)")
    p.add_argument("--every", type=float, default=10.0, help="wall seconds between samples (default 10)")
    p.add_argument("--keep", type=Path, help="keep the run folder here (default: a temporary folder, removed)")
    args = p.parse_args()

    doc = tomllib.loads(MISSION.read_text())
    doc["duration_s"] = args.sim_s
    doc["criteria"]["formation_by_s"] = args.sim_s
    speedup = float(doc["schedule"]["speedup"])
    tmp = Path(tempfile.mkdtemp(prefix="flock-soak-"))
    out = args.keep or tmp / "run"
    mission = tmp / "soak.toml"
    mission.write_text(dumps(doc))
    line = Lifeline()
    cmd = [sys.executable, "-m", "flock_mav", "run", str(mission), "--out", str(out)]
    log = open(tmp / "runner.log", "w")  # noqa: SIM115
    runner = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                              pass_fds=line.pass_fds, env=line.env())
    print(f"soak: {MISSION.name}, {args.sim_s:g} sim s at {speedup:g}x (about {args.sim_s / speedup / 60:.0f} min "
          f"of flight), run folder {out}", flush=True)
    samples: list[tuple[float, dict[int, tuple[str, float, float]]]] = []
    flying_since: float | None = None
    try:
        while runner.poll() is None:
            time.sleep(args.every)
            flying = "handover to the agents" in (tmp / "runner.log").read_text(errors="replace")
            if not flying:
                continue
            if flying_since is None:
                flying_since = time.monotonic()
            s = _sample(runner.pid)
            if not any(k == "sim" for k, _, _ in s.values()):
                continue  # landing or shutting down
            samples.append((time.monotonic() - flying_since, s))
            kinds = _by_kind(s)
            print(f"  {samples[-1][0]:7.0f} s flying: sim {sum(kinds.get('sim', [0])):.1f} MB, agents "
                  f"{max(kinds.get('agent', [0])):.1f} MB max, runner {sum(kinds.get('runner', [0])):.1f} MB",
                  flush=True)
    except KeyboardInterrupt:
        runner.terminate()
    runner.wait()
    log.close()
    if len(samples) < 3:
        print((tmp / "runner.log").read_text()[-3000:])
        print("soak: too few samples taken while flying", file=sys.stderr)
        return 1
    _report(samples, speedup, out)
    summary = json.loads((out / "summary.json").read_text()) if (out / "summary.json").exists() else {}
    failed = [name for name, c in summary.get("criteria", {}).items() if not c.get("ok")]
    print(f"runner exit code {runner.returncode}; criteria failed: {', '.join(failed) or 'none'}")
    if args.keep is None:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


def _report(samples: list[tuple[float, dict[int, tuple[str, float, float]]]], speedup: float, out: Path) -> None:
    (t0, first), (_, middle), (t1, last) = samples[0], samples[len(samples) // 2], samples[-1]
    sim_hours = (t1 - t0) * speedup / 3600
    print(f"\nflight sampled over {t1 - t0:.0f} wall s = {(t1 - t0) * speedup:.0f} sim s ({len(samples)} samples)")
    print(f"{'process':<14} {'n':>3} {'RSS start':>10} {'middle':>8} {'end':>8} {'growth/sim h':>13} {'CPU':>7}")
    for kind in (*(name for name, _ in KINDS), "runner"):
        pids = [pid for pid, (k, _, _) in last.items() if k == kind and pid in first]
        if not pids:
            continue

        def mean_rss(s: dict[int, tuple[str, float, float]], pids: list[int] = pids) -> float:
            present = [s[p][1] for p in pids if p in s]
            return sum(present) / max(1, len(present))

        cpu = sum(last[p][2] - first[p][2] for p in pids) / len(pids) / (t1 - t0)
        growth = (mean_rss(last) - mean_rss(first)) / sim_hours if sim_hours > 0 else float("nan")
        print(f"{kind:<14} {len(pids):>3} {mean_rss(first):>8.1f}MB {mean_rss(middle):>6.1f}MB "
              f"{mean_rss(last):>6.1f}MB {growth:>+10.1f} MB {100 * cpu:>6.1f}%")
    sizes = sorted((f.stat().st_size, f.name) for f in out.rglob("*") if f.is_file())
    print(f"run folder: {sum(s for s, _ in sizes) / 1e6:.1f} MB in {len(sizes)} files; largest "
          + ", ".join(f"{n} {s / 1e6:.1f} MB" for s, n in sizes[-3:]))


if __name__ == "__main__":
    sys.exit(main())
