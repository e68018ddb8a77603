"""The agent process: a link to the vehicle's companion port around the sans-IO core.

`udpout:` / `udpin:` links are one UDP socket connected to the vehicle, through the link-security
layer (companion_link.py: signing with `--signing-key`, frames only from the vehicle's system id);
any other pymavlink connection string is a stock mavutil connection (no signing).

With telemetry perception, a second pymavlink connection (any connection string: the simulator's
swarm port, a radio, a router's output) carries the neighbours' fixes to the core's neighbour table.
Reads messages, feeds them to AgentCore, sends what it answers; a HEARTBEAT and a status record
every second; SIGTERM or SIGINT ends it with a last status line. It decides nothing itself.
"""

from __future__ import annotations

import contextlib
import json
import select
import sys
import time
from pathlib import Path
from typing import IO, Any

from flock_mav.agent.companion_link import SCHEMES, CompanionLink
from flock_mav.agent.core import SWARM_READS, AgentCore, Outgoing
from flock_mav.errors import ParameterError
from flock_mav.protocol.dialect import mavutil_connection
from flock_mav.protocol.identity import AGENT_COMPID
from flock_mav.protocol.link_security import SWARM_LINK_ID
from flock_mav.protocol.peek import ids_of, name_of
from flock_mav.signals import StopSignals

DEFAULT_SYSID = 1
"""Our source system until the vehicle's HEARTBEAT tells its own (ArduPilot's default SYSID_THISMAV)."""
TICK_S = 1.0
"""The agent's own period (HEARTBEAT, link supervision, status record); between ticks it sleeps until
a datagram or a stop signal wakes it (the select below watches both), so an idle agent wakes once a
second rather than polling."""
MAX_SWARM_PER_POLL = 1000


RATE_WARNINGS_SHOWN = 10
"""Look-rate violations told on stderr (the agent's .log); every one is in its JSON Lines log."""


