"""Mission files (`missions/*.toml`): what to fly, parsed and validated before anything starts.

Every error names the file, the field and the rule (MissionError). Positions in a mission file are
metres east and north of the mission origin (`[origin]`, lat/lon/alt), the thesis frame's axes.
The simulator's limits (altitude, rates, start spacing, obstacles clear of the starts, origin) are
checked here with the simulator's own rule functions (sim_vehicle.config), so that a mission that
validates is a world the simulator accepts, and an error names the mission's own field.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from flock_mav import algorithms
from flock_mav.algorithms.base import params_from_mapping
from flock_mav.config_file import FileFieldError, TableReader, read_toml
from flock_mav.errors import ParameterError
from flock_mav.lcm.layouts import make_layout
from flock_mav.obstacles import ConvexPolygon, Disc, Obstacle
from flock_mav.protocol.frames import thesis_to_ned
from flock_mav.protocol.geodesy import GeoPoint
from flock_mav.protocol.identity import UNIQUE_SYSIDS
from flock_mav.schedule.rate_bound import (
    free_k_bound,
    free_look_intervals_s,
    k_bound,
    look_wait_bounds_s,
    own_clock_look_intervals_s,
)
from sim_vehicle.config import (
    LOOK_TRIGGERS,
    PERCEPTION_SOURCES,
    VehicleSpec,
    check_altitude,
    check_homes,
    check_k,
    check_perception,
    check_rate,
    check_seed,
    check_sensing,
    check_share,
    check_speedup,
    check_starts,
)
from sim_vehicle.param_file import params_table

SCHEDULES = ("free", "fsync", "ssync", "async")
STILL_SIGMAS = 6.0
"""The failure detector's "has not moved" tolerance, in standard deviations of the sensor noise."""
LAYOUTS = ("polygon", "line", "grid", "random")
FAULT_KINDS = ("crash", "corrupt", "link_loss", "agent_kill")
LINKS = ("ground", "companion", "both")


class MissionError(FileFieldError):
    """A mission file breaks a rule: `file: field: rule`."""


def _Reader(file: str, table: dict[str, Any], prefix: str = "") -> TableReader:
    return TableReader(file, table, prefix, MissionError)


@dataclass(frozen=True)
class Origin:
    """Mission origin: the point every east/north offset in the file is measured from."""

    lat_deg: float = 35.0
    lon_deg: float = 139.0
    alt_m: float = 0.0


@dataclass(frozen=True)
class Vehicles:
    """How many vehicles, where they start (east/north metres) and how high they fly."""

    count: int
    layout: str = "polygon"
    spacing_m: float = 5.0
    seed: int = 0
    altitude_m: float = 10.0
    start: tuple[tuple[float, float], ...] = ()

    def positions(self) -> np.ndarray:
        """(count, 2) start (= home) of each vehicle, thesis frame (east, north) about the mission origin."""
        if self.start:
            return np.asarray(self.start, dtype=np.float64)
        pts = make_layout(self.layout, self.count, self.spacing_m, np.random.default_rng(self.seed))
        return pts - pts.mean(axis=0)


@dataclass(frozen=True)
class Schedule:
    """Who looks when: `free` (each agent at its own rate), or the simulator's fsync/ssync/async.

    k: Definition 8's bound. With `free` it defaults to the bound the rates imply (`free_k`), and a
    smaller one is refused unless allow_unsound_k (a study of what the detector then does).
    """

    kind: str = "free"
    k: int = 1
    rate_hz: float = 2.0
    rate_spread: float = 0.0
    """free: vehicle i's own rate is rate_hz * (1 + rate_spread * u_i), u_i uniform in [-1, 1]."""
    jitter: float = 0.1
    speedup: float = 1.0
    lockstep: bool = False
    seed: int = 0
    arrive_share: float = 0.0
    """The simulator's rule for a Move's end (sim_vehicle README, Schedules): 0 = within 0.2 m."""
    allow_unsound_k: bool = False

    def free_k(self) -> int:
        """The k that free-running agents at these rates realize at most: ceil(T_max / T_min)
        (flock_mav.schedule.rate_bound; docs/thesis-notes.md, free-running agents)."""
        return free_k_bound(self.rate_spread, self.jitter, self.rate_hz)

    def look_intervals_s(self) -> tuple[float, float]:
        """[T_min, T_max] of every Look interval of a free-running agent."""
        return free_look_intervals_s(self.rate_hz, self.rate_spread, self.jitter)


