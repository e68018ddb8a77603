"""`flock-mav lcm`: run an algorithm in the Look-Compute-Move engine and print what happened."""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import json
from typing import Any

from flock_mav import algorithms
from flock_mav.algorithms.base import key_values, params_from_mapping
from flock_mav.errors import ParameterError
from flock_mav.lcm.config import LAYOUTS, CrashFault, EngineConfig
from flock_mav.lcm.engine import RunResult, SummaryHook
from flock_mav.lcm.engine import run as run_engine
from flock_mav.schedule import MODELS, load_schedule

# algorithm name -> "module:function(events, config) -> dict" adding the algorithm's own figures
ALGORITHM_SUMMARIES: dict[str, str] = dict.fromkeys(
    ("adaptive", "reynolds", "olfati-saber"), "flock_mav.lcm.flocking_summary:flocking_summary"
)
ALGORITHM_SUMMARIES.update(dict.fromkeys(("fr", "fr-mc"), "flock_mav.metrics.rotation:rotation_claims"))
ALGORITHM_SUMMARIES["ft"] = "flock_mav.metrics.ft_claims:claims"


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Options of `flock-mav lcm`."""
    p.add_argument("--algorithm", default="move-right", help=f"one of: {', '.join(algorithms.names())}")
    p.add_argument("--model", default="async", choices=MODELS)
    p.add_argument("--k", type=int, default=1, help="k of the k-bounded scheduler (known to the algorithm)")
    p.add_argument("--n", type=int, default=7, help="number of robots")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--steps", type=int, default=2000, help="activations (Looks, all robots together)")
    p.add_argument("--adversary", default="random", help="random | slow:R | pair:A,B | burst | long-compute")
    p.add_argument("--stop-probability", type=float, default=None, metavar="P",
                   help="chance a Move stops early, after at least delta (Assumption 1); default 0.3 in "
                        "async, 0 in ssync and fsync")
    p.add_argument("--layout", default="random", choices=LAYOUTS)
    p.add_argument("--spacing", type=float, default=1.0, help="start spacing in metres")
    p.add_argument("--crash", action="append", default=[], metavar="R[@t=T|@a=A]",
                   help="crash robot R initially, at time T or before the A-th activation (repeatable)")
    p.add_argument("--param", action="append", default=[], metavar="KEY=VALUE", help="algorithm parameter")
    p.add_argument("--replay", metavar="FILE", help="replay the schedule of a trace or schedule file")
    p.add_argument("--trace", metavar="FILE", help="write the JSON Lines trace here")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--scenario", metavar="NAME", help="a named scenario (ch7-sim1, ch7-sim2): it sets n, start, "
                   "sensing range, obstacles, parameters and length; --model, --k, --seed, --param, --trace apply")
    p.add_argument("--plot", metavar="PNG", help="draw trajectories, neighbour networks and obstacles here")


def config_from_args(args: argparse.Namespace) -> EngineConfig:
    """Translate parsed options into an EngineConfig (errors name the option)."""
    alg = algorithms.get(args.algorithm)
    kv = key_values(args.param)
    if getattr(args, "scenario", None):
        from flock_mav.lcm import scenarios

        cfg = scenarios.get(args.scenario).config(args.algorithm, args.seed, model=args.model, k=args.k,
                                                  trace=args.trace)
        if kv:
            merged = {**_fields(cfg.params), **kv}
            cfg = dataclasses.replace(cfg, params=params_from_mapping(alg.Params, merged, where="--param"))
        if args.stop_probability is not None:
            cfg = dataclasses.replace(cfg, stop_probability=_probability(args.stop_probability))
        return cfg
    params = params_from_mapping(alg.Params, kv, where="--param") if kv else alg.Params()
    # the robots are told the scheduler's k and model (Definition 8: k is known), unless --param says
    told = {key: getattr(args, key) for key in ("k", "model") if hasattr(params, key) and key not in kv}
    if told:
        params = type(params)(**{**_fields(params), **told})
    schedule = tuple(load_schedule(args.replay, "--replay")) if args.replay else None
    return EngineConfig(
        algorithm=args.algorithm, params=params, n=args.n, model=args.model, k=args.k, seed=args.seed,
        activations=args.steps, adversary=args.adversary, schedule=schedule, layout=args.layout,
        spacing_m=args.spacing, crashes=tuple(CrashFault.parse(c) for c in args.crash), trace=args.trace,
        stop_probability=_probability(args.stop_probability),
    )


def _probability(p: float | None) -> float | None:
    if p is not None and not 0.0 <= p <= 1.0:
        raise ParameterError("--stop-probability", "must be in [0, 1]", p)
    return p


def _fields(obj: Any) -> dict[str, Any]:
    return {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)}


def summary_hook(algorithm: str) -> SummaryHook | None:
    """The registered figures function of `algorithm`, if any."""
    hook = ALGORITHM_SUMMARIES.get(algorithm)
    if not hook:
        return None
    module, func = hook.split(":")
    return getattr(importlib.import_module(module), func)


def summarize(result: RunResult) -> dict[str, Any]:
    """The summary, with the algorithm's own figures computed now if the run did not add them."""
    out = dict(result.summary)
    name = result.summary["algorithm"]
    hook = summary_hook(name)
    if hook is not None and name not in out:
        out[name] = hook(result.events, result.config)
    return out


def format_summary(summary: dict[str, Any]) -> str:
    """A short human-readable summary."""
    s = summary
    lines = [
        f"{s['algorithm']} in {s['model'].upper()}, n={s['n']}, k={s['k']}, seed={s['seed']}, "
        f"adversary={s['adversary']}",
        f"  activations      {s['activations']} (per live robot {s['activations_per_robot_min']}.."
        f"{s['activations_per_robot_max']})",
        f"  realized k       {s['realized_k']} ({'ok' if s['k_respected'] else 'EXCEEDS k'})",
        f"  moves            {s['moves']} ({s['early_stops']} stopped early, {s['zero_moves']} zero-length, "
        f"{s['assumption1_violations']} Assumption 1 violations)",
    ]
    if s["min_separation_m"] is not None:
        lines.append(f"  min separation   {s['min_separation_m']:.6g} m at t={s['min_separation_t']:.4g} between "
                     f"robots {s['min_separation_robots']}; collisions {s['collisions']}")
    crashes = ", ".join(f"{c['robot']}@t={c['t']:.4g}" for c in s["crashes"]) or "none"
    lines.append(f"  crashes          {crashes}")
    lines.append(f"  engine           {s['wall_s']:.3f} s wall, {s['us_per_activation'] or 0:.1f} us/activation")
    for key, value in s.items():
        if isinstance(value, dict) and key == s["algorithm"]:
            lines.append(f"  {key}:")
            lines.extend(f"    {k:<28} {v}" for k, v in value.items())
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Run and print; exit 1 when the schedule broke its own k-bound (an engine bug)."""
    cfg = config_from_args(args)
    result = run_engine(cfg, summary_hook(cfg.algorithm if isinstance(cfg.algorithm, str) else cfg.algorithm.name))
    summary = summarize(result)
    if getattr(args, "plot", None):
        from flock_mav.lcm.flocking_summary import plot_result

        summary["plot"] = str(plot_result(result, args.plot))
    if args.json:
        print(json.dumps(summary, default=str, indent=2))
    else:
        print(format_summary(summary))
        if "plot" in summary:
            print(f"  plot written to  {summary['plot']}")
    return 0 if summary["k_respected"] or args.replay else 1
