"""How fast a long, large run's HTML report opens in headless Chromium, and how big it is.

Flies a 10-minute, 20-vehicle mission (`missions/adaptive-obstacles.toml`, Algorithm 13 past three
obstacles, with `duration_s` raised to `--sim-s` and a crash added so the replay has one) through
`flock-mav run` at `--speedup`, reviews it with `flock-mav review RUN --html`, then opens the report
in headless Chromium `--repeat` times. Prints the review time, the report's size (the replay's data
part of it), and per opening: the page's own clock from navigation to its load event and to the
replay's first frame drawn, and the whole Chromium process (start, load, DOM dump, exit) beside the
same for an empty page. Target: the report opens in under 3 s.

    python benchmarks/report_open.py [--sim-s 600] [--speedup 10] [--run DIR] [--repeat 3] [--keep DIR]

`--run DIR` reviews an existing run folder instead of flying one.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path

from flock_mav.sweep.toml_write import dumps

ROOT = Path(__file__).resolve().parent.parent
MISSION = ROOT / "missions" / "adaptive-obstacles.toml"
BIN = Path(sys.executable).parent


def _chromium() -> str:
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        sys.exit("no chromium on PATH (Debian: apt-get install chromium)")
    return exe


def _open(url: str, profile: Path) -> tuple[float, str]:
    """Wall seconds of one headless Chromium run that loads `url` and dumps its DOM; the DOM."""
    args = [_chromium(), "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
            "--disable-background-networking", "--disable-component-update", "--disable-sync", "--hide-scrollbars",
            f"--user-data-dir={profile}", "--window-size=1400,900", "--dump-dom", url]
    home = profile.with_name(profile.name + "-home")  # its crash reports and caches too, not the user's HOME
    env = {**os.environ, "HOME": str(home), "XDG_CONFIG_HOME": str(home / ".config"),
           "XDG_CACHE_HOME": str(home / ".cache")}
    t0 = time.monotonic()
    p = subprocess.run(args, capture_output=True, text=True, timeout=120, check=True, env=env)
    return time.monotonic() - t0, p.stdout


def _fly(folder: Path, sim_s: float, speedup: str) -> Path:
    doc = tomllib.loads(MISSION.read_text())
    doc["duration_s"] = sim_s
    doc["schedule"]["speedup"] = float(speedup) if speedup != "max" else "max"
    doc.setdefault("faults", []).append({"kind": "crash", "vehicle": 3, "at_s": round(sim_s / 3, 1)})
    mission = folder / "report-open.toml"
    mission.write_text(dumps(doc))
    run = folder / "run"
    t0 = time.monotonic()
    p = subprocess.run([str(BIN / "flock-mav"), "run", str(mission), "--out", str(run)], capture_output=True,
                       text=True, check=False)
    print(f"flown: {sim_s:g} s, {doc['vehicles']['count']} vehicles, {time.monotonic() - t0:.1f} s wall "
          f"(exit {p.returncode})")
    if not (run / "summary.json").exists():
        sys.exit(p.stdout[-3000:] + p.stderr[-3000:])
    return run


def main() -> None:
    """Fly (or take) the run, review it, open the report and print the figures."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sim-s", type=float, default=600.0)
    ap.add_argument("--speedup", default="10")
    ap.add_argument("--run", type=Path, help="an existing run folder to review")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--keep", type=Path, help="keep the run folder and the report here")
    a = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="report-open-"))
    try:
        work = a.keep or tmp
        work.mkdir(parents=True, exist_ok=True)
        run = a.run or _fly(work, a.sim_s, a.speedup)
        report = work / "report.html"
        t0 = time.monotonic()
        subprocess.run([str(BIN / "flock-mav"), "review", str(run), "--html", str(report)], capture_output=True,
                       check=True)
        review_s = time.monotonic() - t0
        text = report.read_text()
        data = re.search(r"class='replay-data'>(.*?)</script>", text, re.S)
        caption = re.search(r"class='replay-caption'>([^<]*)<", text)
        print(f"review --html: {review_s:.1f} s; report {len(text.encode()) / 1e6:.2f} MB, of which replay data "
              f"{len(data.group(1).encode()) / 1e6 if data else 0:.2f} MB ({caption.group(1) if caption else '-'})")
        empty = work / "empty.html"
        empty.write_text("<!DOCTYPE html><html><body></body></html>")
        loads, draws, procs, bases = [], [], [], []
        for i in range(a.repeat):
            wall, dom = _open(report.resolve().as_uri(), tmp / f"profile{i}")
            base, _ = _open(empty.resolve().as_uri(), tmp / f"profile-empty{i}")
            load = re.search(r'data-load-ms="(\d+)"', dom)
            draw = re.search(r'data-first-draw-ms="(\d+)"', dom)
            loads.append(int(load.group(1)) / 1000 if load else float("nan"))
            draws.append(int(draw.group(1)) / 1000 if draw else float("nan"))
            procs.append(wall)
            bases.append(base)
            print(f"  open {i + 1}: load event {loads[-1]:.2f} s, replay drawn {draws[-1]:.2f} s (page clock); "
                  f"chromium process {wall:.2f} s, empty page {base:.2f} s")
        print(f"report opens in {statistics.median(loads):.2f} s (median load event), replay drawn at "
              f"{statistics.median(draws):.2f} s; whole chromium run {statistics.median(procs):.2f} s against "
              f"{statistics.median(bases):.2f} s for an empty page; target < 3 s: "
              f"{'met' if max(loads + draws) < 3 else 'NOT met'}")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
