"""Simulator settings: defaults, the world file (TOML) and their validation, in one place.

Every field of the world file is documented in `sim_vehicle/README.md`. Bad input raises
ParameterError naming the file, the field and the rule, before anything is started.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from flock_mav.config_file import MISSING, FileFieldError, read_toml
from flock_mav.errors import ParameterError
from flock_mav.obstacles import ConvexPolygon, Disc, Obstacle, distance
from flock_mav.protocol.frames import ned_to_thesis
from flock_mav.protocol.geodesy import GeoPoint, TangentPlane
from flock_mav.protocol.ports import DEFAULT_BASE_PORT, LOCALHOST, companion_port, swarm_port
from sim_vehicle.param_file import check_value, params_table

DEFAULT_ORIGIN = GeoPoint(-35.363261, 149.165230, 584.0)
"""ArduPilot SITL's default home (CMAC, Canberra)."""

SCHEDULES = ("free", "fsync", "ssync", "async")
LAYOUTS = ("grid", "line", "circle")
STARTS = ("ground", "hover")
ALTITUDE_MIN_M = 1.0
ALTITUDE_MAX_M = 100.0
"""Flight altitude above home, metres: the simulated vehicles' ceiling and floor."""
RATE_MAX_HZ = 100.0
"""Highest activation rate per vehicle."""
PERCEPTION_SOURCES = ("sensor", "telemetry")
"""sensor: the simulator's FLOCK_SNAPSHOT; telemetry: the swarm radio's GLOBAL_POSITION_INT fixes."""
LOOK_TRIGGERS = ("scheduler", "own-clock")
"""With telemetry: the simulator's scheduler sends FLOCK_LOOK, or each agent Looks on its own clock."""
RADIO_LATENCY_MAX_MS = 10_000.0


# -- world rules: one function per fact, raising ParameterError(name, rule, value). The checks below
# and mission validation (flock_mav.mission.spec) call the same functions with their own field
# names, so a mission that validates is a world this simulator accepts.
def check_altitude(name: str, altitude_m: float) -> None:
    """Flight altitude above home within [ALTITUDE_MIN_M, ALTITUDE_MAX_M]."""
    if not (math.isfinite(altitude_m) and ALTITUDE_MIN_M <= altitude_m <= ALTITUDE_MAX_M):
        raise ParameterError(name, f"must be within [{ALTITUDE_MIN_M:g}, {ALTITUDE_MAX_M:g}] m", altitude_m)


def check_rate(name: str, rate_hz: float) -> None:
    """Activation rate per vehicle within (0, RATE_MAX_HZ]."""
    if not (math.isfinite(rate_hz) and 0 < rate_hz <= RATE_MAX_HZ):
        raise ParameterError(name, f"must be within (0, {RATE_MAX_HZ:g}] Hz", rate_hz)


def check_share(name: str, share: float) -> None:
    """A share of an interval, a rate or a length (jitter, rate_spread, arrive_share) within [0, 1)."""
    if not (math.isfinite(share) and 0 <= share < 1):
        raise ParameterError(name, "must be within [0, 1)", share)


def check_k(name: str, k: int) -> None:
    """k of the k-bounded schedules: an integer >= 1."""
    if not (isinstance(k, int) and not isinstance(k, bool) and k >= 1):
        raise ParameterError(name, "must be an integer >= 1", k)


SEED_LIMIT = 2**32
"""Seeds are 32-bit: FLOCK_AGENT_FAULT carries one as uint32 (numpy alone would take any size)."""


def check_seed(name: str, seed: int, used: int = 1) -> None:
    """A seed and the `used - 1` seeds after it (one per fault that derives its own) in [0, 2^32)."""
    if not 0 <= seed <= SEED_LIMIT - max(1, used):
        raise ParameterError(name, f"must be in [0, 2^32{f' - {used - 1}' if used > 1 else ''})", seed)


def check_speedup(name: str, speedup: float) -> None:
    """Sim seconds per wall second: > 0, math.inf for as fast as possible."""
    if not speedup > 0:  # also refuses NaN
        raise ParameterError(name, "must be > 0 (or inf / max: as fast as possible)", speedup)