@dataclass(frozen=True)
class Sensing:
    """The neighbour sensor of every vehicle: range (None = unlimited) and Gaussian noise, metres."""

    range_m: float | None = None
    noise_m: float = 0.0


@dataclass(frozen=True)
class Perception:
    """How agents see their neighbours (`[perception]`).

    `source = "sensor"` (default): the simulator's neighbour sensor (`[sensing]`), a FLOCK_SNAPSHOT
    at each Look of the schedule, as the thesis's robot model states it. `source = "telemetry"`: the
    swarm radio carries each vehicle's GLOBAL_POSITION_INT to every other vehicle within `range_m`
    (None: all) at `rate_hz`, `latency_ms` late, each copy lost with probability `loss`; each agent
    keeps the latest fix per system id (`flock_mav/agent/neighbours.py`). `look = "scheduler"`: the
    schedule's Looks arrive as a position-free FLOCK_LOOK (the k-bound kept); `look = "own-clock"`:
    each agent Looks at the `free` schedule's rate_hz (spread, jitter) on its vehicle's clock, from a
    common start (every neighbour heard at altitude with its agent ACTIVE; the k-bound is then measured,
    not enforced). Lockstep cannot serve telemetry perception.
    A neighbour unheard for `silence_s` is silent: it stays in the snapshot at its last fix (the
    crash model), and a Look waits for news from every other neighbour up to then (docs/thesis-notes.md).
    `dialect = false`: the simulator sends no FLOCK_* message to the agents (a stock autopilot);
    needs own-clock Looks.
    """

    source: str = "sensor"
    look: str = "scheduler"
    rate_hz: float = 10.0
    latency_ms: float = 0.0
    loss: float = 0.0
    range_m: float | None = None
    silence_s: float = 1.0
    dialect: bool = True
    look_wait_s: float | None = None
    """own-clock: the longest a Look is taken to wait for news in the k-bound (None: the longest it can,
    rate_bound.look_wait_bounds_s; a smaller stated bound gives a smaller k, and the agents warn at
    every Look interval it leaves)."""

    @property
    def telemetry(self) -> bool:
        """Whether agents see through the swarm radio."""
        return self.source == "telemetry"

    @property
    def own_clock(self) -> bool:
        """Whether telemetry agents Look on their own clocks (free-running)."""
        return self.telemetry and self.look == "own-clock"


def look_waits_s(p: Perception) -> tuple[float, float]:
    """own-clock telemetry: the shortest wait of a Look for news, and the longest the k-bound takes
    (look_wait_s, or the longest a Look can wait)."""
    shortest, longest = look_wait_bounds_s(p.latency_ms / 1000.0, p.silence_s)
    return shortest, longest if p.look_wait_s is None else p.look_wait_s


def agent_look_intervals_s(s: Schedule, p: Perception) -> tuple[float, float]:
    """[T_min, T_max] between two Looks of one free-running robot: the free schedule's intervals, and
    with own-clock telemetry Looks also each Look's wait for news (rate_bound.own_clock_look_intervals_s)."""
    t_min, t_max = s.look_intervals_s()
    if p.own_clock:
        return own_clock_look_intervals_s(t_min, t_max, *look_waits_s(p))
    return t_min, t_max


def _check_look_wait(p: Perception) -> None:
    """look_wait_s: own-clock telemetry only, within [the shortest wait, the longest a Look can wait]."""
    if p.look_wait_s is None:
        if p.own_clock:
            look_wait_bounds_s(p.latency_ms / 1000.0, p.silence_s)
        return
    if not p.own_clock:
        raise ParameterError("perception.look_wait_s", 'applies to source = "telemetry" with look = "own-clock"',
                             p.look_wait_s)
    shortest, longest = look_wait_bounds_s(p.latency_ms / 1000.0, p.silence_s)
    if not (math.isfinite(p.look_wait_s) and shortest <= p.look_wait_s <= longest):
        raise ParameterError("perception.look_wait_s", f"must be within [{shortest:g}, {longest:g}] s: a Look "
                             f"waits at least latency + one clock step, at most until a neighbour is silent",
                             p.look_wait_s)


