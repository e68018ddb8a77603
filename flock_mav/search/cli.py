"""`flock-mav search`: the worst k-bounded schedule for a figure, written as a replayable file.

Models: fsync (one schedule, or 2^n per round with --stops), ssync (rounds of robot subsets the
k-bound allows) and async (Look, Compute end/Move start as separate decisions; Moves lasting
--durations ticks, seen mid-move; --stops: a Move may stop after delta). Figures: --figure unchanged,
latency, d-distance, closest, reform (flock_mav/search/figures.py); latency and reform let the
search crash one robot (--crash-robot to fix which). Methods: exhaustive (every schedule of up to
--depth decisions, state hashing) or beam (guided: --width, --restarts, --search-seed; a lower
bound). The worst schedule is replayed in the engine and its figure printed beside the search's;
--out writes it (JSON Lines, `flock-mav lcm --replay` reads it); --replay FILE replays such a file;
--random N compares with N seeded random engine schedules of as many Looks (flock_mav/search/baseline.py).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from flock_mav.algorithms.base import key_values, params_from_mapping
from flock_mav.algorithms.ft.formation import formation_targets
from flock_mav.errors import ParameterError
from flock_mav.lcm.config import LAYOUTS, EngineConfig
from flock_mav.lcm.engine import frame_offsets, seeded_streams
from flock_mav.lcm.layouts import make_layout
from flock_mav.schedule import MODELS
from flock_mav.search import replay as rp
from flock_mav.search.baseline import random_sweep
from flock_mav.search.exhaustive import SearchResult, search
from flock_mav.search.figures import CRASH_FIGURES, FIGURES
from flock_mav.search.guided import beam_search
from flock_mav.search.model import DELTA, FULL, Spec, told_params

FORMED = "formed"
"""A start already in F_T's formation (its polygon of edge d_m, leader at the origin)."""
FRAME_OFFSET_M: float = EngineConfig.__dataclass_fields__["frame_offset_m"].default
"""The engine's default frame spread (EngineConfig.frame_offset_m)."""
SPACING_M: float = EngineConfig.__dataclass_fields__["spacing_m"].default
"""The engine's default layout spacing (EngineConfig.spacing_m)."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Options of `flock-mav search`."""
    p.epilog = ("latency and reform crash a robot: they need --n 4 or more. An exhaustive search visits 800-5,000 "
                "states a second, and each decision more multiplies them: --depth 6 at n = 3-4 takes "
                "seconds to minutes (SSYNC latency at --n 4 --k 2 meets the default --max-nodes, about 100 s); "
                "--max-nodes stops it short (then not exhaustive); progress goes to stderr. "
                "Exit 0 (also when nothing moves the figure within the depth, e.g. no crash detected: said, "
                "and --out writes nothing), 1 when the engine's replay disagrees, 2 for a bad option.")
    p.add_argument("--algorithm", default="ft", help="an algorithm (ft, fr, fr-mc, ...)")
    p.add_argument("--model", default="ssync", choices=MODELS)
    p.add_argument("--figure", default="unchanged", choices=FIGURES)
    p.add_argument("--n", type=int, default=3, help="robots (3-4 for an exhaustive search)")
    p.add_argument("--k", type=int, default=1, help="k of the k-bounded scheduler (told to the robots)")
    p.add_argument("--depth", type=int, default=6,
                   help="decisions: rounds (fsync, ssync) or events (async); 6-8 is affordable at n = 3-4")
    p.add_argument("--seed", type=int, default=0, help="the engine's seed: its start and frames")
    p.add_argument("--layout", default="random", choices=(*LAYOUTS, FORMED))
    p.add_argument("--stops", action="store_true", help="also search Moves stopped after delta (Assumption 1)")
    p.add_argument("--durations", default="0,2", help="async: Move lengths in ticks to search (comma list)")
    p.add_argument("--crash-robot", type=int, action="append", default=[], metavar="R",
                   help="latency/reform: only this robot may crash (repeatable; default any)")
    p.add_argument("--param", action="append", default=[], metavar="KEY=VALUE", help="algorithm parameter")
    p.add_argument("--method", default="exhaustive", choices=("exhaustive", "beam"))
    p.add_argument("--width", type=int, default=64, help="beam: states kept per level")
    p.add_argument("--restarts", type=int, default=4, help="beam: restarts (the later ones partly random)")
    p.add_argument("--search-seed", type=int, default=0, help="beam: seed of its random draws")
    p.add_argument("--max-nodes", type=int, default=200_000, help="stop (not exhaustive) after this many states")
    p.add_argument("--random", type=int, default=0, metavar="N",
                   help="also run N seeded random engine schedules with as many Looks as a searched one can have "
                        "(at least the worst one's); print their worst")
    p.add_argument("--out", metavar="FILE", help="write the worst schedule here (JSON Lines)")
    p.add_argument("--out-false", metavar="FILE", help="write the first schedule with a false suspicion here")
    p.add_argument("--replay", metavar="FILE", help="replay a schedule file written by --out and print its figure")
    p.add_argument("--json", action="store_true", help="print the result as JSON")