def check_sensing(range_name: str, range_m: float, noise_name: str, noise_m: float) -> None:
    """Sensor range > 0 (math.inf: unlimited) and noise finite and >= 0, metres."""
    if not range_m > 0:
        raise ParameterError(range_name, "must be > 0 (inf for unlimited)", range_m)
    if not (math.isfinite(noise_m) and noise_m >= 0):
        raise ParameterError(noise_name, "must be finite and >= 0", noise_m)


def check_perception(table: str, source: str, look: str, rate_hz: float, latency_ms: float, loss: float,
                     range_m: float) -> None:
    """The perception table: source and Look trigger known, radio rate as an activation rate, latency
    within [0, RADIO_LATENCY_MAX_MS] ms, loss a probability below 1, range > 0 (inf: everyone);
    field names are `table`.FIELD."""
    if source not in PERCEPTION_SOURCES:
        raise ParameterError(f"{table}.source", f"must be one of {', '.join(PERCEPTION_SOURCES)}", source)
    if look not in LOOK_TRIGGERS:
        raise ParameterError(f"{table}.look", f"must be one of {', '.join(LOOK_TRIGGERS)}", look)
    check_rate(f"{table}.rate_hz", rate_hz)
    if not (math.isfinite(latency_ms) and 0 <= latency_ms <= RADIO_LATENCY_MAX_MS):
        raise ParameterError(f"{table}.latency_ms", f"must be within [0, {RADIO_LATENCY_MAX_MS:g}] ms", latency_ms)
    if not (math.isfinite(loss) and 0 <= loss < 1):
        raise ParameterError(f"{table}.loss", "must be a probability within [0, 1)", loss)
    if not range_m > 0:
        raise ParameterError(f"{table}.range_m", "must be > 0 (inf for unlimited)", range_m)


def check_homes(origin: GeoPoint, starts_ne: np.ndarray, start_field: Callable[[int], str]) -> None:
    """Every vehicle's home (its start, NED metres about `origin`) a valid GeoPoint: the autopilot
    reports it and the agent works about it."""
    lat, lon, _ = TangentPlane(origin).to_global(*np.asarray(starts_ne, dtype=np.float64).reshape(-1, 2).T)
    for i, (la, lo) in enumerate(zip(np.atleast_1d(lat), np.atleast_1d(lon), strict=True)):
        try:
            GeoPoint(float(la), float(lo), origin.alt_m)
        except ParameterError as exc:
            raise ParameterError(start_field(i), f"vehicle {i}'s home (lat {float(la):.6f}, lon {float(lo):.6f}) "
                                 f"is out of range: {exc.parameter} {exc.rule}") from None


def check_starts(starts_xy: np.ndarray, obstacles: Sequence[Obstacle], radius_m: float,
                 start_field: Callable[[int], str], obstacle_field: Callable[[int], str]) -> None:
    """Starts (thesis frame x east, y north, (n, 2) metres) finite, no two vehicles of radius
    `radius_m` overlapping and none touching an obstacle; the field callables name vehicle i's start
    and obstacle k in the caller's terms."""
    pos = np.asarray(starts_xy, dtype=np.float64).reshape(-1, 2)
    bad = np.flatnonzero(~np.isfinite(pos).all(axis=1))
    if len(bad):
        raise ParameterError(start_field(int(bad[0])), "must be finite", pos[bad[0]].tolist())
    if len(pos) > 1:
        d = np.sqrt(((pos[:, None, :] - pos[None, :, :]) ** 2).sum(-1))
        d[np.triu_indices(len(pos))] = np.inf  # each pair once, as (later j, earlier i)
        j, i = np.unravel_index(int(np.argmin(d)), d.shape)
        if d[j, i] < 2 * radius_m:
            raise ParameterError(start_field(int(j)), f"vehicles {i} and {j} overlap at the start: "
                                 f"{d[j, i]:.3g} m apart, less than 2 x radius {radius_m:g} m")
    for k, ob in enumerate(obstacles):
        for i, p in enumerate(pos):
            gap = distance(ob, p)
            if gap < radius_m:
                raise ParameterError(obstacle_field(k), f"vehicle {i} starts {gap:.3g} m from it, within the "
                                     f"vehicle radius {radius_m:g} m: it would collide at take-off")