def agent_k(s: Schedule, p: Perception) -> int:
    """The k that free-running robots realize at most: ceil(T_max / T_min) of their Look intervals
    (Definition 8; docs/thesis-notes.md, free-running agents and own-clock Looks)."""
    return k_bound(*agent_look_intervals_s(s, p))


@dataclass(frozen=True)
class LeaderPath:
    """Where the leader wants to go: waypoints (east/north m), a constant heading, or a rotation."""

    waypoints: tuple[tuple[float, float], ...] = ()
    heading_deg: float | None = None
    rotate_turns: float = 0.0
    motion: str | None = None


@dataclass(frozen=True)
class Fault:
    """One injected fault. `vehicle` is a 0-based index, or "leader" (whoever leads at `at_s`)."""

    kind: str
    at_s: float
    vehicle: int | str | None = None
    vehicles: tuple[int, ...] = ()
    end_s: float | None = None
    case: int | None = None
    link: str = "both"
    drop: float = 1.0
    delay_ms: float = 0.0


@dataclass(frozen=True)
class Criteria:
    """What must hold for exit code 0."""

    formation_within_m: float | None = None
    formation_by_s: float | None = None
    no_collisions: bool = True
    no_obstacle_collisions: bool = False
    """Only robot-obstacle contacts count (what Algorithm 13's Lemma 23 promises)."""
    detection_within_bound: bool = False
    no_false_suspicions: bool = False
    min_separation_m: float | None = None
    stabilized_by_s: float | None = None
    min_rotation_turns: float | None = None


@dataclass(frozen=True)
class Mission:
    """A whole mission, validated."""

    name: str
    source: str
    duration_s: float
    origin: Origin
    vehicles: Vehicles
    algorithm: str
    params: Any
    schedule: Schedule
    leader: LeaderPath
    sensing: Sensing = field(default_factory=Sensing)
    perception: Perception = field(default_factory=Perception)
    obstacles: tuple[Obstacle, ...] = ()
    faults: tuple[Fault, ...] = ()
    criteria: Criteria = field(default_factory=Criteria)
    description: str = ""
    raw: dict[str, Any] = field(default_factory=dict, repr=False)
    autopilot_params: tuple[tuple[str, float], ...] = ()
    """The top-level [params] table: ArduCopter parameters for every vehicle (sim_vehicle/param_file.py)."""


def load_mission(path: str | Path) -> Mission:
    """Read and validate a mission file; MissionError on the first broken rule (or an unreadable file)."""
    return parse_mission(read_toml(path, MissionError), str(path))


