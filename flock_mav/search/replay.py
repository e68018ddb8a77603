"""A found schedule as a file the engine replays, and the engine's replay of it measured again.

The file is JSON Lines: a header line {"search": {...}} (what was searched, the start, the crashes,
the figure found), then the schedule's decisions as `flock_mav.schedule.replay.load_schedule` reads
them ({"t", "kind", "robot", ...}; it skips the header). `flock-mav lcm --replay FILE` with the
header's algorithm, model, k, n, seed, layout, --param and --crash options replays it; `flock-mav
search --replay FILE` does all of that (also for the `formed` start, which `lcm` has no option for).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np

from flock_mav.atomic import write_text_atomic
from flock_mav.errors import ParameterError
from flock_mav.lcm.config import CrashFault, EngineConfig
from flock_mav.lcm.engine import RunResult
from flock_mav.lcm.engine import run as run_engine
from flock_mav.schedule.events import LOOK, ScheduleEvent
from flock_mav.search.figures import Tracker, from_trace
from flock_mav.search.model import State


def header(state: State, meta: dict[str, Any]) -> dict[str, Any]:
    """The file's first line: `meta` (algorithm, model, k, n, seed, layout, start, params, figure...)
    and the schedule's crashes."""
    return {"search": {**meta, "crashes": [{"robot": c.robot, "at_time": c.at_time} for c in state.crash_faults]}}


def write(path: str | Path, state: State, meta: dict[str, Any], option: str = "--out") -> None:
    """Write the schedule that led to `state`, atomically (ParameterError naming `option` if it cannot)."""
    lines = [json.dumps(header(state, meta)), *(json.dumps(e.to_dict()) for e in state.events)]
    try:
        write_text_atomic(path, "\n".join(lines) + "\n")
    except OSError as exc:
        raise ParameterError(option, f"cannot write it: {exc.strerror}", str(path)) from None


def read(path: str | Path) -> tuple[dict[str, Any], list[ScheduleEvent], tuple[CrashFault, ...]]:
    """The header, the decisions and the crashes of a schedule file (ParameterError for `--replay` if it
    cannot be read or is not such a file)."""
    head: dict[str, Any] = {}
    events: list[ScheduleEvent] = []
    try:
        text = Path(path).read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise ParameterError("--replay", f"cannot read it: {getattr(exc, 'strerror', None) or exc}",
                             str(path)) from None
    try:
        for line in text.splitlines():
            if not line.strip():
                continue
            d = json.loads(line)
            if "search" in d:
                head = d["search"]
            elif "kind" in d:
                events.append(ScheduleEvent.from_dict(d))
        crashes = tuple(CrashFault(int(c["robot"]), at_time=float(c["at_time"])) for c in head.get("crashes", []))
    except (ValueError, KeyError, TypeError, AttributeError) as exc:
        raise ParameterError("--replay", f"not a schedule file written by `flock-mav search --out` ({exc!r})",
                             str(path)) from None
    return head, events, crashes


def engine_config(head: dict[str, Any], params: Any, events: list[ScheduleEvent],
                  crashes: tuple[CrashFault, ...]) -> EngineConfig:
    """The engine run that replays the decisions from the header's start, frames and params."""
    return EngineConfig(algorithm=head["algorithm"], params=params, n=int(head["n"]), model=head["model"],
                        k=int(head["k"]), seed=int(head["seed"]), activations=sum(e.kind == LOOK for e in events),
                        schedule=tuple(events), start=np.asarray(head["start"], dtype=np.float64), crashes=crashes,
                        frame_offset_m=float(head["frame_offset_m"]), delta_m=float(head["delta_m"]))


def replay(cfg: EngineConfig, figure: str) -> tuple[Tracker, RunResult]:
    """Run the engine on the schedule and measure the figure from its trace."""
    out = run_engine(cfg)
    p = cfg.params
    tr = from_trace(figure, out.events, cfg.n, np.asarray(cfg.start), out.summary,
                    float(getattr(p, "d_m", 1.0)), float(getattr(p, "eps_r_m", 0.2)))
    return tr, out


def lcm_command(head: dict[str, Any], path: str, params_given: dict[str, Any]) -> str | None:
    """The `flock-mav lcm` command replaying the file (None for a start lcm cannot make)."""
    if head.get("layout") == "formed":
        return None
    parts = ["flock-mav lcm", f"--algorithm {head['algorithm']}", f"--model {head['model']}", f"--k {head['k']}",
             f"--n {head['n']}", f"--seed {head['seed']}", f"--layout {head['layout']}", f"--replay {path}"]
    parts += [f"--param {key}={value}" for key, value in params_given.items()]
    parts += [f"--crash {c['robot']}@t={c['at_time']!r}" for c in head.get("crashes", [])]
    return " ".join(parts)


def params_dict(params: Any) -> dict[str, Any]:
    """The params as plain values (for the header)."""
    return {f.name: getattr(params, f.name) for f in dataclasses.fields(params)}
