"""Reusable helpers for tests: a simulator subprocess that always stops, and an in-process core harness.

`SimProcess` starts `python -m sim_vehicle` with OS-chosen ports (--base-port 0), waits for its
ready file, and on exit stops it (SIGTERM, then SIGKILL) so no process or port outlives a test.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from flock_mav.lifeline import Lifeline
from sim_vehicle.control_interface import request

READY_TIMEOUT_S = 20.0
STOP_TIMEOUT_S = 10.0
_LIFELINE: Lifeline | None = None
"""One lifeline for every simulator this process starts: a killed test run leaves none behind."""


def _lifeline() -> Lifeline:
    global _LIFELINE  # noqa: PLW0603
    if _LIFELINE is None or _LIFELINE.parent_pid != os.getpid():
        _LIFELINE = Lifeline()
    return _LIFELINE


class SimProcess:
    """`with SimProcess(["--count", "3"]) as sim:` -> sim.info (ports), sim.control(...), sim.stop()."""

    def __init__(self, args: list[str], workdir: Path | None = None) -> None:
        self._tmp = None if workdir is not None else tempfile.TemporaryDirectory(prefix="simproc-")
        self.dir = Path(workdir if workdir is not None else self._tmp.name)  # type: ignore[union-attr]
        self.dir.mkdir(parents=True, exist_ok=True)
        self.ready_file = self.dir / "ready.json"
        self.stdout_path = self.dir / "sim.out"
        self.stderr_path = self.dir / "sim.err"
        self.args = ["--base-port", "0", *args, "--ready-file", str(self.ready_file)]
        self.proc: subprocess.Popen[bytes] | None = None
        self.info: dict[str, Any] = {}
        self.returncode: int | None = None

    def __enter__(self) -> SimProcess:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
        if self._tmp is not None:
            self._tmp.cleanup()

    def start(self) -> None:
        """Start the simulator and wait until its ports are open."""
        self.ready_file.unlink(missing_ok=True)
        line = _lifeline()
        env = line.env(dict(os.environ, PYTHONUNBUFFERED="1"))
        with open(self.stdout_path, "wb") as out, open(self.stderr_path, "wb") as err:
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "sim_vehicle", *self.args], stdout=out, stderr=err, env=env,
                pass_fds=line.pass_fds,
            )
        deadline = time.monotonic() + READY_TIMEOUT_S
        while not self.ready_file.exists():
            if self.proc.poll() is not None:
                raise RuntimeError(f"sim-vehicle exited with {self.proc.returncode}: {self.stderr()}")
            if time.monotonic() > deadline:
                self.stop()
                raise TimeoutError(f"sim-vehicle not ready after {READY_TIMEOUT_S} s: {self.stderr()}")
            time.sleep(0.02)
        self.info = json.loads(self.ready_file.read_text())

    def ground_port(self, i: int) -> int:
        """UDP port of vehicle i's ground link."""
        return int(self.info["vehicles"][i]["ground_port"])

    def companion_port(self, i: int) -> int:
        """UDP port of vehicle i's companion link."""
        return int(self.info["vehicles"][i]["companion_port"])

    def control(self, op: str, **fields: Any) -> dict[str, Any]:
        """One control-interface request (see sim_vehicle/README.md); returns the reply."""
        return request(int(self.info["control_port"]), {"op": op, **fields})

    def alive(self) -> bool:
        """Whether the process is still running."""
        return self.proc is not None and self.proc.poll() is None

    def stop(self) -> int | None:
        """SIGTERM, wait, SIGKILL if needed; returns the exit code."""
        if self.proc is None:
            return None
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.returncode = self.proc.returncode
        return self.returncode

    def stdout(self) -> str:
        """What the simulator printed so far."""
        return self.stdout_path.read_text(errors="replace") if self.stdout_path.exists() else ""

    def stderr(self) -> str:
        """What the simulator printed to stderr so far."""
        return self.stderr_path.read_text(errors="replace") if self.stderr_path.exists() else ""