def parse_mission(raw: dict[str, Any], file: str = "<mission>") -> Mission:
    """Validate an already-parsed TOML document."""
    top = _Reader(file, raw)
    name = top.get("name", str)
    description = top.get("description", str, "")
    duration_s = top.number("duration_s")

    o = top.table_of("origin")
    origin = Origin(o.number("lat_deg", 35.0), o.number("lon_deg", 139.0), o.number("alt_m", 0.0))
    o.done()

    v = top.table_of("vehicles")
    count = v.integer("count", ge=1)
    if count > UNIQUE_SYSIDS:
        raise v.fail("count", f"at most {UNIQUE_SYSIDS} vehicles (MAVLink system ids 1..{UNIQUE_SYSIDS})")
    vehicles = Vehicles(
        count=count, layout=v.choice("layout", LAYOUTS, "polygon"), spacing_m=v.number("spacing_m", 5.0, gt=0),
        seed=v.integer("seed", 0), altitude_m=v.number("altitude_m", 10.0), start=v.points("start"),
    )
    if vehicles.start and len(vehicles.start) != count:
        raise v.fail("start", f"needs exactly count = {count} points (got {len(vehicles.start)})")
    v.done()

    a = top.table_of("algorithm")
    alg_name = a.get("name", str)
    try:
        alg = algorithms.get(alg_name)
    except ParameterError as exc:
        raise a.fail("name", exc.rule + f" (got {alg_name!r})") from None
    p = a.get("params", dict, {})
    a.done()

    s = top.table_of("schedule")
    schedule = Schedule(
        kind=s.choice("kind", SCHEDULES, "free"), k=s.integer("k", 1), rate_hz=s.number("rate_hz", 2.0),
        rate_spread=s.number("rate_spread", 0.0), jitter=s.number("jitter", 0.1), speedup=s.number("speedup", 1.0),
        lockstep=s.get("lockstep", bool, False), seed=s.integer("seed", 0), arrive_share=s.number("arrive_share", 0.0),
        allow_unsound_k=s.get("allow_unsound_k", bool, False),
    )
    derive_k = schedule.kind == "free" and "k" not in s.table
    s.done()

    se = top.table_of("sensing")
    sensing = Sensing(range_m=se.number("range_m", None), noise_m=se.number("noise_m", 0.0))
    se.done()

    pe = top.table_of("perception")
    perception = Perception(
        source=pe.choice("source", PERCEPTION_SOURCES, "sensor"), look=pe.choice("look", LOOK_TRIGGERS, "scheduler"),
        rate_hz=pe.number("rate_hz", 10.0), latency_ms=pe.number("latency_ms", 0.0), loss=pe.number("loss", 0.0),
        range_m=pe.number("range_m", None), silence_s=pe.number("silence_s", 1.0),
        dialect=pe.get("dialect", bool, True), look_wait_s=pe.number("look_wait_s", None),
    )
    pe.done()
    if derive_k:
        with _as_mission_error(file):
            check_rate("schedule.rate_hz", schedule.rate_hz)
            for share in ("rate_spread", "jitter"):
                check_share(f"schedule.{share}", getattr(schedule, share))
        with contextlib.suppress(ParameterError):  # validate_mission names a bad [perception] field
            schedule = dataclasses.replace(schedule, k=agent_k(schedule, perception))

    lp = top.table_of("leader")
    leader = LeaderPath(
        waypoints=lp.points("waypoints"), heading_deg=lp.number("heading_deg", None),
        rotate_turns=lp.number("rotate_turns", 0.0), motion=lp.get("motion", str, None),
    )
    lp.done()

    obstacles = tuple(_obstacle(file, i, ob) for i, ob in enumerate(top.get("obstacles", list, [])))
    faults = tuple(_fault(file, i, f, count) for i, f in enumerate(top.get("faults", list, [])))
    with _as_mission_error(file):
        autopilot_params = params_table(top.get("params", dict, {}))

    c = top.table_of("criteria")
    criteria = Criteria(
        formation_within_m=c.number("formation_within_m", None, gt=0), formation_by_s=c.number("formation_by_s", None,
                                                                                                ge=0),
        no_collisions=c.get("no_collisions", bool, True), detection_within_bound=c.get("detection_within_bound",
                                                                                       bool, False),
        no_false_suspicions=c.get("no_false_suspicions", bool, False),
        no_obstacle_collisions=c.get("no_obstacle_collisions", bool, False),
        min_separation_m=c.number("min_separation_m", None, gt=0),
        min_rotation_turns=c.number("min_rotation_turns", None, gt=0), stabilized_by_s=c.number("stabilized_by_s", None,
                                                                                             ge=0),
    )
    if (criteria.formation_within_m is None) != (criteria.formation_by_s is None):
        raise c.fail("formation_by_s", "formation_within_m and formation_by_s go together")
    c.done()
    top.done()

    mission = Mission(name=name, source=file, duration_s=duration_s, origin=origin, vehicles=vehicles,
                      algorithm=alg_name, params=None, schedule=schedule, leader=leader, sensing=sensing,
                      perception=perception, obstacles=obstacles, faults=faults, criteria=criteria,
                      description=description, raw=raw, autopilot_params=autopilot_params)
    validate_mission(mission)
    return dataclasses.replace(mission, params=_params(mission, alg, p))


