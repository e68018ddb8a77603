"""`flock-mav search`: the worst k-bounded SSYNC schedule for a figure, written as a replayable file.

Bounded exhaustive: every schedule of `--depth` rounds from the start of `--layout`/`--seed` (the
engine's own start for that seed), each round a non-empty subset of robots the k-bound allows,
every Move complete. The figure is a live robot's unchanged Looks (Algorithm 1's counter as one
observer sees another), and false suspicions are counted. The worst schedule is written as JSON
Lines (`flock-mav lcm --model ssync --replay FILE` with the same --algorithm, --n, --k, --seed and
--layout replays it), and the replay's own figure is printed beside the search's.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import numpy as np

from flock_mav.errors import ParameterError
from flock_mav.lcm.config import LAYOUTS, EngineConfig
from flock_mav.lcm.engine import run as run_engine
from flock_mav.lcm.layouts import make_layout
from flock_mav.search.exhaustive import schedule_of, search, unchanged_looks


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Options of `flock-mav search`."""
    p.add_argument("--algorithm", default="ft", help="an algorithm with memory (ft, fr, fr-mc)")
    p.add_argument("--n", type=int, default=3, help="robots (3-4 for an exhaustive search)")
    p.add_argument("--k", type=int, default=1, help="k of the k-bounded scheduler")
    p.add_argument("--depth", type=int, default=6, help="rounds")
    p.add_argument("--seed", type=int, default=0, help="the start: the engine's layout for this seed")
    p.add_argument("--layout", default="random", choices=LAYOUTS)
    p.add_argument("--max-nodes", type=int, default=200_000, help="stop (not exhaustive) after this many states")
    p.add_argument("--out", metavar="FILE", help="write the worst schedule here (JSON Lines)")
    p.add_argument("--json", action="store_true", help="print the result as JSON")


def engine_start(layout: str, n: int, seed: int) -> np.ndarray:
    """The start the engine draws for (layout, n, seed): its layout stream is the third spawn."""
    return make_layout(layout, n, 1.0, np.random.default_rng(np.random.SeedSequence(seed).spawn(4)[2]))


def run(args: argparse.Namespace) -> int:
    """Search, replay the worst schedule in the engine, print both figures (exit 0)."""
    if not 3 <= args.n <= 8 or args.depth < 1 or args.max_nodes < 1:
        raise ParameterError("--n/--depth/--max-nodes", "need 3 <= n <= 8, depth >= 1, max-nodes >= 1",
                             (args.n, args.depth, args.max_nodes))
    start = engine_start(args.layout, args.n, args.seed)
    res = search(args.algorithm, start, args.k, args.depth, max_nodes=args.max_nodes)
    schedule = schedule_of(res.worst_rounds)
    replayed = None
    if schedule:
        cfg = EngineConfig(algorithm=args.algorithm, n=args.n, model="ssync", k=args.k, seed=args.seed,
                           layout=args.layout, activations=len(schedule) // 2, schedule=tuple(schedule))
        out = run_engine(cfg)
        replayed = unchanged_looks(out.events, args.n)
    figures = {**dataclasses.asdict(res), "replayed_unchanged_looks": replayed,
               "algorithm": args.algorithm, "n": args.n, "k": args.k, "seed": args.seed, "layout": args.layout}
    if args.out:
        head = {"search": {key: figures[key] for key in ("algorithm", "n", "k", "seed", "layout", "depth",
                                                          "worst_unchanged_looks")}}
        Path(args.out).write_text("\n".join([json.dumps(head), *(json.dumps(e.to_dict()) for e in schedule)]) + "\n")
    if args.json:
        print(json.dumps(figures, default=list))
    else:
        scope = "exhaustive" if res.exhaustive else f"stopped at {res.nodes} states (not exhaustive)"
        print(f"{args.algorithm}, n = {args.n}, SSYNC k = {args.k}, {args.depth} rounds, full Moves: {scope}; "
              f"{res.nodes} states, {res.pruned} met again")
        print(f"worst unchanged Looks of a live robot: {res.worst_unchanged_looks} (replayed in the engine: "
              f"{replayed}); false suspicions: {res.false_suspicions}; worst rounds: {res.worst_rounds}")
    return 0