class RecordingPort:
    """A core Port that keeps every message it is given, decoded (for tests of the core)."""

    def __init__(self, sysid: int, open_: bool = True) -> None:
        from flock_mav.protocol import codec
        from flock_mav.protocol.dialect import parser

        self._codec = codec
        self._mav = parser()
        self._channel = codec.Channel(sysid, 1)
        self.open = open_
        self.messages: list[Any] = []

    def send(self, kind: int, spec: Any, payload: bytes) -> None:
        frame = self._channel.pack_payload(spec, payload)
        self.messages.append(self._mav.decode(bytearray(frame)))

    def send_all(self, kind: int, spec: Any, payloads: Any) -> None:
        for payload in payloads:
            self.send(kind, spec, payload)

    def accepts(self, kind: int) -> bool:
        return self.open

    def flush(self) -> None:
        pass

    def of_type(self, name: str) -> list[Any]:
        """The recorded messages of one type, oldest first."""
        return [m for m in self.messages if m.get_type() == name]

    def clear(self) -> None:
        """Forget what was recorded."""
        self.messages.clear()


class DatagramRecorder:
    """Stands in for a link's tlog tap: keeps every datagram the endpoint sends."""

    def __init__(self) -> None:
        self.datagrams: list[bytes] = []

    def add_datagram(self, datagram: bytes) -> None:
        """What a Tap is given for each datagram sent."""
        self.datagrams.append(datagram)


def record_every_link(sim: Any) -> list[DatagramRecorder]:
    """A recorder on each link of an in-process Simulation, vehicle by vehicle, ground then companion."""
    recorders = []
    for pair in sim.ports:
        for port in pair:
            port.endpoint.tap = DatagramRecorder()
            recorders.append(port.endpoint.tap)
    return recorders


class CoreHarness:
    """A SimCore with RecordingPorts, and a ground station / agent that talk to it in-process."""

    def __init__(self, config: Any, epoch_us: int = 1_700_000_000_000_000) -> None:
        from flock_mav.protocol.dialect import parser
        from sim_vehicle.core import SimCore

        self.core = SimCore(config, epoch_us)
        self.ports = [[RecordingPort(int(s)), RecordingPort(int(s))] for s in self.core.sysids]
        self.core.attach(self.ports)
        self.gcs = parser(255, 190)
        self.agent = parser(0, 191)
        self.wall_s = 0.0

    def send(self, i: int, msg: Any, link: int = 0, source: Any = None) -> None:
        """Deliver one pymavlink message object to vehicle i, as if it came over `link`."""
        mav = source or self.gcs
        frame = msg.pack(mav)
        self.core.receive(i, link, mav.decode(bytearray(frame)), self.wall_s)

    def command(self, i: int, command: int, *params: float, link: int = 0) -> int | None:
        """COMMAND_LONG to vehicle i; returns the MAV_RESULT of its COMMAND_ACK (None if none)."""
        p = [*params, *[0.0] * (7 - len(params))]
        before = len(self.ports[i][link].of_type("COMMAND_ACK"))
        self.send(i, self.gcs.command_long_encode(int(self.core.sysids[i]), 1, command, 0, *p), link)
        acks = self.ports[i][link].of_type("COMMAND_ACK")
        return acks[-1].result if len(acks) > before else None

    def run(self, seconds: float, lockstep: bool = False) -> None:
        """Advance the core by `seconds` of sim time (the wall clock advances alike)."""
        frames = round(seconds * 1e6 / self.core.frame_us)
        for _ in range(frames):
            self.wall_s += self.core.frame_us / 1e6
            self.core.step(self.wall_s, lockstep=lockstep)

    def run_until(self, done: Any, max_s: float, step_s: float = 0.5) -> None:
        """Advance the core in steps of step_s until done() is true, for at most max_s of sim time."""
        for _ in range(int(max_s / step_s)):
            if done():
                return
            self.run(step_s)