@dataclass(frozen=True)
class VehicleSpec:
    """Body of every vehicle: a small quadcopter (about 0.5 m across, 1.5 kg)."""

    radius_m: float = 0.25
    mass_kg: float = 1.5
    height_m: float = 0.3
    """Two vehicles interact only when their altitudes differ by less than this."""
    elasticity: float = 0.6
    drag_kg_s: float = 0.4
    """Linear aerodynamic drag: force = drag * (wind velocity - body velocity)."""


@dataclass(frozen=True)
class Wind:
    """Steady wind blowing from `from_deg` (clockwise from north), with Gaussian gusts."""

    speed_m_s: float = 0.0
    from_deg: float = 0.0
    gust_m_s: float = 0.0


@dataclass(frozen=True)
class Sensing:
    """The neighbour sensor: range (inf = everything) and Gaussian noise per axis, metres."""

    range_m: float = math.inf
    noise_m: float = 0.0


@dataclass(frozen=True)
class Perception:
    """How agents see their neighbours (sim_vehicle/README.md, Perception).

    sensor: FLOCK_SNAPSHOT from the schedule (the thesis-exact option). telemetry: the swarm radio
    carries each vehicle's GLOBAL_POSITION_INT to every other vehicle within range_m at rate_hz,
    latency_ms late, each fix lost with probability loss; Looks are FLOCK_LOOK from the schedule
    (look = scheduler) or the agents' own (own-clock: the simulator activates nobody).
    dialect = false: no FLOCK_* message goes out on any companion link (a stock autopilot's view).
    """

    source: str = "sensor"
    look: str = "scheduler"
    rate_hz: float = 10.0
    latency_ms: float = 0.0
    loss: float = 0.0
    range_m: float = math.inf
    dialect: bool = True

    @property
    def telemetry(self) -> bool:
        """Whether agents see through the swarm radio."""
        return self.source == "telemetry"


@dataclass(frozen=True)
class Schedule:
    """When agents look (see scheduler.py): the model, rates, k and timeouts.

    require_agent: activate a vehicle only while its onboard agent's HEARTBEAT says ACTIVE.
    """

    model: str = "free"
    rate_hz: float = 2.0
    rate_spread: float = 0.0
    """free: vehicle i's own rate is rate_hz * (1 + rate_spread * u_i), u_i uniform in [-1, 1]."""
    jitter: float = 0.2
    k: int = 1
    answer_timeout_s: float = 2.0
    """Wall seconds an activation may stay unanswered before it is a straggler."""
    resend_s: float = 0.1
    """Wall seconds after which an unanswered snapshot is sent again, unchanged (0: never)."""
    move_timeout_s: float = 10.0
    arrive_radius_m: float = 0.2
    arrive_share: float = 0.0
    """> 0: a Move also has to come within this share of its own length of the target (at least
    ARRIVE_MIN_M), so that a Move shorter than arrive_radius_m is really flown; 0: arrive_radius_m only."""
    arrive_speed_m_s: float = 0.3
    require_agent: bool = True


@dataclass(frozen=True)
class Security:
    """Who may fly the vehicles (flock_mav/protocol/link_security.py, docs/security.md).

    signing_key: the 32-byte secret every vehicle link signs and verifies with (None: unsigned);
    unsigned_ground: ground links stay unsigned (MAVSDK 4 cannot sign) but pinned to one paired
    station; sysid_enforce / sysid_mygcs: ArduPilot's SYSID_ENFORCE and SYSID_MYGCS; control_token:
    every control request must carry it (None: the loopback control interface takes any local
    client); insecure: allow a non-loopback `bind` without signing; storage: the vehicles' storage
    folder, where a key set by SETUP_SIGNING is kept (links.KeyStore; None: in memory only).
    """

    signing_key: bytes | None = field(default=None, repr=False)
    unsigned_ground: bool = False
    sysid_enforce: bool = False
    sysid_mygcs: int = 255
    control_token: str | None = field(default=None, repr=False)
    insecure: bool = False
    storage: Path | None = None


def refuse_unsigned_exposure(bind: str, insecure: bool, why_unsigned: str, remedy: str) -> None:
    """The one rule for exposure: unsigned vehicles on a non-loopback address let anyone on the network
    fly them, so that is refused (ParameterError on `bind`) unless --insecure accepts it."""
    if not is_loopback(bind) and not insecure:
        raise ParameterError("bind", f"a non-loopback address {why_unsigned} lets anyone on the network fly "
                             f"the vehicles; {remedy}, or --insecure to accept that", bind)