def engine_start(layout: str, n: int, seed: int, d_m: float = 1.0) -> np.ndarray:
    """The start the engine draws for (layout, n, seed), or F_T's formation for `formed`."""
    if layout == FORMED:
        return formation_targets(np.zeros(2), n, d_m)
    return make_layout(layout, n, SPACING_M, seeded_streams(seed)[2])


def engine_offsets(n: int, seed: int, spread_m: float = FRAME_OFFSET_M) -> np.ndarray:
    """The robots' frame offsets the engine draws for this seed."""
    return frame_offsets(seeded_streams(seed)[1], n, spread_m)


def _params(args: argparse.Namespace) -> tuple[Any, dict[str, str]]:
    kv = key_values(args.param)
    from flock_mav import algorithms

    base = told_params(args.algorithm, args.k, args.model)
    if kv:
        fields = {f: getattr(base, f) for f in base.__dataclass_fields__}
        base = params_from_mapping(algorithms.get(args.algorithm).Params, {**fields, **kv}, where="--param")
    return base, kv


def spec_from_args(args: argparse.Namespace) -> tuple[Spec, dict[str, str]]:
    """The searched model from the options."""
    if not 3 <= args.n <= 8:
        raise ParameterError("--n", "need 3 <= n <= 8", args.n)
    if args.figure in CRASH_FIGURES and args.n < 4:
        raise ParameterError("--n", f"--figure {args.figure} crashes a robot, and F_T tolerates at most n - 3 "
                             "crashes: use --n 4 or more", args.n)
    for option, value, least in (("--depth", args.depth, 1), ("--k", args.k, 1), ("--max-nodes", args.max_nodes, 1),
                                 ("--width", args.width, 1), ("--restarts", args.restarts, 1),
                                 ("--seed", args.seed, 0), ("--search-seed", args.search_seed, 0),
                                 ("--random", args.random, 0)):
        if value < least:
            raise ParameterError(option, f"must be >= {least}", value)
    try:
        durations = tuple(int(x) for x in str(args.durations).split(","))
    except ValueError:
        raise ParameterError("--durations", "a comma list of ticks", args.durations) from None
    if min(durations) < 0:
        raise ParameterError("--durations", "each Move length must be >= 0 ticks", args.durations)
    for r in args.crash_robot:
        if not 0 <= r < args.n:
            raise ParameterError("--crash-robot", f"robots are 0..{args.n - 1}", r)
    params, given = _params(args)
    crashes = 1 if args.figure in CRASH_FIGURES else 0
    start = engine_start(args.layout, args.n, args.seed, float(getattr(params, "d_m", 1.0)))
    spec = Spec(args.algorithm, params, args.model, args.k, start, engine_offsets(args.n, args.seed),
                stops=args.stops, durations=durations, crashes=crashes, crash_robots=tuple(args.crash_robot))
    return spec, given