class InProcessAgents:
    """Stand-in onboard agents for a CoreHarness: declare themselves ACTIVE, assemble snapshots and
    answer each one with a position target chosen by `policy(own_ned, robots_ned) -> target_ned`."""

    def __init__(self, harness: CoreHarness, vehicles: list[int], policy: Any) -> None:
        from flock_mav.protocol.snapshot import Assembler

        self.h = harness
        self.vehicles = vehicles
        self.policy = policy
        self.assemblers = {i: Assembler() for i in vehicles}
        self.seen = dict.fromkeys(vehicles, 0)
        self.snapshots: dict[int, list[Any]] = {i: [] for i in vehicles}
        self.silent: set[int] = set()
        self.policies: dict[int, Any] = {}
        """Per-vehicle policies that override `policy` (a test may make one agent slower)."""
        self.lose_parts: dict[int, int] = {}
        """Per vehicle, how many of its next snapshot parts are lost on the way (a lossy link)."""

    def heartbeat(self, status: int | None = None) -> None:
        """Each agent's HEARTBEAT on its companion link (ACTIVE by default)."""
        from flock_mav.protocol.dialect import mavlink as M

        for i in self.vehicles:
            msg = self.h.agent.heartbeat_encode(
                M.MAV_TYPE_ONBOARD_CONTROLLER,
                M.MAV_AUTOPILOT_INVALID,
                0,
                0,
                M.MAV_STATE_ACTIVE if status is None else status,
            )
            self.h.send(i, msg, link=1, source=self.h.agent)

    def answer(self) -> int:
        """Answer every snapshot completed since the last call; returns how many were answered."""
        n = 0
        for i in self.vehicles:
            port = self.h.ports[i][1]
            new = port.messages[self.seen[i] :]
            self.seen[i] = len(port.messages)
            for m in new:
                if m.get_type() != "FLOCK_SNAPSHOT":
                    continue
                if self.lose_parts.get(i, 0) > 0:
                    self.lose_parts[i] -= 1
                    continue
                snap = self.assemblers[i].add(m)
                if snap is None:
                    continue
                self.snapshots[i].append(snap)
                if i in self.silent:
                    continue
                x, y, z = self.policies.get(i, self.policy)(snap.own_ned, snap.robots_ned)
                sysid = int(self.h.core.sysids[i])
                sp = self.h.agent.set_position_target_local_ned_encode(
                    snap.time_boot_ms, sysid, 1, 1, 0x0DF8, x, y, z, 0, 0, 0, 0, 0, 0, 0, 0
                )
                self.h.send(i, sp, link=1, source=self.h.agent)
                n += 1
        return n

    def run(self, seconds: float, heartbeat_every_s: float = 1.0) -> None:
        """Advance the harness, keeping the agents' heartbeats alive and answering snapshots."""
        frames = round(seconds * 1e6 / self.h.core.frame_us)
        every = max(1, round(heartbeat_every_s * 1e6 / self.h.core.frame_us))
        for k in range(frames):
            if k % every == 0:
                self.heartbeat()
            self.h.run(self.h.core.frame_us / 1e6)
            self.answer()


class UdpStubAgent:
    """A minimal onboard agent over real UDP (a thread): ACTIVE heartbeats, snapshots assembled and
    each answered with `policy(own_ned, robots_ned) -> target_ned` as SET_POSITION_TARGET_LOCAL_NED."""

    def __init__(self, port: int, sysid: int, policy: Any, heartbeat_s: float = 0.5) -> None:
        import threading

        from flock_mav.protocol.dialect import mavutil_connection
        from flock_mav.protocol.identity import AGENT_COMPID
        from flock_mav.protocol.snapshot import Assembler

        self.conn = mavutil_connection(f"udpout:127.0.0.1:{port}", source_system=sysid, source_component=AGENT_COMPID)
        self.sysid = sysid
        self.policy = policy
        self.heartbeat_s = heartbeat_s
        self.assembler = Assembler()
        self.answered = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def __enter__(self) -> UdpStubAgent:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def stop(self) -> None:
        """Stop the thread and close the socket."""
        self._stop.set()
        self._thread.join(5.0)
        self.conn.close()

    def _run(self) -> None:
        from flock_mav.protocol.dialect import mavlink as M

        next_hb = 0.0
        while not self._stop.is_set():
            now = time.monotonic()
            if now >= next_hb:
                self.conn.mav.heartbeat_send(
                    M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE
                )
                next_hb = now + self.heartbeat_s
            m = self.conn.recv_match(type="FLOCK_SNAPSHOT", blocking=True, timeout=0.05)
            if m is None:
                continue
            snap = self.assembler.add(m)
            if snap is None:
                continue
            x, y, z = self.policy(snap.own_ned, snap.robots_ned)
            self.conn.mav.set_position_target_local_ned_send(
                snap.time_boot_ms, self.sysid, 1, M.MAV_FRAME_LOCAL_NED, 0x0DF8, x, y, z, 0, 0, 0, 0, 0, 0, 0, 0
            )
            self.answered += 1
