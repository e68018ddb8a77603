"""`flock-mav stabilization-table`: thesis chapter 6's conclusion, model x algorithm, with evidence.

Each row runs one algorithm in one model over seeded runs whose memories are corrupted (the
engine's cases 1-4 of thesis 6.2, in turn) in a window ending at t_GST, and checks Definition 20
after t_GST (flock_mav.metrics.stabilization). A possibility claim is backed by the runs (how many
stabilized, the worst stabilization time); an impossibility claim by an explicit counterexample:
a shipped schedule file (flock_mav/lcm/counterexamples/) that replays one run event for event and
never stabilizes, plus the runs for context.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from flock_mav.errors import ParameterError
from flock_mav.lcm.config import CorruptionFault, CrashFault, EngineConfig
from flock_mav.lcm.engine import run as run_engine
from flock_mav.metrics.stabilization import Stabilization, formation_check, stabilization
from flock_mav.schedule import ScheduleEvent

COUNTEREXAMPLES = Path(__file__).with_name("counterexamples")
CORRUPTION_START_T = 30.0
CORRUPTION_GST_T = 60.0


@dataclass(frozen=True)
class Row:
    """One line of the table: what the thesis claims for an algorithm in a model."""

    algorithm: str
    model: str
    claim: str
    possible: bool
    counterexample: str | None = None


ROWS: tuple[Row, ...] = (
    Row("ft", "ssync", "Lemma 20: F_T^MC self-stabilizes in SYm", True),
    Row("ft", "async", "6.3.3: F_T^MC cannot self-stabilize in CORDA", False, "ft-async"),
    Row("fr", "fsync", "6.4: without Reset, F_R cannot self-stabilize in any model", False, "fr-fsync-case1"),
    Row("fr", "ssync", "6.4: without Reset, F_R cannot self-stabilize in any model", False, "fr-fsync-case1"),
    Row("fr-mc", "fsync", "Lemma 21: F_R + Algorithm 12 self-stabilizes in FSYNC", True, "fr-mc-fsync-case1"),
    Row("fr-mc", "ssync", "6.4.2: F_R + Algorithm 12 cannot self-stabilize in SYm", False, "fr-mc-ssync"),
)


def corruption_config(algorithm: str, model: str, seed: int, *, n: int = 6, k: int = 2, case: int | None = None,
                      rounds: int = 400, robots: tuple[int, ...] = ()) -> EngineConfig:
    """The run behind one cell: a polygon start, corruption of `case` (default: 1 + seed % 4) on
    `robots` (all when empty) during [30, 60), then `rounds` rounds' worth of activations."""
    from flock_mav import algorithms

    alg = algorithms.get(algorithm)
    fields = set(alg.Params.__dataclass_fields__)
    kw: dict[str, Any] = {"k": k}
    if "model" in fields:
        kw["model"] = model
    params = alg.Params(**kw)
    case = 1 + seed % 4 if case is None else case
    return EngineConfig(
        algorithm=algorithm, params=params, n=n, model=model, k=k, seed=seed, activations=rounds * n,
        layout="polygon", corruptions=(CorruptionFault(case, CORRUPTION_START_T, CORRUPTION_GST_T, robots),),
    )


def hold_for(cfg: EngineConfig) -> int:
    """Activations the predicate must hold at the end of a run to count as stabilized."""
    return 40 * cfg.n


def judge(cfg: EngineConfig) -> Stabilization:
    """Run one configuration and evaluate Definition 20 on its trace."""
    res = run_engine(replace(cfg, keep_events=True, trace=None))
    params = cfg.params if cfg.params is not None else None
    return stabilization(res.events, formation_check(str(cfg.algorithm), params), hold=hold_for(cfg))


# -- counterexamples -----------------------------------------------------------------------------
def save_counterexample(path: Path, cfg: EngineConfig, events: list[dict[str, Any]], note: str) -> None:
    """Write a counterexample: a first line with the configuration, then the schedule's decisions."""
    head = {"counterexample": {
        "note": note, "algorithm": cfg.algorithm, "n": cfg.n, "model": cfg.model, "k": cfg.k, "seed": cfg.seed,
        "activations": cfg.activations, "layout": cfg.layout, "params": _plain(cfg.params),
        "corruptions": [c.__dict__ | {"robots": list(c.robots)} for c in cfg.corruptions],
        "crashes": [c.__dict__ for c in cfg.crashes],
    }}
    lines = [json.dumps(head)]
    for e in events:
        if e["event"] == "look":
            lines.append(json.dumps(ScheduleEvent(e["t"], "look", e["robot"]).to_dict()))
        elif e["event"] == "move_start":
            lines.append(json.dumps(ScheduleEvent(e["t"], "move", e["robot"], e["t_end"], e["fraction"]).to_dict()))
    path.write_text("\n".join(lines) + "\n")


