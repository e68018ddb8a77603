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
from pathlib import Path
from typing import Any

import numpy as np

from flock_mav.algorithms.base import params_from_mapping
from flock_mav.algorithms.ft.formation import formation_targets
from flock_mav.errors import ParameterError
from flock_mav.lcm.config import LAYOUTS
from flock_mav.lcm.layouts import make_layout
from flock_mav.schedule import MODELS
from flock_mav.search import replay as rp
from flock_mav.search.baseline import random_sweep
from flock_mav.search.exhaustive import SearchResult, search
from flock_mav.search.figures import CRASH_FIGURES, FIGURES
from flock_mav.search.guided import beam_search
from flock_mav.search.model import Spec, told_params

FORMED = "formed"
"""A start already in F_T's formation (its polygon of edge d_m, leader at the origin)."""
FRAME_OFFSET_M = 100.0
"""The engine's default frame spread (EngineConfig.frame_offset_m)."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Options of `flock-mav search`."""
    p.add_argument("--algorithm", default="ft", help="an algorithm (ft, fr, fr-mc, ...)")
    p.add_argument("--model", default="ssync", choices=MODELS)
    p.add_argument("--figure", default="unchanged", choices=FIGURES)
    p.add_argument("--n", type=int, default=3, help="robots (3-4 for an exhaustive search)")
    p.add_argument("--k", type=int, default=1, help="k of the k-bounded scheduler (told to the robots)")
    p.add_argument("--depth", type=int, default=6, help="decisions: rounds (fsync, ssync) or events (async)")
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
    """The start the engine draws for (layout, n, seed) (its layout stream is the third spawn), or
    F_T's formation for `formed`."""
    if layout == FORMED:
        return formation_targets(np.zeros(2), n, d_m)
    return make_layout(layout, n, 1.0, np.random.default_rng(np.random.SeedSequence(seed).spawn(4)[2]))


def engine_offsets(n: int, seed: int, spread_m: float = FRAME_OFFSET_M) -> np.ndarray:
    """The robots' frame offsets the engine draws for this seed (its frame stream is the second spawn)."""
    return np.random.default_rng(np.random.SeedSequence(seed).spawn(4)[1]).uniform(-spread_m, spread_m, size=(n, 2))


def _params(args: argparse.Namespace) -> tuple[Any, dict[str, str]]:
    kv: dict[str, str] = {}
    for item in args.param:
        key, sep, value = item.partition("=")
        if not sep:
            raise ParameterError("--param", "use KEY=VALUE", item)
        kv[key] = value
    from flock_mav import algorithms

    base = told_params(args.algorithm, args.k, args.model)
    if kv:
        fields = {f: getattr(base, f) for f in base.__dataclass_fields__}
        base = params_from_mapping(algorithms.get(args.algorithm).Params, {**fields, **kv}, where="--param")
    return base, kv


def spec_from_args(args: argparse.Namespace) -> tuple[Spec, dict[str, str]]:
    """The searched model from the options."""
    if not 3 <= args.n <= 8 or args.depth < 1 or args.max_nodes < 1:
        raise ParameterError("--n/--depth/--max-nodes", "need 3 <= n <= 8, depth >= 1, max-nodes >= 1",
                             (args.n, args.depth, args.max_nodes))
    try:
        durations = tuple(int(x) for x in str(args.durations).split(","))
    except ValueError:
        raise ParameterError("--durations", "a comma list of ticks", args.durations) from None
    params, given = _params(args)
    crashes = 1 if args.figure in CRASH_FIGURES else 0
    start = engine_start(args.layout, args.n, args.seed, float(getattr(params, "d_m", 1.0)))
    spec = Spec(args.algorithm, params, args.model, args.k, start, engine_offsets(args.n, args.seed),
                stops=args.stops, durations=durations, crashes=crashes, crash_robots=tuple(args.crash_robot))
    return spec, given


def run(args: argparse.Namespace) -> int:
    """Search (or replay a file), replay the worst schedule in the engine, print both figures.

    Exit 0; 1 when the engine's replay gives another figure than the search (a model mismatch)."""
    if args.replay:
        return _replay_file(args)
    for option, path in (("--out", args.out), ("--out-false", args.out_false)):
        if path and not Path(path).resolve().parent.is_dir():  # said now, not after the search
            raise ParameterError(option, "its folder does not exist", path)
    spec, given = spec_from_args(args)
    if args.method == "exhaustive":
        res = search(spec, args.figure, args.depth, max_nodes=args.max_nodes)
    else:
        res = beam_search(spec, args.figure, args.depth, args.width, args.restarts, args.search_seed, args.max_nodes)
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
        if args.out:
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
              f"(false suspicions {tracker.false_suspicions}, realized k {summary['realized_k']})")
        if out["lcm_command"]:
            print(f"also: {out['lcm_command']}")
    return 0 if out["replay_matches"] else 1


def _same(a: float | int, b: float | int) -> bool:
    return abs(float(a) - float(b)) <= 1e-9 * max(1.0, abs(float(b)))


def _plain(x: Any) -> Any:
    if isinstance(x, np.generic):
        return x.item()
    return str(x)


def _text(out: dict[str, Any], res: SearchResult) -> str:
    scope = "exhaustive" if res.exhaustive else "not exhaustive"
    lines = [f"{out['algorithm']}, {out['model'].upper()}, n = {out['n']}, k = {out['k']}, seed {out['seed']} "
             f"({out['layout']}), depth {res.depth}: {res.method}, {scope}; {res.nodes} states, {res.pruned} met again",
             f"worst {res.figure}: {res.worst} (replayed in the engine: {out.get('replayed')}, realized k "
             f"{out.get('replayed_realized_k')}); false suspicions: {res.false_suspicions}"]
    if res.figure == "latency":
        lines.append(f"most Computes of an observer since the crash without suspecting it: {res.undetected}")
    if res.first_false_suspicion is not None:
        lines.append(f"first false suspicion (observer, its Look, suspected): "
                     f"{res.first_false_suspicion.tracker.first_false}")
    if "random" in out:
        r = out["random"]
        lines.append(f"random sweep: {r['runs']} seeded engine runs of {r['looks']} Looks: worst {res.figure} "
                     f"{r['worst']}, {r['reached']} reached the search's worst; false suspicions "
                     f"{r['false_suspicions']}")
    lines.append(f"worst schedule's decisions: {out['worst_choices']}")
    lines += [f"note: {n}" for n in res.notes]
    if out.get("out"):
        lines.append(f"written to {out['out']}" + (f"; replay: {out['lcm_command']}" if out.get("lcm_command") else
                                                    f"; replay: flock-mav search --replay {out['out']}"))
    return "\n".join(lines)
