"""Sweep files (`sweeps/*.toml`): what to run many times, parsed and validated before anything starts.

Every error names the file, the field and the rule (SweepError), like mission files do. The format
is described in docs/sweeps.md; this module only reads it into plain, frozen data.
"""

from __future__ import annotations

import copy
import fnmatch
import math
import tomllib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from flock_mav.config_file import FileFieldError, TableReader, read_toml

KINDS = ("engine", "mission")
SOURCES = ("engine", "alg", "review", "mission")
"""Metric sources: the engine's run summary, the algorithm's own figures (the lcm summary hook:
F_T's ft_claims, chapter 7's flocking summary), review's metrics, the mission runner's summary.json."""
DEFAULT_SOURCES = {"engine": ("engine", "alg", "review"), "mission": ("mission", "review")}
KEEP_FILES = ("none", "failed", "all")
AXIS_KINDS = ("values", "range", "linspace", "uniform", "log_uniform", "integers", "choice")
_AXIS_KIND_KEYS = frozenset({"values", "from", "to", "uniform", "log_uniform", "integers", "choice"})
DEFAULT_PERCENTILES = (5.0, 50.0, 95.0)
DEFAULT_SEED_FIELDS = ("schedule.seed", "vehicles.seed")
REVIEW_OPTIONS: dict[str, type] = {"max_samples": int, "formation_samples": int, "k": int, "suspect_after": int,
                                   "d_m": float, "eps_r_m": float, "xi_m": float, "contact_m": float,
                                   "zero_move_m": float}
"""Fields of flock_mav.review.analyze.ReviewOptions a sweep may set under [metrics.review]."""


class SweepError(FileFieldError):
    """A sweep file breaks a rule: `file: field: rule`."""


@dataclass(frozen=True)
class Expr:
    """A value computed per run from the point's parameters: `{ expr = "150 * n" }` in the file."""

    text: str


@dataclass(frozen=True)
class Axis:
    """One varied parameter and how its values are made (grid list, range, or seeded random draws).

    Bounds (`start`, `stop`, `low`, `high`) are numbers or expressions over earlier parameters."""

    name: str
    kind: str
    values: tuple[Any, ...] = ()
    start: Any = None
    stop: Any = None
    step: Any = None
    count: int | None = None


@dataclass(frozen=True)
class PlotSpec:
    """One report plot: `metric` (mean and percentile band) against parameter `against`, one line per
    value of `lines` (optional), with an optional reference (a number or a column, e.g. a bound), over
    the runs whose parameters match `only` (all runs when empty)."""

    metric: str
    against: str
    lines: str | None = None
    reference: str | float | None = None
    title: str | None = None
    log_x: bool = False
    only: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class ReportSpec:
    """What `flock-mav sweep report` summarizes (metrics: empty = every numeric column) and plots."""

    metrics: tuple[str, ...] = ()
    percentiles: tuple[float, ...] = DEFAULT_PERCENTILES
    plots: tuple[PlotSpec, ...] = ()


@dataclass(frozen=True)
class Sweep:
    """A whole sweep, validated. `base` maps dotted setting names to values (or Expr)."""

    name: str
    source: str
    kind: str
    seeds: tuple[int, ...]
    base: dict[str, Any]
    axes: tuple[Axis, ...]
    description: str = ""
    sample_seed: int = 0
    timeout_s: float | None = None
    cpus_per_run: float = 1.0
    sources: tuple[str, ...] = ()
    keep: tuple[str, ...] = ("*",)
    review: dict[str, Any] = field(default_factory=dict)
    keep_files: str = "failed"
    report: ReportSpec = field(default_factory=ReportSpec)
    seed_fields: tuple[str, ...] = DEFAULT_SEED_FIELDS
    raw: dict[str, Any] = field(default_factory=dict, repr=False)


def keeps(patterns: Iterable[str], column: str) -> bool:
    """Whether metric column `column` goes into the results table (fnmatch patterns of [metrics] keep)."""
    return any(fnmatch.fnmatchcase(column, pattern) for pattern in patterns)


def _Reader(file: str, table: Mapping[str, Any], prefix: str = "") -> TableReader:
    return TableReader(file, table, prefix, SweepError)


def load_sweep(path: str | Path, overrides: Sequence[str] = (), seeds: int | None = None) -> Sweep:
    """Read and validate a sweep file, after applying `--set NAME=VALUE` overrides and `--seeds N`."""
    path = Path(path)
    file = str(path)
    raw = read_toml(path, SweepError)
    raw = apply_overrides(raw, overrides, file)
    if seeds is not None:
        if seeds < 1:
            raise SweepError(file, "--seeds", f"must be >= 1 (got {seeds})")
        raw["seeds"] = seeds
    return parse_sweep(raw, file, base_dir=path.parent)