def is_loopback(address: str) -> bool:
    """Whether a bind address reaches only this host (127.0.0.0/8, ::1, localhost)."""
    import ipaddress

    if address == "localhost":
        return True
    try:
        return ipaddress.ip_address(address).is_loopback
    except ValueError:
        return False


@dataclass(frozen=True)
class SimConfig:
    """Everything one simulator run needs. Positions are world NED metres about `origin`."""

    count: int = 1
    origin: GeoPoint = DEFAULT_ORIGIN
    starts_ne: tuple[tuple[float, float], ...] = ()
    layout: str = "grid"
    spacing_m: float = 5.0
    start: str = "ground"
    start_altitude_m: float = 10.0
    vehicle: VehicleSpec = field(default_factory=VehicleSpec)
    obstacles: tuple[Obstacle, ...] = ()
    wind: Wind = field(default_factory=Wind)
    sensing: Sensing = field(default_factory=Sensing)
    schedule: Schedule = field(default_factory=Schedule)
    perception: Perception = field(default_factory=Perception)
    physics_hz: int = 400
    control_hz: int = 50
    truth_rate_hz: float = 10.0
    seed: int = 0
    speedup: float = 1.0
    """Sim seconds per wall second; math.inf runs as fast as possible."""
    lockstep: bool = False
    base_port: int = DEFAULT_BASE_PORT
    """0: every port chosen by the OS (see the ready file for which)."""
    bind: str = LOCALHOST
    outs: tuple[tuple[str, int], ...] = ()
    truth_tlog: Path | None = None
    link_tlog_dir: Path | None = None
    ready_file: Path | None = None
    duration_s: float | None = None
    start_paused: bool = False
    security: Security = field(default_factory=Security)
    params: tuple[tuple[str, float], ...] = ()
    """Autopilot parameters set on every vehicle at start ([params], then --defaults files)."""

    def __post_init__(self) -> None:
        _check(self)

    def start_positions(self) -> np.ndarray:
        """(count, 2) world north, east of each vehicle's start (= its home)."""
        if self.starts_ne:
            return np.asarray(self.starts_ne, dtype=np.float64).reshape(-1, 2)
        n, s = self.count, self.spacing_m
        idx = np.arange(n)
        if self.layout == "line":
            return np.column_stack((np.zeros(n), idx * s))
        if self.layout == "circle":
            radius = max(s, s * n / (2 * math.pi))
            a = 2 * math.pi * idx / n
            return np.column_stack((radius * np.cos(a), radius * np.sin(a)))
        cols = math.ceil(math.sqrt(n))
        return np.column_stack(((idx // cols) * s, (idx % cols) * s))


def _check(c: SimConfig) -> None:
    def bad(name: str, rule: str, value: object) -> ParameterError:
        return ParameterError(name, rule, value)

    if not (isinstance(c.count, int) and 1 <= c.count <= 2000):
        raise bad("count", "must be an integer in [1, 2000]", c.count)
    check_seed("seed", c.seed)
    for name, value in c.params:
        check_value(name, value, f"params.{name}")
    if c.starts_ne and len(c.starts_ne) != c.count:
        raise bad("vehicles.positions_ne_m", f"must list exactly count = {c.count} positions", len(c.starts_ne))
    if c.layout not in LAYOUTS:
        raise bad("vehicles.layout", f"must be one of {', '.join(LAYOUTS)}", c.layout)
    if c.start not in STARTS:
        raise bad("vehicles.start", f"must be one of {', '.join(STARTS)}", c.start)
    _positive(bad, "vehicles.spacing_m", c.spacing_m)
    check_altitude("vehicles.altitude_m", c.start_altitude_m)
    v = c.vehicle
    _positive(bad, "vehicles.radius_m", v.radius_m)
    _positive(bad, "vehicles.mass_kg", v.mass_kg)
    _positive(bad, "vehicles.height_m", v.height_m)
    if not (0.0 <= v.elasticity <= 1.0):
        raise bad("vehicles.elasticity", "must be within [0, 1]", v.elasticity)
    if not (math.isfinite(v.drag_kg_s) and v.drag_kg_s >= 0):
        raise bad("vehicles.drag_kg_s", "must be finite and >= 0", v.drag_kg_s)
    for name, value in (("wind.speed_m_s", c.wind.speed_m_s), ("wind.gust_m_s", c.wind.gust_m_s)):
        if not (math.isfinite(value) and 0 <= value <= 30):
            raise bad(name, "must be within [0, 30] m/s", value)
    if not math.isfinite(c.wind.from_deg):
        raise bad("wind.from_deg", "must be finite", c.wind.from_deg)
    check_sensing("sensing.range_m", c.sensing.range_m, "sensing.noise_m", c.sensing.noise_m)
    p = c.perception
    check_perception("perception", p.source, p.look, p.rate_hz, p.latency_ms, p.loss, p.range_m)
    if not isinstance(p.dialect, bool):
        raise bad("perception.dialect", "must be true or false", p.dialect)
    if p.telemetry and c.lockstep:
        raise bad("lockstep", "cannot serve telemetry perception: an agent's Look waits for fixes sent after it "
                  "began, and a lockstep clock waits for the agent's answer", True)
    s = c.schedule
    if s.model not in SCHEDULES:
        raise bad("schedule.model", f"must be one of {', '.join(SCHEDULES)}", s.model)
    check_rate("schedule.rate_hz", s.rate_hz)
    for name in ("rate_spread", "jitter", "arrive_share"):
        check_share(f"schedule.{name}", getattr(s, name))
    check_k("schedule.k", s.k)
    for name in ("answer_timeout_s", "move_timeout_s", "arrive_radius_m", "arrive_speed_m_s"):
        _positive(bad, f"schedule.{name}", getattr(s, name))
    if not (math.isfinite(s.resend_s) and s.resend_s >= 0):
        raise bad("schedule.resend_s", "must be finite and >= 0 (0: never resend)", s.resend_s)
    if not (isinstance(c.control_hz, int) and 10 <= c.control_hz <= 1000 and 1_000_000 % c.control_hz == 0):
        raise bad("physics.control_hz", "must be an integer in [10, 1000] dividing 1000000", c.control_hz)
    if not (isinstance(c.physics_hz, int) and c.physics_hz % c.control_hz == 0 and c.physics_hz <= 4000):
        raise bad("physics.hz", f"must be a multiple of control_hz ({c.control_hz}) and <= 4000", c.physics_hz)
    if not (math.isfinite(c.truth_rate_hz) and 0 < c.truth_rate_hz <= c.control_hz):
        raise bad("truth.rate_hz", f"must be within (0, control_hz = {c.control_hz}]", c.truth_rate_hz)
    check_speedup("speedup", c.speedup)
    if not (isinstance(c.base_port, int) and (c.base_port == 0 or 1024 <= c.base_port <= 65535)):
        raise bad("base_port", "must be 0 (automatic) or within [1024, 65535]", c.base_port)
    top = swarm_port if c.perception.telemetry else companion_port
    if c.base_port and top(c.base_port, c.count - 1) > 65535:
        raise bad("base_port", f"leaves no room for {c.count} vehicles below port 65535", c.base_port)
    sec = c.security
    if not (isinstance(sec.sysid_mygcs, int) and 1 <= sec.sysid_mygcs <= 255):
        raise bad("sysid_mygcs", "must be a system id in [1, 255]", sec.sysid_mygcs)
    if sec.signing_key is None:
        refuse_unsigned_exposure(c.bind, sec.insecure, "without --signing-key", "add --signing-key FILE")
    if c.duration_s is not None and not (c.duration_s > 0):
        raise bad("duration_s", "must be > 0", c.duration_s)
    start_field = (lambda i: f"vehicles.positions_ne_m[{i}]") if c.starts_ne else (lambda i: "vehicles.spacing_m")
    check_starts(ned_to_thesis(c.start_positions()), c.obstacles, v.radius_m, start_field, lambda k: f"obstacles[{k}]")
    check_homes(c.origin, c.start_positions(), start_field)


def _positive(bad: Any, name: str, value: float) -> None:
    if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
        raise bad(name, "must be a finite number > 0", value)


def load_world(path: str | Path, **overrides: Any) -> SimConfig:
    """The config described by world file `path`, with keyword `overrides` (CLI flags) applied last."""
    p = Path(path)
    try:
        data = read_toml(p)
    except FileFieldError as exc:
        raise ParameterError(str(p), "world file not found" if exc.rule == MISSING
                             else f"not a readable TOML file: {exc.rule}") from None
    try:
        return world_from_mapping(data, **overrides)
    except ParameterError as exc:
        raise ParameterError(f"{p}: {exc.parameter}", exc.rule, exc.value) from None


_SECTIONS = {
    "seed",
    "origin",
    "vehicles",
    "obstacles",
    "wind",
    "sensing",
    "schedule",
    "perception",
    "physics",
    "truth",
    "duration_s",
    "params",
}


def world_from_mapping(data: dict[str, Any], **overrides: Any) -> SimConfig:
    """The config of a parsed world file (see sim_vehicle/README.md), with `overrides` applied."""
    unknown = sorted(set(data) - _SECTIONS)
    if unknown:
        raise ParameterError(unknown[0], f"unknown section or key; known: {', '.join(sorted(_SECTIONS))}")
    kw: dict[str, Any] = {}
    if "seed" in data:
        kw["seed"] = _int(data["seed"], "seed")
    if "duration_s" in data:
        kw["duration_s"] = _float(data["duration_s"], "duration_s")
    if "origin" in data:
        o = _table(data["origin"], "origin", {"lat_deg", "lon_deg", "alt_m"})
        kw["origin"] = GeoPoint(
            _float(o.get("lat_deg", DEFAULT_ORIGIN.lat_deg), "origin.lat_deg"),
            _float(o.get("lon_deg", DEFAULT_ORIGIN.lon_deg), "origin.lon_deg"),
            _float(o.get("alt_m", DEFAULT_ORIGIN.alt_m), "origin.alt_m"),
        )
    vehicle_keys = {
        "count",
        "layout",
        "spacing_m",
        "positions_ne_m",
        "start",
        "altitude_m",
        "radius_m",
        "mass_kg",
        "height_m",
        "elasticity",
        "drag_kg_s",
    }
    v = _table(data.get("vehicles", {}), "vehicles", vehicle_keys)
    if "count" in v:
        kw["count"] = _int(v["count"], "vehicles.count")
    if "layout" in v:
        kw["layout"] = str(v["layout"])
    if "spacing_m" in v:
        kw["spacing_m"] = _float(v["spacing_m"], "vehicles.spacing_m")
    if "start" in v:
        kw["start"] = str(v["start"])
    if "altitude_m" in v:
        kw["start_altitude_m"] = _float(v["altitude_m"], "vehicles.altitude_m")
    if "positions_ne_m" in v:
        kw["starts_ne"] = tuple(_pair(p, f"vehicles.positions_ne_m[{k}]") for k, p in enumerate(v["positions_ne_m"]))
        kw.setdefault("count", len(kw["starts_ne"]))
    body = {
        k: _float(v[k], f"vehicles.{k}")
        for k in ("radius_m", "mass_kg", "height_m", "elasticity", "drag_kg_s")
        if k in v
    }
    if body:
        kw["vehicle"] = VehicleSpec(**body)
    obstacles = data.get("obstacles", [])
    if not isinstance(obstacles, list):
        raise ParameterError("obstacles", "must be an array of tables ([[obstacles]])")
    kw["obstacles"] = tuple(_obstacle(o, f"obstacles[{k}]") for k, o in enumerate(obstacles))
    if "wind" in data:
        w = _table(data["wind"], "wind", {"speed_m_s", "from_deg", "gust_m_s"})
        kw["wind"] = Wind(**{k: _float(x, f"wind.{k}") for k, x in w.items()})
    if "sensing" in data:
        s = _table(data["sensing"], "sensing", {"range_m", "noise_m"})
        kw["sensing"] = Sensing(**{k: _float(x, f"sensing.{k}") for k, x in s.items()})
    if "schedule" in data:
        names = set(Schedule.__dataclass_fields__)
        s = _table(data["schedule"], "schedule", names)
        vals: dict[str, Any] = {}
        for k, x in s.items():
            if k == "model":
                vals[k] = str(x)
            elif k == "k":
                vals[k] = _int(x, "schedule.k")
            elif k == "require_agent":
                if not isinstance(x, bool):
                    raise ParameterError("schedule.require_agent", "must be true or false", x)
                vals[k] = x
            else:
                vals[k] = _float(x, f"schedule.{k}")
        kw["schedule"] = Schedule(**vals)
    if "perception" in data:
        pe = _table(data["perception"], "perception", set(Perception.__dataclass_fields__))
        pv: dict[str, Any] = {}
        for k, x in pe.items():
            if k in ("source", "look"):
                pv[k] = str(x)
            elif k == "dialect":
                if not isinstance(x, bool):
                    raise ParameterError("perception.dialect", "must be true or false", x)
                pv[k] = x
            else:
                pv[k] = _float(x, f"perception.{k}")
        kw["perception"] = Perception(**pv)
    if "physics" in data:
        ph = _table(data["physics"], "physics", {"hz", "control_hz"})
        if "hz" in ph:
            kw["physics_hz"] = _int(ph["hz"], "physics.hz")
        if "control_hz" in ph:
            kw["control_hz"] = _int(ph["control_hz"], "physics.control_hz")
    if "truth" in data:
        tr = _table(data["truth"], "truth", {"rate_hz"})
        if "rate_hz" in tr:
            kw["truth_rate_hz"] = _float(tr["rate_hz"], "truth.rate_hz")
    if "params" in data:
        kw["params"] = params_table(data["params"])
    kw.update({k: x for k, x in overrides.items() if x is not None})
    if overrides.get("count") is not None and "starts_ne" in kw and len(kw["starts_ne"]) != kw["count"]:
        raise ParameterError("count", "differs from the number of vehicles.positions_ne_m", kw["count"])
    return SimConfig(**kw)


def with_overrides(config: SimConfig, **overrides: Any) -> SimConfig:
    """`config` with the non-None `overrides` replaced (validated again)."""
    return replace(config, **{k: v for k, v in overrides.items() if v is not None})


def _table(value: Any, name: str, allowed: set[str]) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise ParameterError(name, "must be a table")
    unknown = sorted(set(value) - allowed)
    if unknown:
        raise ParameterError(f"{name}.{unknown[0]}", f"unknown key; known: {', '.join(sorted(allowed))}")
    return value


def _float(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        if isinstance(value, str) and value.lower() in ("inf", "infinity"):
            return math.inf
        raise ParameterError(name, "must be a number", value)
    return float(value)


def _int(value: Any, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ParameterError(name, "must be an integer", value)
    return int(value)


def _pair(value: Any, name: str) -> tuple[float, float]:
    if not (isinstance(value, list | tuple) and len(value) == 2):
        raise ParameterError(name, "must be [north_m, east_m]", value)
    return _float(value[0], name), _float(value[1], name)


def _obstacle(value: Any, name: str) -> Obstacle:
    """A world-file obstacle (NED fields) as a shared obstacle shape (thesis frame: x east, y north)."""
    if not isinstance(value, dict):
        raise ParameterError(name, "must be a table")
    kind = value.get("kind")
    if kind == "disc":
        o = _table(value, name, {"kind", "north_m", "east_m", "radius_m"})
        north, east = (
            _float(o.get("north_m", 0.0), f"{name}.north_m"),
            _float(o.get("east_m", 0.0), f"{name}.east_m"),
        )
        x, y = ned_to_thesis(np.array([north, east]))
        try:
            return Disc((float(x), float(y)), _float(o.get("radius_m"), f"{name}.radius_m"))
        except ParameterError as exc:
            raise ParameterError(f"{name}.radius_m", exc.rule, exc.value) from None
    if kind == "polygon":
        o = _table(value, name, {"kind", "vertices_ne_m"})
        verts = o.get("vertices_ne_m")
        if not isinstance(verts, list):
            raise ParameterError(f"{name}.vertices_ne_m", "must be a list of [north_m, east_m]", verts)
        pairs = [_pair(p, f"{name}.vertices_ne_m[{k}]") for k, p in enumerate(verts)]
        xy = ned_to_thesis(np.array(pairs)) if pairs else np.zeros((0, 2))
        try:
            return ConvexPolygon(tuple((float(x), float(y)) for x, y in xy))
        except ParameterError as exc:
            raise ParameterError(f"{name}.vertices_ne_m", exc.rule, exc.value) from None
    raise ParameterError(f"{name}.kind", "must be disc or polygon", kind)
