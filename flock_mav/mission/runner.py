"""`flock-mav run MISSION`: fly a mission in SITL, end to end, and leave a run folder behind.

Starts the simulator and one agent process per vehicle, flies the ground-station side through
MAVSDK (connect, health, arm, take off, hand over to the agents), injects the mission's faults at
their times, lands the survivors at the end and stops everything it started. Mission time 0 is the
handover: the moment every vehicle is at mission altitude and every agent says ACTIVE.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import json
import os
import shutil
import socket
import sys
import time
from collections.abc import Callable, Coroutine
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from flock_mav.errors import FlockMavError
from flock_mav.mission import live as live_figures
from flock_mav.mission.attach import attach_lines
from flock_mav.mission.control import AsyncSimControl, ControlError
from flock_mav.mission.gcs import GroundStation
from flock_mav.mission.processes import Child, Supervisor
from flock_mav.mission.security import CONTROL_TOKEN_FILE, SIGNING_KEY_FILE, RunSecrets, make_secrets
from flock_mav.mission.spec import Fault, Mission, agent_look_intervals_s, load_mission, with_overrides
from flock_mav.mission.world import obstacles_latlon, path_latlon, world_document, write_toml
from flock_mav.protocol.identity import vehicle_name
from flock_mav.schedule.rate_bound import CLOCK_TOLERANCE_S
from flock_mav.signals import StopSignals
from sim_vehicle.config import SimConfig

StatusObserver = Callable[[dict[str, Any], float, Callable[[], dict[int, dict[str, Any]]], Path], None]
"""(status, mission time, the agents' latest beliefs on demand, the run folder) -> None: sees the flight
as it goes."""

FAULT_TOLERANT = ("ft", "fr", "fr-mc")
"""Algorithms that detect crashes by stillness: with telemetry they keep silent neighbours (the crash model)."""
READY_TIMEOUT_S = 30.0
AGENTS_ACTIVE_TIMEOUT_S = 60.0
"""After take-off: how long (wall) every agent gets to say ACTIVE (HEARTBEAT) before the handover."""
STATUS_PERIOD_S = 1.0
"""Wall seconds between progress lines."""
POLL_S = 0.05
"""Wall seconds between status polls (fault timing and process supervision)."""
SIM_EXIT_S = 5.0
"""After a mission's end: how long the simulator (after the `stop` request) and then the agents (after
SIGTERM) get to close their logs."""
STOP_GRACE_S = 1.0
"""After a signal or an error: how long the children get to end on SIGTERM before SIGKILL."""
GCS_CLOSE_S = 1.0
"""How long MAVSDK gets to let go of its connections."""
SIM_DYING_S = 1.0
"""After an error while the simulator still runs: how long it gets to show that it is dying (a refused or
closed connection is often the first sign), in which case its own exit is the run's error."""

# a run folder's own entries (review reads them; --overwrite removes these and nothing else)
MISSION_FILE, WORLD_FILE, TRUTH_TLOG, READY_FILE = "mission.toml", "world.toml", "world.tlog", "ready.json"
SIM_LOG, GCS_LOG, SUMMARY_FILE, METRICS_FILE = "sim.log", "gcs.log", "summary.json", "metrics.json"
AGENTS_DIR, LINKS_DIR = "agents", "links"
RUN_MARKER = ".flock-mav-run"
"""Written when a run claims its folder (JSON: pid, host, start time): the mark of a folder `--overwrite`
may replace."""
RUN_FILES = frozenset({MISSION_FILE, WORLD_FILE, TRUTH_TLOG, READY_FILE, SIM_LOG, GCS_LOG, SUMMARY_FILE,
                       METRICS_FILE, AGENTS_DIR, LINKS_DIR, RUN_MARKER, SIGNING_KEY_FILE, CONTROL_TOKEN_FILE})
PREPARED_FILES = frozenset({MISSION_FILE, WORLD_FILE, AGENTS_DIR, LINKS_DIR})
"""What every run writes before it starts anything: with only run files besides, an unmarked folder (a run
of a version that wrote no marker) is recognised as a run folder."""