def _params(m: Mission, alg: Any, p: dict[str, Any]) -> Any:
    """The algorithm's parameters: the file's, with k, still_m and heading_rad derived from the mission."""
    file = m.source
    try:
        params = params_from_mapping(alg.Params, p, where=f"{file}: algorithm.params")
        if hasattr(params, "k") and "k" not in p:
            params = params_from_mapping(alg.Params, {**p, "k": m.schedule.k}, where=f"{file}: algorithm.params")
    except ParameterError as exc:
        name = exc.parameter.removeprefix(f"{file}: ")
        if not name.startswith("algorithm.params"):  # a rule between fields, checked by the Params themselves
            name = f"algorithm.params.{name}"
        derived = f" (with k = {m.schedule.k} from schedule.k)" if "k" not in p and "k" in exc.rule else ""
        raise MissionError(file, name, exc.rule + derived) from None
    _check_free_k(m, "algorithm.params.k", getattr(params, "k", None))
    if m.schedule.kind == "free" and getattr(params, "model", "async") != "async":
        raise MissionError(file, "algorithm.params.model", f"free-running agents are asynchronous: must be 'async' "
                           f"(the detector's 2k rule), got {params.model!r}")
    names = {f.name for f in dataclasses.fields(params)}
    if m.sensing.noise_m > 0 and "still_m" in names and "still_m" not in p:
        # Algorithm 1 with noise (docs/thesis-notes.md): a motionless vehicle seems to move by about
        # sqrt(2)*sigma per axis between two Looks, hardly ever 6 sigma; the params check the rest
        still = STILL_SIGMAS * m.sensing.noise_m
        try:
            params = dataclasses.replace(params, still_m=still)
        except ParameterError as exc:
            raise MissionError(file, "sensing.noise_m", f"too large for the algorithm's failure detector: "
                               f"{STILL_SIGMAS:g} x noise = {still:g} m breaks {exc.parameter}: {exc.rule}") from None
    if m.leader.heading_deg is not None and "heading_rad" in names:
        # navigation heading (clockwise from north) -> thesis angle (counter-clockwise from east)
        params = dataclasses.replace(params, heading_rad=math.radians(90.0 - m.leader.heading_deg))
    try:
        alg.check(params, m.vehicles.count, sum(1 for f in m.faults if f.kind == "crash"))
    except ParameterError as exc:
        raise MissionError(file, f"algorithm.params.{exc.parameter}", exc.rule) from None
    return params


@contextlib.contextmanager
def _as_mission_error(file: str, prefix: str = "") -> Iterator[None]:
    """Turn a rule function's ParameterError into the mission's MissionError (field = prefix + its name)."""
    try:
        yield
    except ParameterError as exc:
        shown = "" if exc.value is None else f" (got {exc.value!r})"
        raise MissionError(file, f"{prefix}{exc.parameter}", f"{exc.rule}{shown}") from None


def validate_mission(m: Mission) -> None:
    """The rules between fields and the simulator's own rules (sim_vehicle.config), on a whole mission:
    MissionError naming the mission's field. parse_mission and with_overrides both end here."""
    file = m.source
    if not m.duration_s > 0:
        raise MissionError(file, "duration_s", f"must be > 0 (got {m.duration_s:g})")
    for i, f in enumerate(m.faults):
        if f.at_s > m.duration_s:
            raise MissionError(file, f"faults[{i}].at_s", f"is after the mission ends (duration_s = {m.duration_s:g})")
    with _as_mission_error(file, "origin."):
        origin = GeoPoint(m.origin.lat_deg, m.origin.lon_deg, m.origin.alt_m)
    s = m.schedule
    with _as_mission_error(file):
        check_k("schedule.k", s.k)
        check_rate("schedule.rate_hz", s.rate_hz)
        for name in ("rate_spread", "jitter", "arrive_share"):
            check_share(f"schedule.{name}", getattr(s, name))
        check_speedup("schedule.speedup", s.speedup)
        check_seed("schedule.seed", s.seed, used=len(m.faults))  # fault i draws with seed + i
        check_seed("vehicles.seed", m.vehicles.seed)
        check_sensing("sensing.range_m", math.inf if m.sensing.range_m is None else m.sensing.range_m,
                      "sensing.noise_m", m.sensing.noise_m)
        check_altitude("vehicles.altitude_m", m.vehicles.altitude_m)
        p = m.perception
        check_perception("perception", p.source, p.look, p.rate_hz, p.latency_ms, p.loss,
                         math.inf if p.range_m is None else p.range_m)
    _check_perception(m)
    with _as_mission_error(file):
        _check_look_wait(m.perception)
    _check_free_k(m, "schedule.k", s.k)
    with _as_mission_error(file, "vehicles."):
        starts = m.vehicles.positions()  # a random layout that cannot be placed: ParameterError("layout")
    start_field = (lambda i: f"vehicles.start[{i}]") if m.vehicles.start else (lambda i: "vehicles.spacing_m")
    with _as_mission_error(file):
        check_starts(starts, m.obstacles, VehicleSpec().radius_m, start_field, lambda k: f"obstacles[{k}]")
        check_homes(origin, thesis_to_ned(starts), start_field)