def run(args: argparse.Namespace) -> int:
    """Search (or replay a file), replay the worst schedule in the engine, print both figures.

    Exit 0 (also when no schedule within the depth moves the figure above 0, e.g. no crash detected:
    said in the output, and --out writes nothing); 1 when the engine's replay gives another figure than
    the search (a model mismatch); 2 for bad options."""
    if args.replay:
        return _replay_file(args)
    for option, path in (("--out", args.out), ("--out-false", args.out_false)):
        if path and not Path(path).resolve().parent.is_dir():  # said now, not after the search
            raise ParameterError(option, "its folder does not exist", path)
    spec, given = spec_from_args(args)
    progress = Progress(args.max_nodes)
    if args.method == "exhaustive":
        res = search(spec, args.figure, args.depth, max_nodes=args.max_nodes, progress=progress)
    else:
        res = beam_search(spec, args.figure, args.depth, args.width, args.restarts, args.search_seed, args.max_nodes,
                          progress=progress)
    progress.done(res.nodes)
    meta = _meta(args, spec, res, given)
    out: dict[str, Any] = {**res.describe(), **{key: meta[key] for key in ("algorithm", "model", "n", "k", "seed",
                                                                            "layout")}}
    state = res.worst_state
    same = True
    if state is not None:
        head = rp.header(state, meta)["search"]
        tracker, result = rp.replay(rp.engine_config(head, spec.params, list(state.events), state.crash_faults),
                                    args.figure)
        summary = result.summary
        out["replayed"] = tracker.shown()
        out["replayed_realized_k"] = summary["realized_k"]
        out["replayed_false_suspicions"] = tracker.false_suspicions
        same = _same(out["replayed"], res.worst)
        out["replay_matches"] = same
        if args.random > 0:
            looks = max(sum(e.kind == "look" for e in state.events), sweep_looks(spec, args.depth))
            target = -float(res.worst) if args.figure == "closest" else float(res.worst)
            sweep = random_sweep(spec, args.figure, looks, args.random, target, args.search_seed,
                                 crash=args.figure in CRASH_FIGURES)
            out["random"] = dataclasses.asdict(sweep)
        if args.out and not state.choices:
            out["out_skipped"] = args.out
        elif args.out:
            rp.write(args.out, state, meta)
            out["out"] = args.out
            out["lcm_command"] = rp.lcm_command(head, args.out, given)
    first = res.first_false_suspicion
    if args.out_false and first is not None:
        rp.write(args.out_false, first, {**meta, "worst": first.tracker.shown()}, "--out-false")
        out["out_false"] = args.out_false
    if args.json:
        print(json.dumps(out, default=_plain))
    else:
        print(_text(out, res))
    return 0 if same else 1


def sweep_looks(spec: Spec, depth: int) -> int:
    """Looks a searched schedule of `depth` decisions can have: n a round (fsync, ssync); in async a
    Look and a Move per cycle, so (depth + n) / 2."""
    return depth * spec.n if spec.model != "async" else (depth + spec.n) // 2


def _meta(args: argparse.Namespace, spec: Spec, res: SearchResult, given: dict[str, str]) -> dict[str, Any]:
    return {"algorithm": args.algorithm, "model": args.model, "k": args.k, "n": args.n, "seed": args.seed,
            "layout": args.layout, "start": spec.start.tolist(), "frame_offset_m": FRAME_OFFSET_M,
            "delta_m": spec.delta_m, "params": rp.params_dict(spec.params), "param_options": given,
            "figure": args.figure, "worst": res.worst, "method": res.method, "exhaustive": res.exhaustive,
            "depth": args.depth, "stops": args.stops, "durations": list(spec.durations)}


def _replay_file(args: argparse.Namespace) -> int:
    head, events, crashes = rp.read(args.replay)
    if not head:
        raise ParameterError("--replay", "not a file written by `flock-mav search --out` (no search header)",
                             args.replay)
    from flock_mav import algorithms

    try:
        params = params_from_mapping(algorithms.get(head["algorithm"]).Params, head["params"], where="header.params")
        cfg = rp.engine_config(head, params, events, crashes)
        if head["figure"] not in FIGURES:
            raise ValueError(f"figure {head['figure']!r}")
        float(head["worst"])
    except ParameterError:
        raise
    except (KeyError, TypeError, ValueError) as exc:
        raise ParameterError("--replay", f"its search header lacks or garbles {exc}", args.replay) from None
    tracker, result = rp.replay(cfg, head["figure"])
    summary = result.summary
    out = {"figure": head["figure"], "recorded": head["worst"], "replayed": tracker.shown(),
           "replayed_false_suspicions": tracker.false_suspicions, "replayed_realized_k": summary["realized_k"],
           "replay_matches": _same(tracker.shown(), head["worst"]),
           "lcm_command": rp.lcm_command(head, args.replay, head.get("param_options", {}))}
    if args.json:
        print(json.dumps(out, default=_plain))
    else:
        print(f"{head['figure']}: recorded {head['worst']}, replayed in the engine {out['replayed']} "
              f"(false suspicions {tracker.false_suspicions}, {_realized(summary['realized_k'])})")
        if out["lcm_command"]:
            print(f"also: {out['lcm_command']}")
    return 0 if out["replay_matches"] else 1


def _same(a: float | int, b: float | int) -> bool:
    return abs(float(a) - float(b)) <= 1e-9 * max(1.0, abs(float(b)))


def _plain(x: Any) -> Any:
    if isinstance(x, np.generic):
        return x.item()
    return str(x)