def load_counterexample(name_or_path: str | Path) -> tuple[EngineConfig, str]:
    """The configuration (schedule included) of a shipped or given counterexample, and its note."""
    from flock_mav import algorithms
    from flock_mav.schedule import load_schedule

    path = Path(name_or_path)
    if not path.exists():
        path = COUNTEREXAMPLES / f"{name_or_path}.jsonl"
    if not path.exists():
        raise ParameterError("counterexample", "no such file or shipped counterexample", str(name_or_path))
    first = json.loads(path.read_text().splitlines()[0])["counterexample"]
    alg = algorithms.get(first["algorithm"])
    cfg = EngineConfig(
        algorithm=first["algorithm"], params=alg.Params(**first["params"]), n=first["n"], model=first["model"],
        k=first["k"], seed=first["seed"], activations=first["activations"], layout=first["layout"],
        corruptions=tuple(CorruptionFault(**{**c, "robots": tuple(c["robots"])}) for c in first["corruptions"]),
        crashes=tuple(CrashFault(**c) for c in first["crashes"]),
        schedule=tuple(load_schedule(path)),
    )
    return cfg, first["note"]


def counterexample_configs() -> dict[str, tuple[EngineConfig, str]]:
    """How each shipped counterexample was found: the run whose schedule the file freezes.

    fr-mc-ssync: thesis 6.4.2 as it happens. Every robot's memory is corrupted (case 2) during
    [306, 308) while the polygon turns; after t_GST robots 0, 2, 3, 4, 5 reset at t = 308-309 and
    rank robot 0 first (it is the highest); robot 0 leads the rotation on; robot 1, slower, resets at
    t = 312, when robot 5 has become the highest, and ranks robot 5 first. Both go on persisting
    their ranks, the polygon stays a polygon, so no condition of Algorithm 12 ever fires again.
    fr-fsync-case1: the same corruption for F_R without Algorithm 12 (an FSYNC run is an SSYNC
    run too, so it backs both of F_R's rows).
    fr-mc-fsync-case1: Lemma 21 fails. Case 1 (values exchanged) permutes every robot's rank table,
    which still matches the snapshot one to one; robots disagree on the leader forever, while the
    formation they form is the same polygon (a wrong leader only follows the right polygon).
    fr-mc-fsync-case4: Lemma 21 fails for case 4 once corruption reaches every field: during
    [30, 60) robots lose N_act and rows of their tables at different Waits, so they re-rank at
    different rounds (Assign_Rank in their first k activations again, or Reset on a table that no
    longer matches) while the polygon turns; at t = 60 robot 0, with N_act back at most k and a
    table missing rows, persists what is left and ranks robot 5 first; the others rank 0 first;
    the polygon holds and no condition of line 8 fires again.
    """
    ssync = corruption_config("fr-mc", "ssync", 1, case=2, rounds=225)
    return {
        "fr-mc-ssync": (replace(ssync, corruptions=(CorruptionFault(2, 306.0, 308.0),)),
                        "thesis 6.4.2: a fast robot resets and ranks robot 0 first, a slow one resets after "
                        "the rotation made robot 5 the highest; the leader split never heals"),
        "fr-fsync-case1": (corruption_config("fr", "fsync", 0, case=1, rounds=110),
                           "F_R without Algorithm 12, FSYNC, case 1: the permuted rank tables keep "
                           "different leaders for ever (FSYNC runs are also SSYNC runs)"),
        "fr-mc-fsync-case1": (corruption_config("fr-mc", "fsync", 0, case=1, rounds=110),
                              "Lemma 21 fails: case 1 permutes the rank tables, they still match the "
                              "snapshot, the robots keep different leaders while the polygon holds"),
        "fr-mc-fsync-case4": (corruption_config("fr-mc", "fsync", 3, case=4, rounds=150),
                              "Lemma 21 fails for case 4: robots whose N_act and rank table lost values "
                              "re-rank at different rounds while the polygon turns; robot 0 ranks 5 first "
                              "from t_GST on, the others 0"),
    }


def write_counterexamples(directory: Path = COUNTEREXAMPLES) -> list[Path]:
    """(Re)build the shipped counterexample files from `counterexample_configs`."""
    directory.mkdir(parents=True, exist_ok=True)
    written = []
    for name, (cfg, note) in counterexample_configs().items():
        res = run_engine(replace(cfg, keep_events=True, trace=None))
        path = directory / f"{name}.jsonl"
        save_counterexample(path, cfg, res.events, note)
        written.append(path)
    return written


def _plain(params: Any) -> dict[str, Any]:
    return {f: getattr(params, f) for f in params.__dataclass_fields__}