def apply_overrides(raw: dict[str, Any], overrides: Iterable[str], file: str) -> dict[str, Any]:
    """`NAME=VALUE` (VALUE in TOML syntax): replace varied parameter NAME's values, else set base NAME."""
    out = copy.deepcopy(raw)
    for item in overrides:
        name, sep, text = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise SweepError(file, "--set", f"use NAME=VALUE (got {item!r})")
        try:
            value = tomllib.loads(f"v = {text.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            value = text.strip()  # a bare word is a string: --set model=ssync
        vary = out.setdefault("vary", {})
        if name in vary:
            vary[name] = value
        elif _dotted_get(vary, name) is not None:
            _dotted_set(vary, name, value, in_vary=True)
        else:
            _dotted_set(out.setdefault("base", {}), name, value)
    return out


def _dotted_get(table: Mapping[str, Any], name: str) -> Any:
    node: Any = table
    for part in name.split("."):
        if not isinstance(node, Mapping) or part not in node:
            return None
        node = node[part]
    return node


def _dotted_set(table: dict[str, Any], name: str, value: Any, in_vary: bool = False) -> None:
    """Set `a.b.c` in nested tables; a leaf in the way is replaced by a table (in [vary], also an axis)."""
    parts = name.split(".")
    node = table
    for part in parts[:-1]:
        nxt = node.get(part)
        if not isinstance(nxt, dict) or _is_expr(nxt) or (in_vary and _is_axis(nxt)):
            nxt = node[part] = {}
        node = nxt
    node[parts[-1]] = value


def _is_expr(value: Any) -> bool:
    return isinstance(value, dict) and set(value) == {"expr"}


def _is_axis(value: Any) -> bool:
    """An axis table ({from, to}, {uniform, samples}, ...), not a namespace such as [vary.vehicles]."""
    return (isinstance(value, dict) and bool(set(value) & _AXIS_KIND_KEYS)
            and not any(isinstance(v, dict) for v in value.values()))


def flatten(table: Mapping[str, Any], prefix: str = "", *, axes: bool = False) -> dict[str, Any]:
    """Nested tables -> dotted names. Leaves: values, `{expr = ...}` tables and (with `axes`) axis tables."""
    out: dict[str, Any] = {}
    for key, value in table.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict) and not _is_expr(value) and not (axes and _is_axis(value)):
            out.update(flatten(value, f"{name}.", axes=axes))
        else:
            out[name] = value
    return out


def unflatten(flat: Mapping[str, Any]) -> dict[str, Any]:
    """Dotted names -> nested tables (the inverse of `flatten` for plain values)."""
    out: dict[str, Any] = {}
    for name, value in flat.items():
        _dotted_set(out, name, value)
    return out


def parse_sweep(raw: dict[str, Any], file: str = "<sweep>", base_dir: Path | None = None) -> Sweep:
    """Validate an already-parsed sweep document (`base_dir`: where relative mission paths start)."""
    top = _Reader(file, raw)
    name = top.get("name", str)
    description = top.get("description", str, "")
    kind = top.get("kind", str, "engine")
    if kind not in KINDS:
        raise top.fail("kind", f"must be one of {', '.join(KINDS)} (got {kind!r})")
    seeds = _seeds(top)
    timeout_s = top.positive("timeout_s", None)
    cpus_per_run = top.positive("cpus_per_run", 1.0)
    seed_fields = top.strings("seed_fields", DEFAULT_SEED_FIELDS)
    if kind == "engine" and "seed_fields" in raw:
        raise top.fail("seed_fields", "only mission sweeps have seed fields (an engine run's seed is its seed)")

    base_raw = top.get("base", dict, {})
    base = _base(file, base_raw, kind, base_dir or Path("."))
    axes = _axes(file, top.get("vary", dict, {}))
    names = [a.name for a in axes]
    if kind == "mission":
        clash = sorted(set(names) & set(seed_fields))
        if clash:
            raise SweepError(file, f"vary.{clash[0]}", "is a seed field: the run's seed sets it (use seeds)")

    s = top.table_of("sample")
    sample_seed = s.get("seed", int, 0)
    s.done()

    m = top.table_of("metrics")
    sources = m.strings("sources", DEFAULT_SOURCES[kind])
    for src in sources:
        if src not in SOURCES:
            raise m.fail("sources", f"unknown source {src!r}; choose from {', '.join(SOURCES)}")
        if (kind == "engine" and src == "mission") or (kind == "mission" and src in ("engine", "alg")):
            raise m.fail("sources", f"a {kind} sweep has no {src!r} metrics")
    keep = m.strings("keep", ("*",))
    rv = m.table_of("review")
    review: dict[str, Any] = {}
    for key, key_type in REVIEW_OPTIONS.items():
        if key in rv.table:
            value = rv.get(key, key_type)
            if not value > 0:
                raise rv.fail(key, f"must be > 0 (got {value})")
            review[key] = value
    rv.done()
    m.done()

    o = top.table_of("output")
    keep_files = o.get("keep", str, "failed")
    if keep_files not in KEEP_FILES:
        raise o.fail("keep", f"must be one of {', '.join(KEEP_FILES)} (got {keep_files!r})")
    o.done()

    report = _report(file, top.get("report", dict, {}), names)
    top.done()
    return Sweep(name=name, source=file, kind=kind, seeds=seeds, base=base, axes=axes, description=description,
                 sample_seed=sample_seed, timeout_s=timeout_s, cpus_per_run=cpus_per_run, sources=sources, keep=keep,
                 review=review, keep_files=keep_files, report=report, seed_fields=seed_fields, raw=raw)