def _check_perception(m: Mission) -> None:
    """The rules between `[perception]` and the rest of the mission."""
    p, file = m.perception, m.source
    if not p.telemetry:
        for name, value, default in (("look", p.look, "scheduler"), ("dialect", p.dialect, True)):
            if value != default:
                raise MissionError(file, f"perception.{name}", 'applies to source = "telemetry" only')
        return
    if m.schedule.lockstep:
        raise MissionError(file, "schedule.lockstep", "cannot serve telemetry perception: a Look waits for fixes "
                           "sent after it began, and a lockstep clock waits for the Look's answer")
    gap_s = 1.0 / p.rate_hz + p.latency_ms / 1000.0
    if not (math.isfinite(p.silence_s) and p.silence_s >= 2 * gap_s):
        raise MissionError(file, "perception.silence_s", f"must be at least twice a fix's period plus latency "
                           f"({2 * gap_s:g} s), or correct vehicles fall silent between fixes (got {p.silence_s:g})")
    if p.look == "own-clock" and m.schedule.kind != "free":
        raise MissionError(file, "perception.look", 'own-clock Looks take the rates of schedule kind = "free" '
                           f"(got kind = {m.schedule.kind!r}); the simulator's schedules need look = \"scheduler\"")
    if not p.dialect and p.look != "own-clock":
        raise MissionError(file, "perception.dialect", 'false needs look = "own-clock" (FLOCK_LOOK is our dialect)')
    if not p.dialect and any(f.kind == "corrupt" for f in m.faults):
        raise MissionError(file, "perception.dialect", "false leaves no way to send corrupt faults (FLOCK_AGENT_FAULT)")
    if m.sensing.noise_m > 0 or m.sensing.range_m is not None:
        raise MissionError(file, "sensing", "is the simulator's sensor; with telemetry, the radio's range is "
                           "perception.range_m (fixes carry no sensor noise)")


def _check_free_k(m: Mission, name: str, k: int | None) -> None:
    """With free-running agents, k (and so Algorithm 1's threshold) may not be below what the rates imply."""
    s, p, file = m.schedule, m.perception, m.source
    if s.kind != "free" or s.allow_unsound_k or k is None:
        return
    with _as_mission_error(file, "schedule."):
        bound = agent_k(s, p)
        t_min, t_max = agent_look_intervals_s(s, p)
    if k >= bound:
        return
    wait = (f", each interval with a telemetry Look's wait for news ({look_waits_s(p)[0]:g} to "
            f"{look_waits_s(p)[1]:g} s: perception.latency_ms, silence_s, look_wait_s)" if p.own_clock else "")
    raise MissionError(file, name, f"is {k}, below the k = {bound} that free-running agents at rate_hz = "
                       f"{s.rate_hz:g}, rate_spread = {s.rate_spread:g}, jitter = {s.jitter:g}{wait} can realize: "
                       f"ceil(T_max / T_min) = ceil({t_max:.4f} / {t_min:.4f}) (Definition 8; with a smaller k "
                       f"Algorithm 1 suspects correct robots). Leave k out to use the bound, or set "
                       f"schedule.allow_unsound_k = true to measure what happens")


_OVERRIDES = {"speedup": ("schedule", "speedup", "--speedup"), "lockstep": ("schedule", "lockstep", "--lockstep"),
              "duration_s": (None, "duration_s", "--duration")}


def with_overrides(m: Mission, **changes: Any) -> Mission:
    """`m` with the non-None command-line overrides (speedup, lockstep, duration_s) applied and the
    mission validated again; MissionError naming the flag and the field it overrides."""
    given = {k: v for k, v in changes.items() if v is not None}
    unknown = sorted(set(given) - set(_OVERRIDES))
    if unknown:
        raise TypeError(f"with_overrides: no override {unknown[0]!r}; known: {', '.join(_OVERRIDES)}")
    schedule = dataclasses.replace(m.schedule, **{k: v for k, v in given.items() if _OVERRIDES[k][0] == "schedule"})
    out = dataclasses.replace(m, schedule=schedule, **{k: v for k, v in given.items() if _OVERRIDES[k][0] is None})
    try:
        validate_mission(out)
    except MissionError as exc:
        for key in given:
            table, name, flag = _OVERRIDES[key]
            if exc.field == (f"{table}.{name}" if table else name):
                raise MissionError(m.source, f"{flag} (overrides {exc.field})", exc.rule) from None
        raise
    return out