# -- the table -----------------------------------------------------------------------------------
def table(rows: tuple[Row, ...] = ROWS, seeds: int = 8, n: int = 6, k: int = 2,
          one_robot: bool = False) -> list[dict[str, Any]]:
    """Evidence for every row: seeded runs and, where shipped, the counterexample's replay.
    one_robot: corrupt only robot seed % n in each run (default: every robot)."""
    out = []
    for row in rows:
        runs = [judge(corruption_config(row.algorithm, row.model, s, n=n, k=k, robots=(s % n,) if one_robot else ()))
                for s in range(seeds)]
        good = [r for r in runs if r.stabilized]
        per_case = {c: sum(r.stabilized for s, r in enumerate(runs) if 1 + s % 4 == c) for c in (1, 2, 3, 4)}
        entry: dict[str, Any] = {
            "algorithm": row.algorithm, "model": row.model, "claim": row.claim, "thesis_possible": row.possible,
            "runs": len(runs), "stabilized": len(good), "stabilized_by_case": per_case,
            "worst_activations_to_stabilize": max((r.activations_to_stabilize or 0 for r in good), default=None),
        }
        if row.counterexample and (COUNTEREXAMPLES / f"{row.counterexample}.jsonl").exists():
            cfg, note = load_counterexample(row.counterexample)
            res = judge(cfg)
            entry["counterexample"] = {"file": f"{row.counterexample}.jsonl", "stabilized": res.stabilized,
                                       "legitimate_at_end": res.legitimate_at_end, "failing": res.failing, "note": note}
        out.append(entry)
    return out


def format_table(entries: list[dict[str, Any]]) -> str:
    """The table as text, one row per (algorithm, model)."""
    head = (f"{'algorithm':<9} {'model':<6} {'thesis':<11} {'runs':>4} {'stabilized':>10} {'by case 1/2/3/4':>15} "
            f"{'worst (act.)':>12}  counterexample")
    lines = [head, "-" * len(head)]
    for e in entries:
        cases = "/".join(str(e["stabilized_by_case"][c]) for c in (1, 2, 3, 4))
        worst = "-" if e["worst_activations_to_stabilize"] is None else str(e["worst_activations_to_stabilize"])
        ce = e.get("counterexample")
        if ce is not None:
            ce_text = f"{ce['file']}: {'stabilized' if ce['stabilized'] else 'never stabilizes'}"
        else:
            ce_text = "none shipped" if not e["thesis_possible"] else "-"
        claim = "possible" if e["thesis_possible"] else "impossible"
        lines.append(f"{e['algorithm']:<9} {e['model']:<6} {claim:<11} "
                     f"{e['runs']:>4} {e['stabilized']:>10} {cases:>15} {worst:>12}  {ce_text}")
    lines.append("")
    lines.extend(f"{e['algorithm']}/{e['model']}: {e['claim']}" for e in entries)
    return "\n".join(lines)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Options of `flock-mav stabilization-table`."""
    p.add_argument("--seeds", type=int, default=8, help="seeded runs per row (corruption case 1 + seed %% 4)")
    p.add_argument("--n", type=int, default=6, help="robots")
    p.add_argument("--k", type=int, default=2, help="k of the k-bounded scheduler")
    p.add_argument("--corrupt", choices=("all", "one"), default="all",
                   help="corrupt every robot's memory, or only robot seed %% n's")
    p.add_argument("--row", action="append", default=[], metavar="ALG/MODEL", help="only these rows (repeatable)")
    p.add_argument("--replay", metavar="FILE", help="only replay this counterexample file and judge it")
    p.add_argument("--json", action="store_true", help="print the table as JSON")
    p.add_argument("--write-counterexamples", metavar="DIR", help="rebuild the counterexample files into DIR")


def run(args: argparse.Namespace) -> int:
    """Print the table (exit 0), or the judgement of one replayed counterexample."""
    if args.write_counterexamples:
        for path in write_counterexamples(Path(args.write_counterexamples)):
            print(path)
        return 0
    if args.replay:
        cfg, note = load_counterexample(args.replay)
        res = judge(cfg).as_dict()
        print(json.dumps({"note": note, **res}, indent=2) if args.json else
              f"{note}\n{cfg.algorithm} in {cfg.model.upper()}: stabilized={res['stabilized']}, "
              f"legitimate at end={res['legitimate_at_end']}, failing={res['failing']}")
        return 0
    rows = ROWS
    if args.row:
        wanted = {tuple(r.split("/", 1)) for r in args.row}
        rows = tuple(r for r in ROWS if (r.algorithm, r.model) in wanted)
        if not rows:
            names = ", ".join(f"{r.algorithm}/{r.model}" for r in ROWS)
            raise ParameterError("--row", f"no such row; rows are {names}", args.row)
    if args.seeds < 1 or args.n < 3 or args.k < 1:
        raise ParameterError("--seeds/--n/--k", "need seeds >= 1, n >= 3, k >= 1", (args.seeds, args.n, args.k))
    entries = table(rows, args.seeds, args.n, args.k, one_robot=args.corrupt == "one")
    print(json.dumps(entries, indent=2, default=str) if args.json else format_table(entries))
    return 0