class AgentProcess:
    """One agent on one MAVLink connection string (e.g. `udpout:127.0.0.1:14551`)."""

    def __init__(self, core: AgentCore, connect: str, log_path: str | None = None, swarm: str | None = None,
                 signing_key: bytes | None = None) -> None:
        self.core = core
        self.connect = connect
        self.conn: Any
        if connect.partition(":")[0] in SCHEMES:  # a connected socket through the link-security layer
            self.conn = CompanionLink(connect, core.sysid or DEFAULT_SYSID, AGENT_COMPID, signing_key, core.sysid,
                                      reads=ids_of(core.reads()))
        elif signing_key is not None:
            raise ParameterError("--signing-key", f"needs --connect {' or '.join(SCHEMES)}:HOST:PORT", connect)
        else:
            self.conn = mavutil_connection(connect, source_system=core.sysid or DEFAULT_SYSID,
                                           source_component=AGENT_COMPID)
        self.swarm = swarm
        self.swarm_conn: Any = None
        if swarm is not None and swarm.partition(":")[0] in SCHEMES:  # connected: only that radio's fixes arrive
            self.swarm_conn = CompanionLink(swarm, core.sysid or DEFAULT_SYSID, AGENT_COMPID, signing_key, None,
                                            SWARM_LINK_ID, reads=ids_of(SWARM_READS))
        elif swarm is not None:  # a neighbour's fixes are common-dialect messages; ours decodes them (and is loaded)
            self.swarm_conn = mavutil_connection(swarm, source_system=core.sysid or DEFAULT_SYSID,
                                                 source_component=AGENT_COMPID)
        self.log: IO[str] | None = open(log_path, "a", encoding="utf-8") if log_path else None  # noqa: SIM115
        self.stop_reason: str | None = None
        self.received: dict[str, int] = {}
        self.swarm_received = 0

    def _send(self, out: Outgoing) -> None:
        mav = self.conn.mav
        mav.srcSystem = self.core.sysid or DEFAULT_SYSID
        if isinstance(self.conn, CompanionLink):
            self.conn.send(out.name, out.fields)  # the same frame, without pymavlink's message object
        else:
            mav.send(getattr(mav, out.name.lower() + "_encode")(**out.fields))

    def _send_all(self, outs: list[Outgoing]) -> None:
        """Send what the core answered, in one datagram where the link can (CompanionLink.batch)."""
        if len(outs) > 1 and isinstance(self.conn, CompanionLink):
            with self.conn.batch():
                for out in outs:
                    self._send(out)
        else:
            for out in outs:
                self._send(out)

    def _record(self, event: str, **extra: Any) -> dict[str, Any]:
        core = self.core
        if event == "look":  # one per Look: kept short
            rec: dict[str, Any] = {"event": event, "sim_time_ms": core.sim_time_ms, **extra}
            if self.log is not None:
                self.log.write(json.dumps(rec) + "\n")
            return rec
        telemetry = {"telemetry": core.tstats.as_dict(core.table)} if core.telemetry else {}
        security = getattr(self.conn, "security", None)
        if security is not None:
            telemetry["link_security"] = security.counters.as_dict()
        rec = {"wall_s": round(time.time(), 3), "event": event, "sysid": core.sysid,
               "sim_time_ms": core.sim_time_ms, "flying": core.flying, "link_up": core.link_up,
               **core.stats.as_dict(core.assembler), **core.belief_summary(), **telemetry, **extra}
        if self.log is not None:
            self.log.write(json.dumps(rec) + "\n")
            self.log.flush()
        return rec

    def run(self, duration_s: float | None = None) -> dict[str, Any]:
        """Serve until signalled (or `duration_s`); returns the last status record."""

        stops = StopSignals()  # SIGTERM, SIGINT, SIGHUP: recorded, and the wait below wakes at once
        stops.install()
        t0 = time.monotonic()
        next_tick = t0
        self._record("start", connect=self.connect)
        try:
            while self.stop_reason is None:
                if stops.first is not None:
                    self.stop_reason = stops.first
                    break
                now = time.monotonic()
                if duration_s is not None and now - t0 >= duration_s:
                    self.stop_reason = "duration"
                    break
                if now >= next_tick:
                    for out in self.core.tick(now):
                        self._send(out)
                    if self.swarm_conn is not None:  # tells a udpout peer (the simulator's radio) where we are
                        self.swarm_conn.mav.srcSystem = self.core.sysid or DEFAULT_SYSID
                        self.swarm_conn.mav.heartbeat_send(18, 8, 0, 0, 3)
                    self._write_notes()
                    if self.core.sysid is not None:
                        self._record("status")
                    next_tick = now + TICK_S
                if self.swarm_conn is not None:
                    self._drain_swarm()
                msg = self.conn.recv_msg()
                if msg is None:
                    ports = [self.conn.port, stops.fileno()] + (
                        [self.swarm_conn.port] if self.swarm_conn is not None else [])
                    wake = next_tick if duration_s is None else min(next_tick, t0 + duration_s)
                    with contextlib.suppress(InterruptedError, OSError, ValueError):
                        select.select(ports, [], [], max(0.0, wake - time.monotonic()))
                    continue
                self.received[msg.get_type()] = self.received.get(msg.get_type(), 0) + 1
                self._send_all(self.core.receive(msg, time.monotonic()))
                self._write_notes()
        finally:
            stops.restore()
            with contextlib.suppress(OSError):  # the streams it turned off, back on for others on the link
                self._send_all(self.core.streams_restored())
            self._write_notes()  # a Look's note left when the vehicle went quiet (a crash) is not lost
            last = self._record("stop", reason=self.stop_reason, received=self._received())
            if self.log is not None:
                self.log.close()
            self.conn.close()
            if self.swarm_conn is not None:
                self.swarm_conn.close()
        return last

    def _received(self) -> dict[str, int]:
        """Messages heard on the vehicle's link by name: those decoded and those passed over."""
        out = dict(self.received)
        for mid, count in getattr(self.conn, "skipped", {}).items():
            out[name_of(mid)] = out.get(name_of(mid), 0) + count
        return out

    def _write_notes(self) -> None:
        """Every note the core left (faults, Looks, rate warnings) as a log record, in order."""
        while self.core.notes:
            note = self.core.notes.pop(0)
            if note["event"] == "look_rate" and self.core.stats.look_rate_violations <= RATE_WARNINGS_SHOWN:
                print(f"warning: {note['warning']}", file=sys.stderr, flush=True)
            self._record(note.pop("event"), **note)

    def _drain_swarm(self) -> None:
        """Feed every fix waiting on the swarm connection to the core."""
        for _ in range(MAX_SWARM_PER_POLL):
            msg = self.swarm_conn.recv_msg()
            if msg is None:
                return
            self.swarm_received += 1
            self._send_all(self.core.receive_swarm(msg))


def status_line(rec: dict[str, Any]) -> str:
    """The one-line summary printed when the agent stops."""
    return (f"flock-mav agent sysid={rec['sysid']}: stopped ({rec.get('reason')}): "
            f"activations={rec['activations']} setpoints={rec['setpoints']} "
            f"snapshots={rec['snapshots_completed']} ignored={rec['snapshots_ignored']} "
            f"dropped={rec['snapshots_dropped']} malformed_parts={rec['parts_malformed']} "
            f"corruptions={rec['corruptions']} step_errors={rec['step_errors']} link_losses={rec['link_losses']} "
            f"answers_repeated={rec['answers_repeated']}" + _telemetry_line(rec) + _security_line(rec))


def _security_line(rec: dict[str, Any]) -> str:
    s = rec.get("link_security")
    if not s:
        return ""
    return f" frames_refused={sum(s['refused'].values())} signed_in={s['signed_in']} signed_out={s['signed_out']}"


def _telemetry_line(rec: dict[str, Any]) -> str:
    t = rec.get("telemetry")
    if not t:
        return ""
    return (f" looks={t['looks']} looks_waited={t['looks_waited']} fixes_in={t['fixes_in']} "
            f"fix_age_s_mean={t['fix_age_s_mean']} fix_age_s_max={t['fix_age_s_max']} silent_seen={t['silent_seen']}")


def write_line(text: str) -> None:
    """Print to stdout, even when stdout has gone away (the runner may already be closing it)."""
    try:
        print(text, flush=True)
    except (BrokenPipeError, OSError):
        sys.stderr.write(text + "\n")


__all__ = ["AgentProcess", "Path", "status_line", "write_line"]