def describe_choice(c: tuple[Any, ...] | list[Any]) -> str:
    """One scheduler decision in words: "look 2", "move 2 (full, 2 ticks)", "round 0,1", "crash 3"."""
    kind = c[0]
    if kind in {"look", "crash"}:
        return f"{kind} {c[1]}"
    if kind == "move":
        return f"move {c[1]} ({_how(c[2])}, {c[3]} tick{'' if c[3] == 1 else 's'})"
    if kind == "round":
        robots = ",".join(str(r) for r in c[1])
        hows = [_how(f) for f in c[2]]
        return f"round {robots}" + ("" if all(h == "full" for h in hows) else f" ({', '.join(hows)})")
    return str(kind)


def _how(f: float) -> str:
    return "full" if f == FULL else "stopped at delta" if f == DELTA else f"{f:g}"


def _realized(rk: Any) -> str:
    if rk == 0:
        return "realized k 0: no robot Looked between two Looks of another"
    return f"realized k {rk}"


def _text(out: dict[str, Any], res: SearchResult) -> str:
    if res.method == "exhaustive":
        scope = ("exhaustive: every schedule" if res.exhaustive
                 else "exhaustive search stopped at --max-nodes: NOT every schedule")
    else:
        scope = f"{res.method}: a lower bound"
    lines = [f"{out['algorithm']}, {out['model'].upper()}, n = {out['n']}, k = {out['k']}, seed {out['seed']} "
             f"({out['layout']}), depth {res.depth}: {scope}; {res.nodes} states, {res.pruned} met again"]
    empty = not out["worst_choices"]
    if res.figure == "latency" and res.worst == 0:
        lines.append(f"no crash is detected within {res.depth} decisions: no latency to report (search deeper); "
                     f"most Computes of an observer since the crash without suspecting it: {res.undetected}")
    elif res.figure == "reform" and res.worst == 0:
        lines.append(f"no schedule of {res.depth} decisions keeps a robot out of formation after a crash: "
                     f"worst reform 0")
    else:
        lines.append(f"worst {res.figure}: {res.worst} (replayed in the engine: {out.get('replayed')}, "
                     f"{_realized(out.get('replayed_realized_k'))})")
        if res.figure == "latency":
            lines.append(f"most Computes of an observer since the crash without suspecting it: {res.undetected}")
    lines.append(f"false suspicions: {res.false_suspicions}")
    if res.first_false_suspicion is not None:
        lines.append(f"first false suspicion (observer, its Look, suspected): "
                     f"{res.first_false_suspicion.tracker.first_false}")
    if "random" in out:
        r = out["random"]
        lines.append(f"random sweep: {r['runs']} seeded engine runs of {r['looks']} Looks: worst {res.figure} "
                     f"{r['worst']}, {r['reached']} reached the search's worst; false suspicions "
                     f"{r['false_suspicions']}")
    if empty:
        lines.append("worst schedule: none (no decision makes the figure worse than the start)")
    else:
        lines.append("worst schedule's decisions: " + "; ".join(describe_choice(c) for c in out["worst_choices"]))
    lines += [f"note: {n}" for n in res.notes]
    if out.get("out_skipped"):
        lines.append(f"nothing written to {out['out_skipped']}: the worst schedule is empty")
    if out.get("out"):
        lines.append(f"written to {out['out']}" + (f"; replay: {out['lcm_command']}" if out.get("lcm_command") else
                                                    f"; replay: flock-mav search --replay {out['out']}"))
    return "\n".join(lines)


class Progress:
    """Prints the states visited and their rate on stderr, at most once a second (after the first second)."""

    def __init__(self, max_nodes: int, every_s: float = 1.0) -> None:
        self.max_nodes, self.every_s = max_nodes, every_s
        self.t0 = self.last = time.monotonic()
        self.shown = False

    def __call__(self, nodes: int) -> None:
        """Called by the search every PROGRESS_EVERY states."""
        now = time.monotonic()
        if now - self.last < self.every_s:
            return
        self.last, self.shown = now, True
        rate = nodes / max(now - self.t0, 1e-9)
        print(f"search: {nodes} states ({rate:.0f}/s, {now - self.t0:.0f} s; stops at --max-nodes "
              f"{self.max_nodes})", file=sys.stderr, flush=True)

    def done(self, nodes: int) -> None:
        """The search ended: its last line, if any was shown."""
        if self.shown:
            now = time.monotonic()
            print(f"search: done, {nodes} states in {now - self.t0:.0f} s", file=sys.stderr, flush=True)