def _seeds(top: TableReader) -> tuple[int, ...]:
    value = top.get("seeds", (int, list), 1)
    if isinstance(value, int):
        if value < 1:
            raise top.fail("seeds", f"must be >= 1 (got {value})")
        return tuple(range(value))
    if not value or not all(isinstance(v, int) and not isinstance(v, bool) for v in value):
        raise top.fail("seeds", "must be a count, or a non-empty list of integers")
    if len(set(value)) != len(value):
        raise top.fail("seeds", "lists a seed twice")
    return tuple(value)


def _base(file: str, raw: dict[str, Any], kind: str, base_dir: Path) -> dict[str, Any]:
    """Flat dotted settings; a mission sweep's base starts from its `mission` file, if it names one."""
    raw = dict(raw)
    flat: dict[str, Any] = {}
    mission = raw.pop("mission", None)
    if mission is not None:
        if kind != "mission":
            raise SweepError(file, "base.mission", "only a mission sweep (kind = \"mission\") names a mission file")
        if not isinstance(mission, str):
            raise SweepError(file, "base.mission", "must be the path of a mission file")
        path = (base_dir / mission) if not Path(mission).is_absolute() else Path(mission)
        try:
            flat.update(flatten(read_toml(path, SweepError)))
        except SweepError as exc:
            raise SweepError(file, "base.mission", f"{exc.file}: {exc.rule}") from None
    for key, value in flatten(raw).items():
        if _is_expr(value):
            text = value["expr"]
            if not isinstance(text, str):
                raise SweepError(file, f"base.{key}.expr", "must be a string")
            flat[key] = Expr(text)
        else:
            # a file value replaced by a whole table (faults) or a leaf: the newest wins
            for old in [k for k in flat if k.startswith(f"{key}.")]:
                del flat[old]
            flat[key] = value
    return flat


def _axes(file: str, vary: dict[str, Any]) -> tuple[Axis, ...]:
    out = []
    for name, spec in flatten(vary, axes=True).items():
        where = f"vary.{name}"
        if isinstance(spec, list):
            out.append(_list_axis(file, where, name, spec))
        elif _is_axis(spec):
            out.append(_table_axis(file, where, name, spec))
        else:
            raise SweepError(file, where, "must be a list of values or a table: {from, to[, step]}, "
                             "{from, to, count}, {values}, or random draws {uniform|log_uniform|integers|choice, "
                             "samples}")
    return tuple(out)


def _list_axis(file: str, where: str, name: str, values: list[Any]) -> Axis:
    if not values:
        raise SweepError(file, where, "needs at least one value")
    for v in values:
        if isinstance(v, dict):
            raise SweepError(file, where, "values must be numbers, strings, booleans or lists, not tables")
        if isinstance(v, float) and not math.isfinite(v):
            raise SweepError(file, where, "values must be finite")
    keys = {("n", float(v)) if isinstance(v, int | float) and not isinstance(v, bool) else ("o", repr(v))
            for v in values}
    if len(keys) != len(values):
        raise SweepError(file, where, "lists a value twice (4 and 4.0 count as one)")
    return Axis(name, "values", tuple(values))


def _bound(file: str, where: str, value: Any) -> Any:
    if isinstance(value, bool) or not isinstance(value, int | float | str):
        raise SweepError(file, where, f"must be a number or an expression string (got {value!r})")
    if isinstance(value, float) and not math.isfinite(value):
        raise SweepError(file, where, "must be finite")
    return value


