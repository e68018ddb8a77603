"""The simulator's shell: sockets, the event loop and its pacing, the control interface, logs.

It carries bytes and time to the core (core.py) and applies faults as link wrappers (faults.py);
the decisions are the core's. Pacing: real time scaled by `speedup` (math.inf: flat out), or
lockstep, where after each frame the clock waits for every awaited answer (or its timeout).
"""

from __future__ import annotations

import heapq
import itertools
import math
import os
import selectors
import socket
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from flock_mav.atomic import write_json_atomic
from flock_mav.errors import ParameterError
from flock_mav.protocol import codec
from flock_mav.protocol.dialect import mavlink, parser
from flock_mav.protocol.identity import AGENT_COMPID, AUTOPILOT_COMPID
from flock_mav.protocol.link_security import SWARM_LINK_ID, LinkSecurity, StoredKey, SysidPolicy, totals
from flock_mav.protocol.link_security import summary_line as security_line
from flock_mav.protocol.modes import mode_name
from flock_mav.protocol.ports import LOCALHOST, companion_port, control_port, ground_port, swarm_port
from flock_mav.protocol.tlog import TlogWriter
from flock_mav.signals import StopSignals
from sim_vehicle import inbound
from sim_vehicle.config import SimConfig, refuse_unsigned_exposure
from sim_vehicle.control_interface import ControlServer, Deferred
from sim_vehicle.core import REPLY, SimCore
from sim_vehicle.faults import Delayed, DialectOff, Lossy, Silenced, SnapshotsStopped
from sim_vehicle.gcs_out import GcsOut
from sim_vehicle.links import KeyStore, LinkPort, SinkEndpoint, Tap, UdpEndpoint, security_for, stored_key_path
from sim_vehicle.state import Phase
from sim_vehicle.swarm_radio import SwarmRadio
from sim_vehicle.telemetry import LINK_COMPANION, LINK_GROUND, LINK_NAMES, swarm_tlog_name
from sim_vehicle.truth import TruthLog

MAX_DATAGRAMS_PER_WAKE = 256
MAX_LAG_S = 0.5
"""Falling further behind real time than this (wall seconds) drops the debt instead of racing."""
LOCKSTEP_POLL_S = 0.05
MAX_WAIT_S = 1.0
"""The longest the loop waits in one select: a clock so slow that its next frame is ages away still
checks the control interface and the clock (and a wait never overflows the platform's time_t)."""
MAX_SIM_TIME_S = 1e9
"""Sim times a control request may name (`at_s`, `until_s`): about 30 years either way."""
MAX_AGENT_FAULT_S = 2**32 / 1000
"""FLOCK_AGENT_FAULT carries its times in uint32 milliseconds."""
FLOAT32_MAX = float(np.finfo(np.float32).max)
"""Each ends the run the same way: the loop stops after its frame, logs are closed, the summary printed."""
_AGENT_FAULT = codec.spec("FLOCK_AGENT_FAULT")
_AGENT_FAULT_KINDS = {"memory_corruption": mavlink.FLOCK_AGENT_FAULT_MEMORY_CORRUPTION}