def speedup_arg(text: str) -> float:
    """argparse type of a --speedup flag: a number by the simulator's speed-up rule, or max / inf."""
    try:
        value = math.inf if text.strip().lower() in ("max", "inf") else float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number or 'max': {text!r}") from None
    try:
        check_speedup("--speedup", value)
    except ParameterError as exc:
        raise argparse.ArgumentTypeError(f"{exc.rule} (got {text})") from None
    return value


def _obstacle(file: str, i: int, raw: Any) -> Obstacle:
    if not isinstance(raw, dict):
        raise MissionError(file, f"obstacles[{i}]", "must be a table")
    r = _Reader(file, raw, f"obstacles[{i}].")
    kind = r.choice("type", ("disc", "polygon"))
    try:
        if kind == "disc":
            center = r.get("center", list)
            if len(center) != 2 or not all(isinstance(c, int | float) and not isinstance(c, bool) for c in center):
                raise r.fail("center", "must be [east_m, north_m]")
            ob: Obstacle = Disc((float(center[0]), float(center[1])), r.number("radius_m", gt=0))
        else:
            ob = ConvexPolygon(r.points("vertices"))
    except ParameterError as exc:
        raise MissionError(file, f"obstacles[{i}].{exc.parameter.removeprefix('obstacle.')}", exc.rule) from None
    r.done()
    return ob


def _fault(file: str, i: int, raw: Any, count: int) -> Fault:
    if not isinstance(raw, dict):
        raise MissionError(file, f"faults[{i}]", "must be a table")
    r = _Reader(file, raw, f"faults[{i}].")
    kind = r.choice("kind", FAULT_KINDS)
    at_s = r.number("at_s", ge=0)
    vehicle = r.get("vehicle", (int, str), None)
    if isinstance(vehicle, str) and vehicle != "leader":
        raise r.fail("vehicle", 'must be a vehicle index or "leader"')
    if isinstance(vehicle, int) and not 0 <= vehicle < count:
        raise r.fail("vehicle", f"must be in 0..{count - 1} (got {vehicle})")
    by_sysid = r.integer("sysid", None, ge=1)  # the name ground stations show: vehicle index + 1
    if by_sysid is not None:
        if vehicle is not None:
            raise r.fail("sysid", "give vehicle (an index) or sysid, not both")
        if count > UNIQUE_SYSIDS:
            raise r.fail("sysid", f"names one vehicle only in a swarm of up to {UNIQUE_SYSIDS}; use vehicle (index)")
        if by_sysid > count:
            raise r.fail("sysid", f"must be in 1..{count} (got {by_sysid})")
        vehicle = by_sysid - 1
    vehicles = tuple(r.get("vehicles", list, []))
    if any(not isinstance(x, int) or not 0 <= x < count for x in vehicles):
        raise r.fail("vehicles", f"must be indexes in 0..{count - 1}")
    end_s = r.number("end_s", None, gt=at_s)
    case = r.integer("case", None, ge=1)
    link = r.choice("link", LINKS, "both")
    fault = Fault(kind=kind, at_s=at_s, vehicle=vehicle, vehicles=vehicles, end_s=end_s, case=case, link=link,
                  drop=r.number("drop", 1.0, ge=0, le=1), delay_ms=r.number("delay_ms", 0.0, ge=0))
    if kind in ("crash", "agent_kill", "link_loss") and vehicle is None:
        raise r.fail("vehicle", f"a {kind} fault needs a vehicle (its index, \"leader\") or a sysid")
    if kind == "corrupt":
        if case is None or case > 4:
            raise r.fail("case", "a corrupt fault needs case 1..4 (thesis 6.2)")
        if end_s is None:
            raise r.fail("end_s", "a corrupt fault needs end_s (t_GST)")
    if kind == "link_loss" and end_s is None:
        raise r.fail("end_s", "a link_loss fault needs end_s")
    r.done()
    return fault
