"""Figures of telemetry-perception runs, from their run folders (`flock-mav run ... --out DIR`).

    python benchmarks/telemetry_runs.py RUN_DIR [RUN_DIR ...]

Per run: false suspicions, the worst detection in observer Looks against the bound, re-forming
times, collisions, closest approach; and what the agents' Looks saw (their JSON Lines logs): how
long Looks waited for news, the age of the fixes used (seconds from arrival to the Look, and the
vehicle's time at the Look minus the fix's time_boot_ms: one sim clock in SITL), silent entries.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np


def run_figures(out: Path) -> dict[str, object]:
    """One run folder's figures."""
    s = json.loads((out / "summary.json").read_text())
    fig = s["figures"]
    crit = s["criteria"]
    det = crit.get("detection_within_bound", {}).get("value")
    form = crit.get("formation", {}).get("value", {})
    looks = [json.loads(line) for f in sorted((out / "agents").glob("*.jsonl"))
             for line in f.read_text().splitlines() if '"event": "look"' in line]
    waited = np.array([r["waited_s"] for r in looks])
    ages = np.array([r["age_s_max"] for r in looks if r["age_s_max"] is not None])
    lags = np.array([r["lag_ms_max"] for r in looks if r["lag_ms_max"] is not None])
    return {
        "run": out.name, "ok": s["ok"], "false_suspicions": fig.get("false_suspicions"),
        "detection": det, "reform": form.get("reform_after_crash") if isinstance(form, dict) else form,
        "collisions": fig.get("collisions"), "min_separation_m": fig.get("min_separation_m"),
        "assumed_k": fig.get("assumed_k"), "realized_k_review": fig.get("realized_k_review"),
        "look_rate_violations": fig.get("look_rate_violations"),
        "looks": len(looks), "wait_s_median": _q(waited, 50), "wait_s_p99": _q(waited, 99),
        "wait_s_max": _q(waited, 100), "fix_age_s_median": _q(ages, 50), "fix_age_s_p99": _q(ages, 99),
        "fix_age_s_max": _q(ages, 100), "fix_lag_ms_median": _q(lags, 50), "fix_lag_ms_p99": _q(lags, 99),
        "fix_lag_ms_max": _q(lags, 100), "looks_with_silent": int(sum(1 for r in looks if r["silent"])),
    }


def _q(x: np.ndarray, p: float) -> float | None:
    return None if not len(x) else round(float(np.percentile(x, p)), 3)


def main(argv: list[str]) -> int:
    """Print each run's figures as one JSON line."""
    for d in argv:
        print(json.dumps(run_figures(Path(d))))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