def _table_axis(file: str, where: str, name: str, spec: dict[str, Any]) -> Axis:
    drawn = [k for k in ("uniform", "log_uniform", "integers", "choice") if k in spec]
    if "values" in spec:
        if set(spec) != {"values"}:
            raise SweepError(file, where, "a {values = [...]} table takes nothing else")
        if not isinstance(spec["values"], list):
            raise SweepError(file, f"{where}.values", "must be a list")
        return _list_axis(file, f"{where}.values", name, spec["values"])
    if drawn:
        if len(drawn) > 1 or set(spec) != {drawn[0], "samples"}:
            raise SweepError(file, where, f"random draws take {drawn[0]} and samples, nothing else")
        samples = spec["samples"]
        if not isinstance(samples, int) or isinstance(samples, bool) or samples < 1:
            raise SweepError(file, f"{where}.samples", f"must be an integer >= 1 (got {samples!r})")
        arg = spec[drawn[0]]
        if not isinstance(arg, list):
            raise SweepError(file, f"{where}.{drawn[0]}", "must be a list")
        if drawn[0] == "choice":
            if not arg:
                raise SweepError(file, f"{where}.choice", "needs at least one value")
            return Axis(name, "choice", tuple(arg), count=samples)
        if len(arg) != 2:
            raise SweepError(file, f"{where}.{drawn[0]}", "must be [low, high]")
        low, high = (_bound(file, f"{where}.{drawn[0]}", v) for v in arg)
        if drawn[0] == "log_uniform" and all(isinstance(v, int | float) for v in (low, high)) and not low > 0:
            raise SweepError(file, f"{where}.log_uniform", f"low must be > 0 (got {low})")
        return Axis(name, drawn[0], start=low, stop=high, count=samples)
    if "from" not in spec or "to" not in spec:
        raise SweepError(file, where, "a range needs from and to")
    extra = set(spec) - {"from", "to", "step", "count"}
    if extra:
        raise SweepError(file, f"{where}.{sorted(extra)[0]}", "unknown field of a range")
    start = _bound(file, f"{where}.from", spec["from"])
    stop = _bound(file, f"{where}.to", spec["to"])
    if "count" in spec:
        if "step" in spec:
            raise SweepError(file, where, "give step or count, not both")
        count = spec["count"]
        if not isinstance(count, int) or isinstance(count, bool) or count < 1:
            raise SweepError(file, f"{where}.count", f"must be an integer >= 1 (got {count!r})")
        return Axis(name, "linspace", start=start, stop=stop, count=count)
    step = _bound(file, f"{where}.step", spec.get("step", 1))
    if isinstance(step, int | float) and not step > 0:
        raise SweepError(file, f"{where}.step", f"must be > 0 (got {step})")
    return Axis(name, "range", start=start, stop=stop, step=step)


def _report(file: str, raw: dict[str, Any], varied: list[str]) -> ReportSpec:
    r = _Reader(file, raw, "report.")
    metrics = r.strings("metrics", ())
    pcts = r.get("percentiles", list, list(DEFAULT_PERCENTILES))
    if not all(isinstance(p, int | float) and not isinstance(p, bool) and 0 <= p <= 100 for p in pcts):
        raise r.fail("percentiles", "must be numbers in 0..100")
    plots = []
    for i, item in enumerate(r.get("plots", list, [])):
        if not isinstance(item, dict):
            raise SweepError(file, f"report.plots[{i}]", "must be a table")
        p = _Reader(file, item, f"report.plots[{i}].")
        against = p.get("against", str)
        if against not in varied:
            raise p.fail("against", f"must be a varied parameter ({', '.join(varied) or 'none varied'}); "
                         f"got {against!r}")
        lines = p.get("lines", str, None)
        if lines is not None and (lines not in varied or lines == against):
            raise p.fail("lines", f"must be another varied parameter ({', '.join(varied)}); got {lines!r}")
        reference = p.get("reference", (str, float), None)
        only = p.get("only", dict, {})
        for key in only:
            if key not in varied or key in (against, lines):
                raise SweepError(file, f"report.plots[{i}].only.{key}", "must be another varied parameter, "
                                 f"neither `against` nor `lines` ({', '.join(varied)})")
        plots.append(PlotSpec(metric=p.get("metric", str), against=against, lines=lines, reference=reference,
                              title=p.get("title", str, None), log_x=p.get("log_x", bool, False), only=only))
        p.done()
    r.done()
    return ReportSpec(metrics=metrics, percentiles=tuple(float(p) for p in pcts), plots=tuple(plots))