class MissionAbort(FlockMavError):
    """The run could not go on (the simulator died, a vehicle never took off, ...)."""


class Interrupted(MissionAbort):
    """A stop signal came; the run ends (not an error of the run)."""


class RunFolderError(FlockMavError):
    """The --out folder cannot take a new run (refused before anything starts)."""


def claim_run_folder(out: Path, overwrite: bool = False) -> None:
    """Make `out` a folder for a new run and mark it (RUN_MARKER): a new or empty one is taken as is; a
    used run folder only on `overwrite`, and then only its run's own entries are removed; anything else is
    refused (RunFolderError), and so is a folder holding anything but run files, or a run still flying."""
    if out.exists() and not out.is_dir():
        raise RunFolderError(f"{out}: not a folder")
    entries = sorted(out.iterdir()) if out.is_dir() else []
    if entries:
        names = {e.name for e in entries}
        marked = _is_plain_file(out / RUN_MARKER)
        foreign = sorted(names - RUN_FILES)
        if not marked and not (names >= PREPARED_FILES and not foreign):
            raise RunFolderError(f"{out} is not a run folder (it holds {_listing(sorted(names))}); give --out a "
                                 "new or empty folder")
        if foreign:
            raise RunFolderError(f"{out} holds a previous run and entries that are not the run's own: "
                                 f"{_listing(foreign)}; --overwrite replaces only a run's files, so move those "
                                 "away or give --out another folder")
        flying = _flying_pid(out / RUN_MARKER) if marked else None
        if flying is not None:
            raise RunFolderError(f"{out}: a run is still flying into it (pid {flying}); give --out another folder")
        if not overwrite and names != {RUN_MARKER}:  # a claim and nothing else: nothing to lose
            raise RunFolderError(f"{out} holds a previous run ({_listing(sorted(names - {RUN_MARKER}))}); give "
                                 "--out a new folder, or pass --overwrite to replace that run")
        for e in entries:
            if e.is_dir() and not e.is_symlink():
                shutil.rmtree(e)
            else:
                e.unlink()
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise RunFolderError(f"{out}: cannot create the run folder: {exc.strerror or exc}") from None
    _write_marker(out / RUN_MARKER)


def _listing(names: list[str], most: int = 5) -> str:
    return ", ".join(names[:most]) + (", ..." if len(names) > most else "")


def _is_plain_file(path: Path) -> bool:
    return path.is_file() and not path.is_symlink()


def _proc_start(pid: int) -> int | None:
    """When process `pid` started (clock ticks since boot, Linux); None if unknown or gone."""
    try:
        return int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[19])
    except (OSError, ValueError, IndexError):
        return None


