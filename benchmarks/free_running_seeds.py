"""The free-running mission over seeds: false suspicions, realized k against the formula, detection.

Flies `missions/free-running.toml` (or --mission) once per seed through `flock-mav run` (simulator,
agents, MAVSDK) with `[schedule] seed` replaced, then prints per seed: the k the rates imply
(ceil(T_max / T_min)), the realized k over the whole run and without each robot's first interval,
the start spread (first to last robot's first Look), the measured Look intervals, the longest
Look-to-move time (the reaction), the false suspicions, and the crash's worst detection against its
bound in Looks (2k + 1) and in time ((2k + 1) T_max).

    python benchmarks/free_running_seeds.py [--seeds 1,2,3,4,5] [--mission PATH] [--set k=2]
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import tempfile
from pathlib import Path

from flock_mav.mission import load_mission

ROOT = Path(__file__).resolve().parent.parent


def fly(mission: Path, seed: int, extra: dict[str, str], folder: Path) -> dict:
    """One run with [schedule] seed (and `extra` [schedule] fields) replaced; returns its figures."""
    text = mission.read_text()
    text = re.sub(r"(?m)^seed = \d+$", f"seed = {seed}", text, count=1)
    for key, value in extra.items():
        text = re.sub(rf"(?m)^{key} = .*$\n?", "", text)
        text = text.replace("[schedule]\n", f"[schedule]\n{key} = {value}\n", 1)
    path = folder / f"seed{seed}.toml"
    path.write_text(text)
    m = load_mission(path)
    out = folder / f"run{seed}"
    p = subprocess.run([sys.executable, "-m", "flock_mav", "run", str(path), "--out", str(out)],
                       capture_output=True, text=True, check=False, timeout=600)
    summary = json.loads((out / "summary.json").read_text())
    run = json.loads((out / "metrics.json").read_text())["runs"][0]
    det, sch = run["detection"], run["schedule"]
    t_min, t_max = m.schedule.look_intervals_s()
    worst = max(det["detections"], key=lambda d: d["activations"] or 0, default=None)
    slowest = max(det["detections"], key=lambda d: d["detection_time"] or 0, default=None)
    return {
        "seed": seed, "exit": p.returncode, "k": m.schedule.k, "k_formula": m.schedule.free_k(),
        "threshold": det["suspicion_threshold"], "realized_k": sch["realized_k"],
        "realized_k_after_start": sch.get("realized_k_after_start"), "start_spread_s": sch.get("start_spread"),
        "look_interval_s": (sch.get("look_interval_min"), sch.get("look_interval_max")),
        "t_bounds_s": (t_min, t_max), "reaction_max_s": sch.get("snapshot_age_max"),
        "false_suspicions": det["mistakes_total"], "mistakes": det["mistakes"],
        "detected_by": sum(1 for d in det["detections"] if d["status"] == "detected"),
        "observers": len(det["detections"]),
        "worst_looks": None if worst is None else worst["activations"], "bound_looks": det["bound_activations"],
        "worst_detection_s": None if slowest is None else slowest["detection_time"],
        "bound_s": det["bound_activations"] * t_max, "all_within_bound": det["all_within_bound"],
        "formation_error_final_m": summary["figures"].get("formation_error_final_m"),
        "reform_s": [c.get("reform_time") for c in run["formation"].get("reform_after_crash") or []],
        "collisions": summary["figures"].get("collisions"),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="1,2,3,4,5")
    ap.add_argument("--mission", type=Path, default=ROOT / "missions/free-running.toml")
    ap.add_argument("--set", action="append", default=[], help="a [schedule] field, e.g. k=2 (repeatable)")
    ap.add_argument("--keep", type=Path, default=None, help="keep the run folders here")
    args = ap.parse_args()
    extra = dict(s.split("=", 1) for s in args.set)
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.keep or Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        for seed in (int(s) for s in args.seeds.split(",")):
            r = fly(args.mission, seed, extra, folder)
            lo, hi = r["look_interval_s"]
            print(f"seed {r['seed']}: exit {r['exit']}, k {r['k']} (formula {r['k_formula']}, threshold "
                  f"{r['threshold']}), realized k {r['realized_k']} ({r['realized_k_after_start']} without "
                  f"first intervals), start spread {r['start_spread_s']:.2f} s, Look intervals {lo:.3f}-{hi:.3f} s "
                  f"(bounds {r['t_bounds_s'][0]:.3f}-{r['t_bounds_s'][1]:.3f}), reaction max "
                  f"{r['reaction_max_s']:.3f} s, false suspicions {r['false_suspicions']}, crash detected by "
                  f"{r['detected_by']}/{r['observers']}, worst {r['worst_looks']} Looks (bound {r['bound_looks']}) "
                  f"and {r['worst_detection_s']:.2f} s (bound {r['bound_s']:.2f} s), formation error final "
                  f"{r['formation_error_final_m']:.2f} m, re-formed after the crash {r['reform_s']} s, "
                  f"collisions {r['collisions']}", flush=True)
            for mk in r["mistakes"]:
                print(f"    false suspicion: observer {mk['observer']} suspected {mk['suspect']} "
                      f"{mk['t_start']:.2f}-{mk['t_end']:.2f} s", flush=True)


if __name__ == "__main__":
    main()