class Simulation:
    """One simulator process's worth of everything: core, links, control interface, logs."""

    def __init__(self, config: SimConfig, sink: bool = False, epoch_us: int | None = None) -> None:
        self.config = config
        self.core = SimCore(config, time.time_ns() // 1000 if epoch_us is None else epoch_us)
        core = self.core
        core.params.column("SYSID_ENFORCE")[:] = int(config.security.sysid_enforce)  # what the links enforce
        core.params.column("SYSID_MYGCS")[:] = config.security.sysid_mygcs
        self.sel = selectors.DefaultSelector()
        self._parser = parser()
        self._inbox: list[tuple[int, int, bytes]] = []
        """Datagrams read in this poll, handled at its end (poll_io) or before the same vehicle's next."""
        self._inbox_vehicles: set[int] = set()
        self._endpoints: list[list[UdpEndpoint | SinkEndpoint]] = []
        self._swarm: list[UdpEndpoint | SinkEndpoint] = []
        """Each vehicle's swarm endpoint (telemetry perception): the radio's fixes for its agent."""
        self._swarm_security: list[LinkSecurity] = []
        """Each swarm endpoint's pairing: who the radio streams that vehicle's fixes to."""
        self.ports: list[list[LinkPort]] = []
        self._writers: list[TlogWriter] = []
        self._closed = False
        try:
            self._open_links(sink)
            self.control: ControlServer | None = None
            if not sink:
                port = control_port(config.base_port) if config.base_port else 0
                self.control = ControlServer(LOCALHOST, port, self.sel, self._control,  # never on --bind
                                             token=config.security.control_token)
        except BaseException:
            self.close()
            raise
        core.attach(self.ports)
        self.radio: SwarmRadio | None = None
        if config.perception.telemetry:
            self.radio = SwarmRadio(config.perception, core.fleet, core.sysids, core.builder, self._swarm,
                                    core.rng_radio, lambda: core.now_us, config.security.signing_key)
            core.attach_radio(self.radio)
        self.truth = TruthLog(config.truth_tlog, core, config.truth_rate_hz) if config.truth_tlog else None
        self._scheduled: list[tuple[int, int, str, Callable[[], object]]] = []
        self._delayed: set[tuple[int, int]] = set()
        """(vehicle, link) of the ports that hold traffic (a Delayed wrapper): polled every frame."""
        self._seq = itertools.count()
        self.paused = config.start_paused
        self._stop = False
        self._signals = StopSignals()
        self.counts = {"collisions": 0, "crashes": 0, "activations": 0, "answers": 0, "stragglers": 0}
        self._wall0 = time.monotonic()
        self._sim0_us = 0
        self.lag_resets = 0
        self.lockstep_s = [0.0, 0.0]
        """Lockstep: wall seconds in the frames' own work (core.step) and in waiting for answers."""
        self.started_wall = time.monotonic()

    # ---- set-up -------------------------------------------------------------------------------
    def _open_links(self, sink: bool) -> None:
        c = self.config
        core = self.core

        def unix_us() -> int:
            return core.epoch_us + core.now_us

        def sim_us() -> int:
            return core.now_us

        sec = c.security
        self._outs: list[GcsOut] = []
        if not sink:
            policies = [SysidPolicy(sec.sysid_enforce, sec.sysid_mygcs, int(s)) for s in core.sysids]
            for k, address in enumerate(c.outs):
                out = GcsOut(address, [int(s) for s in core.sysids], policies, time.time)
                self._outs.append(out)
                self.sel.register(out.sock, selectors.EVENT_READ, ("out", k))
        for i in range(core.n):
            pair: list[UdpEndpoint | SinkEndpoint] = []
            for link in (LINK_GROUND, LINK_COMPANION):
                if sink:
                    ep: UdpEndpoint | SinkEndpoint = SinkEndpoint()
                else:
                    if c.base_port:
                        port = ground_port(c.base_port, i) if link == LINK_GROUND else companion_port(c.base_port, i)
                    else:
                        port = 0
                    outs = self._outs if link == LINK_GROUND else ()
                    ep = UdpEndpoint(c.bind, port, f"vehicle {i} {LINK_NAMES[link]} link", outs)
                    self.sel.register(ep.sock, selectors.EVENT_READ, ("udp", (i, link)))
                if c.link_tlog_dir is not None:
                    w = TlogWriter(Path(c.link_tlog_dir) / f"vehicle{i:03d}-{LINK_NAMES[link]}.tlog")
                    self._writers.append(w)
                    ep.tap = Tap(w, unix_us)
                pair.append(ep)
            self._endpoints.append(pair)
            sysid = int(core.sysids[i])
            policy = SysidPolicy(sec.sysid_enforce, sec.sysid_mygcs, sysid)
            self.ports.append(
                [LinkPort(ep, codec.Channel(sysid, AUTOPILOT_COMPID), sim_us,
                          security_for(sec.signing_key, sec.unsigned_ground, policy, link, time.time))
                 for link, ep in enumerate(pair)]
            )
            # SETUP_SIGNING: the vehicle's key storage (a stored key is the one it starts with)
            store = KeyStore(self.ports[i], stored_key_path(sec.storage, i) if sec.storage else None,
                             sec.unsigned_ground)
            stored = store.load()
            if stored is not None:
                self._check_stored_key(i, stored, store.path)
            core.autopilot.key_stores.append(store)
            if not c.perception.dialect:
                self.ports[i][LINK_COMPANION].wrap(DialectOff)
            if c.perception.telemetry:
                self._swarm.append(self._open_swarm(i, sink, unix_us))

    def _check_stored_key(self, i: int, stored: StoredKey, path: Path | None) -> None:
        """A key a ground station stored (SETUP_SIGNING) wins over --signing-key, as on ArduPilot: say so,
        and refuse a stored "signing off" on a non-loopback --bind without --insecure."""
        c = self.config
        if stored.disables:
            refuse_unsigned_exposure(c.bind, c.security.insecure, f"with vehicle {i}'s storage ({path}) turning "
                                     "signing off", "remove that file")
        what = "signing off" if stored.disables else "its own key"
        print(f"sim-vehicle: vehicle {i} starts with {what}, stored by SETUP_SIGNING in {path} "
              "(it overrides --signing-key)", file=sys.stderr)

    def _open_swarm(self, i: int, sink: bool, unix_us: Callable[[], int]) -> UdpEndpoint | SinkEndpoint:
        c = self.config
        if sink:
            ep: UdpEndpoint | SinkEndpoint = SinkEndpoint()
        else:
            port = swarm_port(c.base_port, i) if c.base_port else 0
            ep = UdpEndpoint(c.bind, port, f"vehicle {i} swarm link")
            self.sel.register(ep.sock, selectors.EVENT_READ, ("swarm", i))
        sec = c.security  # the radio's fixes go only to agents that paired (with the key, if the run has one)
        self._swarm_security.append(LinkSecurity(sec.signing_key, SWARM_LINK_ID, SysidPolicy(
            sec.sysid_enforce, sec.sysid_mygcs, int(self.core.sysids[i])), time.time))
        if c.link_tlog_dir is not None:
            w = TlogWriter(Path(c.link_tlog_dir) / swarm_tlog_name(i))
            self._writers.append(w)
            ep.tap = Tap(w, unix_us)
        return ep

    def ports_info(self) -> dict[str, Any]:
        """What a client needs to find everything (also written to the ready file)."""
        c = self.config
        return {
            "pid": os.getpid(),
            "bind": c.bind,
            "base_port": c.base_port,
            "control_port": self.control.port if self.control else None,
            "count": self.core.n,
            "epoch_us": self.core.epoch_us,
            "truth_tlog": str(c.truth_tlog) if c.truth_tlog else None,
            "perception": {"source": c.perception.source, "look": c.perception.look,
                           "dialect": c.perception.dialect},
            "outs": [{"host": o.address[0], "port": o.address[1], "bind": o.sock.getsockname()[0],
                      "local_port": o.port} for o in self._outs],
            "vehicles": [
                {
                    "index": i,
                    "sysid": int(self.core.sysids[i]),
                    "ground_port": self._endpoints[i][0].port,
                    "companion_port": self._endpoints[i][1].port,
                    **({"swarm_port": self._swarm[i].port} if self._swarm else {}),
                }
                for i in range(self.core.n)
            ],
        }

    # ---- the loop -----------------------------------------------------------------------------
    def request_stop(self, *_: object) -> None:
        """Ask the loop to end after the current frame."""
        self._stop = True

    @property
    def stopping(self) -> bool:
        """Whether the loop is to end: asked to (`stop`, `request_stop`) or a stop signal came."""
        return self._stop or self._signals.first is not None

    def run(self, on_ready: Callable[[dict[str, Any]], None] | None = None) -> None:
        """Run until stopped (duration, `stop` request, SIGINT, SIGTERM or SIGHUP).

        A signal is recorded by the project's one recorder (flock_mav/signals.py: a signal ignored at
        start, as under nohup, stays ignored) and, through its pipe, ends the wait the loop is in.
        """
        watching = self._signals.install()  # False off the main thread: then only `stop` ends the loop
        if watching:
            self.sel.register(self._signals.fileno(), selectors.EVENT_READ, ("wake", None))
        try:
            if on_ready is not None:
                on_ready(self.ports_info())
            self._rebase()
            c = self.config
            end_us = None if c.duration_s is None else round(c.duration_s * 1e6)
            while not self.stopping:
                if end_us is not None and self.core.now_us >= end_us:
                    break
                if self.paused:
                    self.poll_io(0.05)
                    self.core.chase_answers(time.monotonic())  # agents answer in wall time, paused or not
                    self._rebase()
                    continue
                if math.isfinite(c.speedup):
                    target_us = self._sim0_us + (time.monotonic() - self._wall0) * c.speedup * 1e6
                    ahead_us = self.core.now_us + self.core.frame_us - target_us
                    if ahead_us > 0:
                        self.poll_io(ahead_us / c.speedup / 1e6)
                        continue
                    if -ahead_us > MAX_LAG_S * c.speedup * 1e6:
                        self.lag_resets += 1
                        self._rebase()
                self.poll_io(0.0)
                self.frame()
        finally:
            if watching:
                self.sel.unregister(self._signals.fileno())
                self._signals.restore()

    def _rebase(self) -> None:
        self._wall0 = time.monotonic()
        self._sim0_us = self.core.now_us

    def frame(self) -> None:
        """One frame: scheduled control operations, delayed traffic, the core, lockstep, logs."""
        core = self.core
        while self._scheduled and self._scheduled[0][0] <= core.now_us:
            _, _, _, op = heapq.heappop(self._scheduled)
            op()
        for i, link in list(self._delayed):
            for d in self.ports[i][link].poll():
                self._datagram(i, link, d)
        if self.config.lockstep:
            t0 = time.perf_counter()
            core.step(time.monotonic(), lockstep=True)
            t1 = time.perf_counter()
            self._wait_for_answers()
            self.lockstep_s[0] += t1 - t0
            self.lockstep_s[1] += time.perf_counter() - t1
        else:
            core.step(time.monotonic())
        self._drain_events()
        if self.control is not None:
            self.control.tick(core.now_us, self._clock_info)

    def _wait_for_answers(self) -> None:
        core = self.core
        while len(core.tracker.awaiting()) and not self.stopping:
            self.poll_io(LOCKSTEP_POLL_S)
            core.chase_answers(time.monotonic())

    def _drain_events(self) -> None:
        core = self.core
        if not core.events:
            if self.truth is not None:
                self.truth.frame()
            return
        for ev in core.events:
            if ev.kind == mavlink.FLOCK_EVENT_COLLISION:
                self.counts["collisions"] += 1
            elif ev.kind == mavlink.FLOCK_EVENT_CRASH:
                self.counts["crashes"] += 1
            elif ev.kind == mavlink.FLOCK_EVENT_ACTIVATION:
                self.counts["activations"] += 1
            elif ev.kind == mavlink.FLOCK_EVENT_ANSWER:
                self.counts["answers"] += 1
            elif ev.kind == mavlink.FLOCK_EVENT_STRAGGLER:
                self.counts["stragglers"] += 1
        if self.truth is not None:
            self.truth.frame()
        core.events.clear()

    def poll_io(self, timeout_s: float) -> None:
        """Wait up to timeout_s for input and handle all that is ready."""
        control = self.control
        if control is not None and control.busy():
            timeout_s = 0.0
        for key, events in self.sel.select(min(max(0.0, timeout_s), MAX_WAIT_S)):
            kind, where = key.data
            if kind == "udp":
                self._udp(key.fileobj, *where)  # type: ignore[arg-type]
                continue
            if kind == "out":
                self._out_in(self._outs[where])  # type: ignore[index]
                continue
            self._handle_inbox()  # what came before is handled before anything else happens
            if kind == "swarm":
                self._swarm_in(key.fileobj, where)  # type: ignore[arg-type]
            elif kind == "wake":
                self._signals.drain()
            elif control is not None:
                control.on_ready(kind, where if kind == "control" else key.fileobj, events)  # type: ignore[arg-type]
        self._handle_inbox()
        if control is not None:
            control.service()

    def _to_inbox(self, i: int, link: int, data: bytes) -> None:
        """Hold a datagram for vehicle i until the end of this poll (handled with the others in one go)."""
        self._inbox.append((i, link, data))
        self._inbox_vehicles.add(i)

    def _handle_inbox(self) -> None:
        """Handle the datagrams held, in arrival order (setpoints in bulk)."""
        if self._inbox:
            batch = self._inbox
            self._inbox, self._inbox_vehicles = [], set()
            self._datagrams(batch)

    def _before_deliver(self, i: int) -> None:
        """A vehicle's held datagrams are handled before its next one is checked: what they do (a key set
        by SETUP_SIGNING, on every link of the vehicle) is what the next one's security sees."""
        if i in self._inbox_vehicles:
            self._handle_inbox()

    def _udp(self, sock: socket.socket, i: int, link: int) -> None:
        for _ in range(MAX_DATAGRAMS_PER_WAKE):
            try:
                data, addr = sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return  # e.g. an ICMP error surfaced on this socket; UDP carries on
            self._before_deliver(i)
            port = self.ports[i][link]
            # a link with a fault layer (a Lossy's draws, a Delayed's queue) handles at once, as one by one:
            # holding would move its draws against other vehicles' replies, so the same seed lost others
            held = port.top is port.endpoint
            for d in port.deliver(data, addr):  # its security pairs the sender, or not
                if held:
                    self._to_inbox(i, link, d)
                else:
                    self._datagram(i, link, d)

    def _out_in(self, out: GcsOut) -> None:
        """A ground-station out's datagrams: each frame to the vehicle it targets (every vehicle if none)."""
        for _ in range(MAX_DATAGRAMS_PER_WAKE):
            try:
                data, addr = out.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            # handled at once, after what was held: refusals are answered on the out's one socket as they
            # are judged, so the answers leave in the order of the station's frames
            self._handle_inbox()
            for i, frames in out.receive(data, addr).items():
                for d in self.ports[i][LINK_GROUND].deliver_from(frames, out.security[i], out.send):
                    self._datagram(i, LINK_GROUND, d)

    def _swarm_in(self, sock: socket.socket, i: int) -> None:
        """What an agent sends on its swarm connection only tells the radio where to deliver (if it passes
        the link's security: a valid frame, signed in a signed run)."""
        ep, sec = self._swarm[i], self._swarm_security[i]
        for _ in range(MAX_DATAGRAMS_PER_WAKE):
            try:
                data, addr = sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            sec.inbound(data, addr)  # a valid frame (signed, in a signed run) pairs its sender; noise never does
            ep.peers = sec.peer_list()  # type: ignore[union-attr]

    def _datagram(self, i: int, link: int, data: bytes) -> None:
        """One datagram (past its link's security) for vehicle i on `link`: decoded and handled now."""
        self._datagrams([(i, link, data)])

    def _datagrams(self, batch: list[tuple[int, int, bytes]]) -> None:
        """Datagrams (vehicle, link, bytes) in arrival order: every frame decoded, then every message
        handled in that order, as one by one (the setpoints of many vehicles in bulk: SimCore.receive_many)."""
        core = self.core
        items: list[tuple[int, int, Any]] = []
        for i, link, data in batch:
            msgs, bad = inbound.decode_datagram(self._parser, data)
            core.bad_frames += bad
            for m in msgs:
                items.append((i, link, m))
        core.receive_many(items, self._receive)

    def _receive(self, i: int, link: int, m: Any) -> None:
        try:
            self.core.receive(i, link, m, time.monotonic())
        except Exception as exc:  # a peer's message must never stop the simulator
            self.core.bad_frames += 1
            print(f"sim-vehicle: vehicle {i}: {m.get_type()} not handled: {exc!r}", file=sys.stderr)

    # ---- faults -------------------------------------------------------------------------------
    def crash(self, i: int) -> bool:
        """Crash vehicle i now (False if it already was)."""
        if not self.core.crash(i):
            return False
        for port in self.ports[i]:
            port.wrap(Silenced)
        return True

    def set_link_fault(self, i: int, links: list[int], drop: float, delay_s: float) -> None:
        """Loss probability and latency on vehicle i's links (0 and 0 clear them)."""
        for link in links:
            port = self.ports[i][link]
            for layer in port.layers():
                if isinstance(layer, Delayed):  # what is in flight arrives now rather than never
                    for d in layer.poll(2**62):
                        self._datagram(i, link, d)
            port.unwrap(Lossy)
            port.unwrap(Delayed)
            if delay_s > 0:
                port.wrap(lambda inner: Delayed(inner, round(delay_s * 1e6)))
                self._delayed.add((i, link))
            else:
                self._delayed.discard((i, link))
            if drop > 0:
                port.wrap(lambda inner: Lossy(inner, drop, self.core.rng_faults))
            self._keep_silence_on_top(i, port)
            self.core._event(mavlink.FLOCK_EVENT_FAULT, i, other=link, value=drop, impulse=delay_s)

    def set_snapshots(self, i: int, enabled: bool) -> None:
        """Stop or resume vehicle i's snapshots."""
        port = self.ports[i][LINK_COMPANION]
        port.unwrap(SnapshotsStopped)
        if not enabled:
            port.wrap(SnapshotsStopped)
        self._keep_silence_on_top(i, port)
        self.core._event(mavlink.FLOCK_EVENT_FAULT, i, other=2, value=0.0 if enabled else 1.0)

    def _keep_silence_on_top(self, i: int, port: LinkPort) -> None:
        if self.core.fleet.crashed[i]:
            port.unwrap(Silenced)
            port.wrap(Silenced)

    def agent_fault(
        self, i: int, kind: int, variant: int, start_s: float, end_s: float, seed: int, value: float
    ) -> None:
        """Relay a fault to vehicle i's onboard agent (FLOCK_AGENT_FAULT on its companion link)."""
        fields = {
            "target_system": int(self.core.sysids[i]),
            "target_component": AGENT_COMPID,
            "kind": kind,
            "variant": variant,
            "start_ms": round(start_s * 1000),
            "end_ms": round(end_s * 1000),
            "seed": seed,
            "value": value,
        }
        self.ports[i][LINK_COMPANION].send(REPLY, _AGENT_FAULT, codec.payload(_AGENT_FAULT, fields))
        self.core._event(mavlink.FLOCK_EVENT_AGENT_FAULT, i, value=float(kind))

    def _at(self, at_s: Any, what: str, op: Callable[[], object]) -> dict[str, Any]:
        if at_s is None:
            op()
            return {"ok": True, "t_s": self.core.now_us / 1e6}
        at_us = _sim_time_us(at_s, "at_s")
        t = at_us / 1e6
        if at_us <= self.core.now_us:
            op()
            return {"ok": True, "t_s": self.core.now_us / 1e6, "late": at_us < self.core.now_us}
        heapq.heappush(self._scheduled, (at_us, next(self._seq), what, op))
        return {"ok": True, "scheduled_s": t}

    # ---- control interface --------------------------------------------------------------------
    def _clock_info(self) -> dict[str, Any]:
        return {"t_s": self.core.now_us / 1e6}

    def _control(self, req: dict[str, Any]) -> dict[str, Any] | Deferred:
        op = req.get("op")
        handler = _OPS.get(op) if isinstance(op, str) else None
        if handler is None:
            return {"ok": False, "error": f"unknown op {op!r}; known: {', '.join(sorted(_OPS))}"}
        try:
            return handler(self, req)
        except ParameterError as exc:
            return {"ok": False, "error": str(exc)}

    def _vehicle(self, req: dict[str, Any]) -> int:
        i = req.get("vehicle")
        if isinstance(i, bool) or not isinstance(i, int) or not 0 <= i < self.core.n:
            raise ParameterError("vehicle", f"must be a vehicle index in [0, {self.core.n - 1}]", i)
        return i

    def _op_status(self, req: dict[str, Any]) -> dict[str, Any]:
        core = self.core
        f = core.fleet
        local = f.local_ne()
        wall = time.monotonic() - self.started_wall
        vehicles = [
            {
                "index": i,
                "sysid": int(core.sysids[i]),
                "crashed": bool(f.crashed[i]),
                "armed": bool(f.armed[i]),
                "mode": mode_name(int(f.mode[i])),
                "phase": Phase(int(f.phase[i])).name.lower(),
                "north_m": float(local[i, 0]),
                "east_m": float(local[i, 1]),
                "alt_m": float(f.alt_m[i]),
                "agent_active": bool(core.agent_active[i]),
                "layers": {LINK_NAMES[k]: [type(w).__name__ for w in self.ports[i][k].layers()] for k in (0, 1)},
                "link_security": {LINK_NAMES[k]: self.ports[i][k].security.counters.as_dict()  # type: ignore[union-attr]
                                  for k in (0, 1)},
                "peers": {LINK_NAMES[k]: [f"{h}:{p}" for h, p in self._endpoints[i][k].peers] for k in (0, 1)},
            }
            for i in range(core.n)
        ]
        return {
            "ok": True,
            "t_s": core.now_us / 1e6,
            "paused": self.paused,
            "wall_s": wall,
            "realtime_factor": core.now_us / 1e6 / wall if wall > 0 else 0.0,
            **self.counts,
            "realized_k": core.tracker.realized_k(),
            "resends": core.tracker.resends,
            "late_answers": core.tracker.late_answers,
            "schedule": self.config.schedule.model,
            "bad_frames": core.bad_frames,
            "lag_resets": self.lag_resets,
            "lockstep_step_s": self.lockstep_s[0],
            "lockstep_wait_s": self.lockstep_s[1],
            "messages_in": core.messages_in,
            "control_clients_dropped": self.control.dropped if self.control is not None else 0,
            "log_errors": [w.error for w in self._all_writers() if w.error],
            "link_security": self.security_totals(),
            "control_refused": self.control.refused if self.control is not None else 0,
            "outs": [{"host": o.address[0], "port": o.address[1], "sent": o.sent, "dropped": o.dropped,
                      "strangers": o.strangers} for o in self._outs],
            "vehicles": vehicles,
        }

    def _op_crash(self, req: dict[str, Any]) -> dict[str, Any]:
        i = self._vehicle(req)
        return self._at(req.get("at_s"), f"crash {i}", lambda: self.crash(i))

    def _op_link(self, req: dict[str, Any]) -> dict[str, Any]:
        i = self._vehicle(req)
        which = req.get("link", "both")
        links = {
            "ground": [LINK_GROUND],
            "companion": [LINK_COMPANION],
            "both": [LINK_GROUND, LINK_COMPANION],
        }
        if which not in links:
            raise ParameterError("link", "must be ground, companion or both", which)
        drop = _number(req.get("drop", 0.0), "drop")
        delay = _number(req.get("delay_s", 0.0), "delay_s")
        if not 0 <= drop <= 1:
            raise ParameterError("drop", "must be a probability in [0, 1]", drop)
        if not 0 <= delay <= 60:
            raise ParameterError("delay_s", "must be within [0, 60] s", delay)
        return self._at(req.get("at_s"), f"link {i}", lambda: self.set_link_fault(i, links[which], drop, delay))

    def _op_snapshots(self, req: dict[str, Any]) -> dict[str, Any]:
        i = self._vehicle(req)
        enabled = req.get("enabled")
        if not isinstance(enabled, bool):
            raise ParameterError("enabled", "must be true or false", enabled)
        return self._at(req.get("at_s"), f"snapshots {i}", lambda: self.set_snapshots(i, enabled))

    def _op_agent_fault(self, req: dict[str, Any]) -> dict[str, Any]:
        i = self._vehicle(req)
        kind = _AGENT_FAULT_KINDS.get(req.get("kind"))  # type: ignore[arg-type]
        if kind is None:
            raise ParameterError("kind", f"must be one of {', '.join(_AGENT_FAULT_KINDS)}", req.get("kind"))
        variant = int(_number(req.get("variant", 0), "variant"))
        start, end = _number(req.get("start_s", 0.0), "start_s"), _number(req.get("end_s", 0.0), "end_s")
        seed, value = int(_number(req.get("seed", 0), "seed")), _number(req.get("value", 0.0), "value")
        if not (0 <= start <= end < MAX_AGENT_FAULT_S and 0 <= variant <= 255 and 0 <= seed < 2**32):
            raise ParameterError(
                "agent_fault",
                f"needs 0 <= start_s <= end_s < {MAX_AGENT_FAULT_S:g}, variant in [0, 255], seed in [0, 2^32)",
            )
        if abs(value) > FLOAT32_MAX:
            raise ParameterError("value", "must fit a 32-bit float", value)
        return self._at(
            req.get("at_s"),
            f"agent fault {i}",
            lambda: self.agent_fault(i, kind, variant, start, end, seed, value),
        )

    def _op_pause(self, req: dict[str, Any]) -> dict[str, Any]:
        self.paused = True
        return {"ok": True, "t_s": self.core.now_us / 1e6}

    def _op_resume(self, req: dict[str, Any]) -> dict[str, Any]:
        self.paused = False
        self._rebase()
        return {"ok": True, "t_s": self.core.now_us / 1e6}

    def _op_wait(self, req: dict[str, Any]) -> dict[str, Any] | Deferred:
        until_us = _sim_time_us(req.get("until_s"), "until_s")
        if until_us <= self.core.now_us:
            return {"ok": True, "t_s": self.core.now_us / 1e6}
        return Deferred(until_us, {"ok": True})

    def _op_stop(self, req: dict[str, Any]) -> dict[str, Any]:
        self._stop = True
        return {"ok": True, "t_s": self.core.now_us / 1e6}

    def security_totals(self) -> dict[str, Any]:
        """Every vehicle link's security counters, summed (frames signed, unsigned, refused by cause)."""
        return totals([*(p.security for pair in self.ports for p in pair if p.security is not None),
                       *self._swarm_security]).as_dict()

    # ---- the end ------------------------------------------------------------------------------
    def _all_writers(self) -> list[TlogWriter]:
        return [*self._writers, *([self.truth.writer] if self.truth is not None else [])]

    def summary(self) -> str:
        """One line on how the run went."""
        wall = time.monotonic() - self.started_wall
        t = self.core.now_us / 1e6
        c = self.counts
        return (
            f"sim-vehicle: stopped at t={t:.2f} s after {wall:.1f} s wall ({t / wall if wall else 0:.1f}x); "
            f"collisions {c['collisions']}, crashes {c['crashes']}, activations {c['activations']}, "
            f"stragglers {c['stragglers']}, snapshots resent {self.core.tracker.resends}, "
            f"late answers {self.core.tracker.late_answers}, realized k {self.core.tracker.realized_k()}, "
            f"bad frames {self.core.bad_frames}; {security_line(self.security_totals())}"
            + "".join(f"; {w.error}, {w.lost} records lost" for w in self._all_writers() if w.error)
        )

    def close(self) -> None:
        """Close every socket and log (idempotent)."""
        if self._closed:
            return
        self._closed = True
        if getattr(self, "truth", None) is not None:
            self.truth.close()  # type: ignore[union-attr]
        for w in self._writers:
            w.close()
        if getattr(self, "control", None) is not None:
            self.control.close()  # type: ignore[union-attr]
        for pair in self._endpoints:
            for ep in pair:
                ep.close()
        for ep in self._swarm:
            ep.close()
        for out in getattr(self, "_outs", ()):
            out.close()
        self.sel.close()


def _number(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ParameterError(name, "must be a finite number", value)
    try:
        number = float(value)
    except OverflowError:
        number = math.inf
    if not math.isfinite(number):
        raise ParameterError(name, "must be a finite number", value if isinstance(value, float) else None)
    return number


def _sim_time_us(value: Any, name: str) -> int:
    """A sim time in seconds from a request, as microseconds (within +-MAX_SIM_TIME_S)."""
    t = _number(value, name)
    if abs(t) > MAX_SIM_TIME_S:
        raise ParameterError(name, f"must be a time within [-{MAX_SIM_TIME_S:g}, {MAX_SIM_TIME_S:g}] s", t)
    return round(t * 1e6)


_OPS: dict[str, Callable[[Simulation, dict[str, Any]], dict[str, Any] | Deferred]] = {
    "status": Simulation._op_status,
    "crash": Simulation._op_crash,
    "link": Simulation._op_link,
    "snapshots": Simulation._op_snapshots,
    "agent_fault": Simulation._op_agent_fault,
    "pause": Simulation._op_pause,
    "resume": Simulation._op_resume,
    "wait": Simulation._op_wait,
    "stop": Simulation._op_stop,
}


def write_ready_file(path: Path, info: dict[str, Any]) -> None:
    """Write `info` as JSON to `path` atomically (readers never see half a file)."""
    write_json_atomic(path, info, indent=1)