def _write_marker(path: Path) -> None:
    doc = {"pid": os.getpid(), "host": socket.gethostname(), "proc_start": _proc_start(os.getpid()),
           "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)  # O_EXCL: one claimer wins
    except FileExistsError:
        raise RunFolderError(f"{path.parent}: another run claimed this folder at the same time") from None
    with open(fd, "w", encoding="utf-8") as f:
        json.dump(doc, f)


def _flying_pid(marker: Path) -> int | None:
    """The pid of the run that claimed this folder if it is still running on this machine."""
    try:
        doc = json.loads(marker.read_text(encoding="utf-8"))
        pid, host, started = int(doc["pid"]), doc["host"], doc["proc_start"]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    if host != socket.gethostname() or started is None or pid == os.getpid():
        return None
    return pid if _proc_start(pid) == started else None


@dataclass
class RunState:
    """What the runner learns while the mission flies (it goes into summary.json).

    Time bases: `*_mission_s`, `at_s` and `mission_t_s` are mission time (0 at the handover);
    `handover_t_s`, `end_t_s`, `sim_t_s`, `applied_sim_t_s` and the statuses' `t_s` are simulator
    time (0 at its start); `wall_s` and `review_s` are wall seconds. Vehicles are 0-based indexes
    (`vehicle`, `landed`), named for users as "sysid N (index i)" (`vehicle_name`).
    """

    out_dir: Path
    handover_t_s: float | None = None
    """Simulator time of the handover (mission time 0)."""
    end_t_s: float | None = None
    """Simulator time when the survivors had landed."""
    statuses: list[dict[str, Any]] = field(default_factory=list)
    faults_applied: list[dict[str, Any]] = field(default_factory=list)
    """Faults that happened by the last status the runner saw, each with when (`at_s`, `sim_t_s`)."""
    faults_not_reached: list[dict[str, Any]] = field(default_factory=list)
    """Faults the mission schedules that had not happened when the run ended (an interrupted run)."""
    process_exits: list[dict[str, Any]] = field(default_factory=list)
    landed: list[int] = field(default_factory=list)
    ended_mission_t_s: float | None = None
    """Mission time of the last status the runner saw (None: the run ended before the handover)."""
    interrupted: str | None = None
    signals: list[str] = field(default_factory=list)
    """Every stop signal, in order, until the summary was written (the first one is `interrupted`)."""
    error: str | None = None
    wall_s: float = 0.0
    """Wall seconds from the start to every process stopped (the flight)."""
    review_s: float | None = None
    """Wall seconds of the review that makes the summary's figures (None: nothing flew to review)."""


def _python() -> str:
    return sys.executable


class MissionRunner:
    """One mission, one run folder. `progress` gets one line per status poll."""

    def __init__(self, mission: Mission, out_dir: Path, progress: Callable[[str], None] = print,
                 speedup: float | None = None, lockstep: bool | None = None,
                 signals: StopSignals | None = None, observer: StatusObserver | None = None,
                 gcs: tuple[tuple[str, int], ...] = ()) -> None:
        self.m = mission
        self.gcs = gcs
        """Ground stations every vehicle is streamed to (`--gcs udp:HOST:PORT`: the simulator's --out)."""
        self.observer = observer
        """Called with every status polled after the handover (the live view); it must not block."""
        self.out = out_dir
        self.progress = progress
        self.speedup = mission.schedule.speedup if speedup is None else speedup
        self.lockstep = mission.schedule.lockstep if lockstep is None else lockstep
        self.sup = Supervisor()
        self.state = RunState(out_dir)
        self.sim: Child | None = None
        self.agents: list[Child] = []
        self.control: AsyncSimControl | None = None
        self.ready: dict[str, Any] = {}
        self.secrets: RunSecrets | None = None
        """The run's signing key and control token (made in the run folder before anything starts)."""
        self.signals = signals
        self._stop = asyncio.Event()
        self._by_sim: list[tuple[Fault, float]] = []  # simulator-timed faults not yet reached, with their sim time
        self._done_faults: set[int] = set()  # id() of the mission's faults that were applied
        self._t: float | None = None
        """Mission time of the latest status (None before the handover)."""

    # -- set-up ------------------------------------------------------------------------------------
    def _prepare(self) -> Path:
        self.out.mkdir(parents=True, exist_ok=True)
        (self.out / AGENTS_DIR).mkdir(exist_ok=True)
        (self.out / LINKS_DIR).mkdir(exist_ok=True)
        shutil.copyfile(self.m.source, self.out / MISSION_FILE)
        world = self.out / WORLD_FILE
        write_toml(world_document(self.m), world)
        self.secrets = make_secrets(self.out)
        return world

    async def _start_sim(self, world: Path) -> None:
        ready_file = self.out / READY_FILE
        ready_file.unlink(missing_ok=True)
        argv = [_python(), "-m", "sim_vehicle", "--world", str(world), "--base-port", "0",
                "--ready-file", str(ready_file), "--tlog", str(self.out / TRUTH_TLOG),
                "--link-tlogs", str(self.out / LINKS_DIR)]
        assert self.secrets is not None
        argv += self.secrets.sim_args()
        for host, port in self.gcs:
            argv += ["--out", f"udp:{host}:{port}"]
        argv += ["--lockstep"] if self.lockstep else ["--speedup", "max" if self.speedup == float("inf")
                                                      else str(self.speedup)]
        self.sim = self.sup.start("sim", argv, self.out / SIM_LOG)
        self.ready = await self._until_stop(self._ready_of(self.sim, ready_file))
        self.control = await self._until_stop(AsyncSimControl.connect(int(self.ready["control_port"]),
                                                                       token=self.secrets.token))

    async def _ready_of(self, sim: Child, ready_file: Path) -> dict[str, Any]:
        """The ready file this simulator wrote (its pid in it: no other run's file passes)."""
        loop = asyncio.get_running_loop()
        deadline = loop.time() + READY_TIMEOUT_S
        while True:
            with contextlib.suppress(OSError, ValueError):  # not there yet (it is written atomically)
                info = json.loads(ready_file.read_text(encoding="utf-8"))
                if isinstance(info, dict) and info.get("pid") == sim.popen.pid:
                    if not isinstance(info.get("control_port"), int) or not isinstance(info.get("vehicles"), list):
                        raise MissionAbort(f"{ready_file}: the simulator's ready file has no control_port or "
                                           "vehicles")
                    return info
            if loop.time() > deadline:
                raise MissionAbort(f"the simulator was not ready within {READY_TIMEOUT_S:g} s")
            await asyncio.sleep(POLL_S)

    def _start_agents(self) -> None:
        params = json.dumps(dataclasses.asdict(self.m.params)) if dataclasses.is_dataclass(self.m.params) else "{}"
        path = ";".join(f"{lat:.9f},{lon:.9f}" for lat, lon in path_latlon(self.m))
        for v in self.ready["vehicles"]:
            i = int(v["index"])
            argv = [_python(), "-m", "flock_mav.agent", "--connect", f"udpout:127.0.0.1:{v['companion_port']}",
                    "--algorithm", self.m.algorithm, "--params-json", params,
                    "--altitude", str(self.m.vehicles.altitude_m), "--sysid", str(v["sysid"]),
                    "--log", str(self.out / AGENTS_DIR / f"agent{i:03d}.jsonl")]
            argv += self.secrets.agent_args() if self.secrets is not None else []
            if path:
                argv.append(f"--path={path}")  # "=": a path starting with a negative latitude is no option
            argv += self._perception_args(i, v)
            self.agents.append(self.sup.start(f"agent{i}", argv, self.out / AGENTS_DIR / f"agent{i:03d}.log"))

    def _perception_args(self, i: int, vehicle: dict[str, Any]) -> list[str]:
        """Agent i's perception options: nothing for the sensor; the swarm port, Look trigger and rates
        for telemetry (own-clock: vehicle i's own rate, rate_hz (1 + rate_spread u_i), as the free schedule)."""
        p, s = self.m.perception, self.m.schedule
        if not p.telemetry:
            if s.kind != "free":
                return []
            t_min, t_max = s.look_intervals_s()  # the simulator's free schedule Looks on its frames
            return [f"--look-interval={t_min!r},{t_max!r},{1.0 / SimConfig.control_hz!r}"]
        argv = ["--perception", "telemetry", "--swarm", f"udpout:127.0.0.1:{vehicle['swarm_port']}",
                "--look", p.look, "--silence", repr(p.silence_s), "--latency-ms", repr(p.latency_ms)]
        if p.range_m is not None:
            argv += ["--range", str(p.range_m)]
        if self.m.algorithm not in FAULT_TOLERANT:
            argv.append("--forget-silent")
        if self.m.obstacles:
            argv.append("--obstacles-json=" + json.dumps(obstacles_latlon(self.m)))
        if p.look == "own-clock":
            u = np.random.default_rng(s.seed).uniform(-1.0, 1.0, size=self.m.vehicles.count)
            t_min, t_max = agent_look_intervals_s(s, p)  # the k of the mission's detector rests on these
            argv += ["--look-rate", repr(s.rate_hz * (1.0 + s.rate_spread * float(u[i]))),
                     "--look-jitter", repr(s.jitter), "--seed", str(s.seed * 1000 + i),
                     f"--look-interval={t_min!r},{t_max!r},{CLOCK_TOLERANCE_S!r}"]
        return argv

    async def _agents_active(self) -> None:
        """Wait until every vehicle's agent says ACTIVE (it is flocking-ready), so that mission time
        starts with every agent running: on a loaded machine an agent can still be starting up."""
        deadline = asyncio.get_running_loop().time() + AGENTS_ACTIVE_TIMEOUT_S
        while True:
            self._note_exits(None)
            gone = {i for i, c in enumerate(self.agents) if c.returncode is not None}  # reported, not awaited
            waiting = [int(v["sysid"]) for v in (await self._ask("status"))["vehicles"]
                       if not v["agent_active"] and not v["crashed"] and int(v["index"]) not in gone]
            if not waiting:
                return
            if asyncio.get_running_loop().time() > deadline:
                raise MissionAbort(f"the agents of sysids {waiting} did not say ACTIVE within "
                                   f"{AGENTS_ACTIVE_TIMEOUT_S:g} s of the take-off (see agents/*.log)")
            await asyncio.sleep(POLL_S)

    async def _ask(self, op: str, **fields: Any) -> dict[str, Any]:
        """One control request, given up on a stop signal or the simulator's death."""
        assert self.control is not None
        return await self._until_stop(self.control.request(op, **fields))  # type: ignore[no-any-return]

    # -- faults ------------------------------------------------------------------------------------
    async def _schedule_faults(self, t0: float) -> list[Fault]:
        """Hand the simulator every fault it can time itself; return those the runner times."""
        assert self.control is not None
        mine: list[Fault] = []
        for f in self.m.faults:
            at = t0 + f.at_s
            if f.vehicle == "leader" or f.kind == "agent_kill":
                mine.append(f)
            elif f.kind == "crash":
                await self._ask("crash", vehicle=int(f.vehicle), at_s=at)  # type: ignore[arg-type]
            elif f.kind == "link_loss":
                await self._ask("link", vehicle=int(f.vehicle), link=f.link, drop=f.drop,  # type: ignore[arg-type]
                                delay_s=f.delay_ms / 1000.0, at_s=at)
                await self._ask("link", vehicle=int(f.vehicle), link=f.link, drop=0.0,  # type: ignore[arg-type]
                                delay_s=0.0, at_s=t0 + float(f.end_s))  # type: ignore[arg-type]
            elif f.kind == "corrupt":
                targets = f.vehicles or tuple(range(self.m.vehicles.count))
                for i in targets:
                    await self._ask("agent_fault", vehicle=i, kind="memory_corruption", variant=int(f.case or 0),
                                    start_s=at, end_s=t0 + float(f.end_s or f.at_s), seed=self.m.schedule.seed + i,
                                    at_s=at)
            self._by_sim.append((f, at))
        return mine

    def _fault_record(self, f: Fault, sim_t_s: float | None, by: str) -> dict[str, Any]:
        """A fault as summary.json lists it (mission time `at_s`, its simulator time `sim_t_s`)."""
        return {"kind": f.kind, "vehicle": f.vehicle, "at_s": f.at_s, "sim_t_s": sim_t_s,
                **({"vehicle_name": vehicle_name(int(f.vehicle))} if isinstance(f.vehicle, int) else {}),
                **({"end_s": f.end_s} if f.end_s is not None else {}), "by": by}

    def _note_sim_faults(self, t: float) -> None:
        """Move the simulator-timed faults whose time mission t has reached to `faults_applied`."""
        while self._by_sim and self._by_sim[0][0].at_s <= t:
            f, at = self._by_sim.pop(0)
            self.state.faults_applied.append(self._fault_record(f, at, "simulator"))
            self._done_faults.add(id(f))

    def _note_unreached_faults(self) -> None:
        """Every fault of the mission not applied when the run ended goes to `faults_not_reached`."""
        t0 = self.state.handover_t_s
        self.state.faults_not_reached = [
            self._fault_record(f, None if t0 is None else t0 + f.at_s,
                               "runner" if f.vehicle == "leader" or f.kind == "agent_kill" else "simulator")
            for f in self.m.faults if id(f) not in self._done_faults]

    def _leader(self, status: dict[str, Any]) -> int | None:
        """Whom the live agents believe to lead (most votes); without beliefs, the thesis's rule on
        ground truth: the live vehicle with the greatest y (north) in the world frame."""
        live = [v for v in status["vehicles"] if not v["crashed"]]
        votes = [i for i, b in self._beliefs().items() if b.get("is_leader") and any(v["index"] == i for v in live)]
        if votes:
            return max(set(votes), key=votes.count)
        return live_figures.rule_leader(self.m, status)

    async def _apply_runner_fault(self, f: Fault, status: dict[str, Any]) -> None:
        target = self._leader(status) if f.vehicle == "leader" else int(f.vehicle)  # type: ignore[arg-type]
        if target is None:
            return
        if f.kind == "crash":
            await self._ask("crash", vehicle=target)
        elif f.kind == "agent_kill":
            self.sup.kill(self.agents[target])  # an unexpected death: reported by the next poll
        rec = self._fault_record(f, self.state.handover_t_s + f.at_s if self.state.handover_t_s is not None
                                 else None, "runner")
        rec |= {"resolved_vehicle": target, "vehicle_name": vehicle_name(target),
                "applied_sim_t_s": status["t_s"]}  # sim time of the poll that applied it; its mission time is at_s
        self.state.faults_applied.append(rec)
        self._done_faults.add(id(f))

    # -- the flight --------------------------------------------------------------------------------
    async def fly(self) -> RunState:
        """Run the whole mission; the run folder is complete whatever happens."""
        with contextlib.ExitStack() as stack:
            if self.signals is None:
                self.signals = stack.enter_context(StopSignals())
            return await self._fly(self.signals)

    async def _fly(self, signals: StopSignals) -> RunState:
        wall0 = time.monotonic()
        loop = asyncio.get_running_loop()
        signals.watch(loop, self._stop)
        gcs: GroundStation | None = None
        try:
            world = self._prepare()
            await self._start_sim(world)
            for line in attach_lines(self.ready, self.out):
                self.progress(line)
            self._start_agents()
            gcs = GroundStation([int(v["ground_port"]) for v in self.ready["vehicles"]],
                                log_path=self.out / GCS_LOG)
            self.progress(f"connecting to {self.m.vehicles.count} vehicles through MAVSDK ...")
            await self._until_stop(gcs.connect())
            await self._until_stop(gcs.wait_ready())
            self.progress(f"arming and taking off to {self.m.vehicles.altitude_m:g} m ...")
            await self._until_stop(gcs.take_off(self.m.vehicles.altitude_m))
            await self._until_stop(self._agents_active())
            t0 = float((await self._ask("status"))["t_s"])
            self.state.handover_t_s = t0
            self._t = 0.0
            self.progress(f"handover to the agents at sim t={t0:.1f} s = mission t=0 (every time below is mission "
                          f"time unless it says sim t); mission runs {self.m.duration_s:g} s")
            pending = sorted(await self._schedule_faults(t0), key=lambda f: f.at_s)
            self._by_sim.sort(key=lambda fa: fa[0].at_s)
            next_line = 0.0
            while True:
                status = await self._ask("status")
                t = self._t = float(status["t_s"]) - t0
                self._note_sim_faults(t)
                while pending and pending[0].at_s <= t:
                    await self._apply_runner_fault(pending.pop(0), status)
                self._note_exits(t)
                if self.observer is not None:
                    try:
                        self.observer(status, t, self._beliefs, self.out)
                    except Exception as exc:  # a view of the run never stops the run
                        self.observer = None
                        self.progress(f"  ! the live view stopped ({type(exc).__name__}: {exc}); the mission goes on")
                if time.monotonic() >= next_line or t >= self.m.duration_s:
                    self.state.statuses.append(_compact(status))
                    self.progress(_progress_line(status, t, self.m, self._beliefs()))
                    next_line = time.monotonic() + STATUS_PERIOD_S
                if t >= self.m.duration_s:
                    break
                with contextlib.suppress(TimeoutError):
                    await asyncio.wait_for(self._stop.wait(), POLL_S)
                if self._stop.is_set():
                    raise Interrupted(f"interrupted by {signals.first}")
            status = await self._ask("status")
            self._t = float(status["t_s"]) - t0
            self._note_sim_faults(self._t)
            self._note_exits(self._t)
            survivors = [v["index"] for v in status["vehicles"] if not v["crashed"]]
            self.progress(f"mission over: landing {len(survivors)} vehicles ...")
            self.state.landed = await self._until_stop(gcs.land(survivors, timeout_s=60.0)) or []
            self.state.end_t_s = float((await self._ask("status"))["t_s"])
        except Interrupted:
            pass
        except (FlockMavError, OSError) as exc:
            self.state.error = await self._cause(exc)
        finally:
            await self._shutdown(gcs)
            self._note_unreached_faults()
            self.state.ended_mission_t_s = None if self._t is None else round(self._t, 2)
            signals.unwatch(loop)
            self.state.interrupted = signals.first
            self.state.signals = list(signals.names)
            self.state.wall_s = time.monotonic() - wall0
        return self.state

    async def _until_stop(self, aw: Coroutine[Any, Any, Any] | asyncio.Future[Any]) -> Any:
        """Await `aw`, unless a stop signal comes first (Interrupted) or the simulator dies (MissionAbort)."""
        task = asyncio.ensure_future(aw)
        stopper = asyncio.ensure_future(self._stop.wait())
        death = asyncio.ensure_future(self._sim_death())
        try:
            await asyncio.wait({task, stopper, death}, return_when=asyncio.FIRST_COMPLETED)
        finally:
            for t in (task, stopper, death):
                t.cancel()
            await asyncio.gather(task, stopper, death, return_exceptions=True)
        if not task.cancelled():
            return task.result()
        if stopper.done() and not stopper.cancelled():
            raise Interrupted(f"interrupted by {self.signals.first if self.signals else None}")
        raise MissionAbort(self._sim_exit_text())

    async def _cause(self, exc: Exception) -> str:
        """What failed the run: `exc`, unless the simulator is dead or dies within SIM_DYING_S (a stop signal
        cuts that short); then its exit code and the end of its log."""
        if self.sim is None:
            return str(exc)
        if self.sim.alive:
            with contextlib.suppress(Interrupted, MissionAbort):  # MissionAbort: it died meanwhile
                await self._until_stop(asyncio.sleep(SIM_DYING_S))
        return str(exc) if self.sim.alive else self._sim_exit_text()

    async def _sim_death(self) -> None:
        while self.sim is None or self.sim.alive:
            await asyncio.sleep(POLL_S)

    def _sim_exit_text(self) -> str:
        assert self.sim is not None
        return f"the simulator exited with code {self.sim.popen.poll()}: {_tail(self.sim.log_path)}"

    def _beliefs(self) -> dict[int, dict[str, Any]]:
        """Each agent's latest status record (its log's last line): believed leader, suspected count."""
        out = {}
        for i in range(len(self.agents)):
            path = self.out / AGENTS_DIR / f"agent{i:03d}.jsonl"
            with contextlib.suppress(OSError, ValueError, IndexError), open(path, "rb") as f:
                f.seek(max(0, path.stat().st_size - 4096))
                out[i] = json.loads(f.read().splitlines()[-1])
        return out

    def _note_exits(self, t: float | None, sim_death_aborts: bool = True) -> None:
        """Report children that ended on their own (`t`: mission time, None before the handover)."""
        when = "before the handover" if t is None else f"at t={t:.1f} s"
        for c in self.sup.poll():
            self.state.process_exits.append({"process": c.name, "mission_t_s": None if t is None else round(t, 3),
                                             "returncode": c.returncode})
            if c is self.sim:
                self.progress(f"  ! the simulator exited with code {c.returncode} {when}: {_tail(c.log_path)}")
                if sim_death_aborts:
                    raise MissionAbort(self._sim_exit_text())
            else:
                self.progress(f"  ! {c.name} exited with code {c.returncode} {when}; the mission goes on")

    async def _shutdown(self, gcs: GroundStation | None) -> None:
        """Stop everything this run started: at once after a signal or an error, after the simulator
        has closed its logs at a mission's end."""
        self._note_exits(self._t, sim_death_aborts=False)
        ended_well = self.state.end_t_s is not None and not self._stop.is_set()
        if not ended_well:
            self.sup.terminate_all()  # they end while MAVSDK lets go
        if gcs is not None:
            with contextlib.suppress(Exception):
                await asyncio.wait_for(gcs.close(), GCS_CLOSE_S)
        if self.control is not None:
            if ended_well and self.sim is not None and self.sim.alive:
                with contextlib.suppress(ControlError, MissionAbort, TimeoutError):
                    await self._until_stop(self.control.request("stop"))
                    await asyncio.wait_for(self._until_stop(self._sim_death()), SIM_EXIT_S)
            self.control.close()
        self.sup.stop_all(timeout_s=SIM_EXIT_S if ended_well else STOP_GRACE_S)


def _compact(status: dict[str, Any]) -> dict[str, Any]:
    keep = ("t_s", "realtime_factor", "activations", "collisions", "crashes", "stragglers", "resends", "realized_k",
            "link_security", "control_refused")
    out = {k: status.get(k) for k in keep}
    out["vehicles"] = [{k: v[k] for k in ("index", "crashed", "north_m", "east_m", "alt_m", "mode", "armed")}
                       for v in status["vehicles"]]
    return out


def vehicle_list(indexes: list[int]) -> str:
    """Several vehicles, or '-' for none."""
    return ", ".join(vehicle_name(i) for i in indexes) or "-"


def _progress_line(status: dict[str, Any], t: float, m: Mission, beliefs: dict[int, dict[str, Any]]) -> str:
    crashed = [v["index"] for v in status["vehicles"] if v["crashed"]]
    live = {v["index"] for v in status["vehicles"] if not v["crashed"]}
    leaders = sorted(i for i, b in beliefs.items() if i in live and b.get("is_leader"))
    suspected = [b["suspected"] for i, b in beliefs.items() if i in live and b.get("suspected") is not None]
    shape = live_figures.formation_figure(m, status, leaders[0] if len(leaders) == 1 else None)
    return (f"  mission t={t:7.1f}/{m.duration_s:g} s (sim t={float(status.get('t_s', 0.0)):.1f} s)  "
            f"x{status.get('realtime_factor', 0):.1f}  "
            f"activations {status.get('activations', 0)}  collisions {status.get('collisions', 0)}  "
            + (f"{shape}  " if shape else "")
            + f"crashed {vehicle_list(crashed)}  "
            f"suspected by each agent {min(suspected, default=0)}..{max(suspected, default=0)} vehicles  "
            f"leader {vehicle_list(leaders)}")


def _tail(path: Path, lines: int = 5) -> str:
    try:
        return " | ".join(path.read_text(errors="replace").strip().splitlines()[-lines:])
    except OSError:
        return "(no log)"


def run_mission(path: str | Path, out_dir: str | Path | None = None, progress: Callable[[str], None] = print,
                speedup: float | None = None, overwrite: bool = False,
                signals: StopSignals | None = None,
                observer: StatusObserver | None = None,
                gcs: tuple[tuple[str, int], ...] = ()) -> tuple[Mission, RunState]:
    """Load, validate and fly a mission file (nothing starts if the file is invalid or the run folder
    is a used one and `overwrite` is not given); `observer` sees every status after the handover."""
    mission = with_overrides(load_mission(path), speedup=speedup)
    out = Path(out_dir) if out_dir else Path("runs") / f"{mission.name}-{time.strftime('%Y%m%d-%H%M%S')}"
    claim_run_folder(out, overwrite)
    runner = MissionRunner(mission, out, progress, signals=signals, observer=observer, gcs=gcs)
    state = asyncio.run(runner.fly())
    return mission, state
