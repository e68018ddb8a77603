"""The Ray backend (`--ray auto|local|ADDRESS`; an optional extra: `pip install 'flock-mav[ray]'`).

Every run is one Ray task calling the same `execute_run` as the process pool, so the rows are the
same. `auto` joins the cluster this machine belongs to (RAY_ADDRESS, or one started with `ray start`)
and otherwise starts a private one for the sweep; `local` always starts a private one; anything else
is a cluster address (`HOST:PORT`, or `ray://HOST:PORT` for Ray Client). A private cluster serves this
sweep alone: its servers listen on 127.0.0.1 only, and it is stopped when the sweep ends, however the
sweep ends (a watch on the sweep's lifeline stops what is left: flock_mav/sweep/ray_reaper.py). Cluster nodes
need flock-mav installed (the same version); a run's kept files land on the node that ran it, under the
same path.

Ray 2.x clusters use token authentication by default: every process that starts or joins one needs the
cluster's token (~/.ray/auth_token, or the file RAY_AUTH_TOKEN_PATH names, or RAY_AUTH_TOKEN). A
private instance makes its own token in its own temp folder and points Ray there, so it works on a
machine that never had one and writes nothing into the home folder; joining a cluster needs its token
(docs/sweeps.md), and a missing one is refused with what to do.
"""

from __future__ import annotations

import contextlib
import logging
import os
import secrets
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from flock_mav.errors import FlockMavError
from flock_mav.lifeline import Lifeline
from flock_mav.signals import StopSignals
from flock_mav.sweep.execute import MISSION_TIMEOUT_MARGIN_S, execute_run, failed_row
from flock_mav.sweep.expand import RunSpec
from flock_mav.sweep.ray_reaper import END, MARK_ENV, TERM_GRACE_S

RAY_MISSING = "the Ray backend needs Ray, an optional extra: pip install 'flock-mav[ray]'"
SINGLE_MACHINE_ENV = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"
"""Ray's switch for single-machine mode (every server on 127.0.0.1), which it turns on by itself only on
Windows and macOS; "0" turns it on here too. Set for private instances, and by a user whose one-node
cluster (`ray start --head --node-ip-address=127.0.0.1`) must stay on the loopback."""
TOKEN_PATH_ENV = "RAY_AUTH_TOKEN_PATH"
TOKEN_ENV = "RAY_AUTH_TOKEN"
"""Ray's token sources besides ~/.ray/auth_token: a file's path, or the token itself."""
TOKEN_FILE = "auth_token"
NO_TOKEN = ("the cluster uses token authentication and this machine has no token for it: copy the head node's "
            "token (`ray get-auth-token` there) to ~/.ray/auth_token here, or to a file that RAY_AUTH_TOKEN_PATH "
            "names (docs/sweeps.md, \"Ray\")")
POLL_S = 0.5
PROBE_TIMEOUT_S = 3.0

Row = dict[str, Any]


def _import_ray() -> Any:
    try:
        import ray
    except ImportError:
        raise FlockMavError(RAY_MISSING) from None
    return ray


def ray_available() -> bool:
    """Whether Ray can be imported here."""
    try:
        _import_ray()
    except FlockMavError:
        return False
    return True


def recorded_cluster() -> str | None:
    """The cluster `ray.init("auto")` would join: RAY_ADDRESS, else the last `ray start` on this machine
    (Ray's record in its default temp folder)."""
    address = os.environ.get("RAY_ADDRESS", "").strip()
    if address:
        return address
    try:
        return (Path(tempfile.gettempdir()) / "ray" / "ray_current_cluster").read_text().strip() or None
    except OSError:
        return None


def reachable(address: str, timeout_s: float = PROBE_TIMEOUT_S) -> bool:
    """Whether something accepts a TCP connection at HOST:PORT (or ray://HOST:PORT). Ray itself waits
    minutes on a dead address (a stale record of a stopped cluster); this answers in seconds."""
    host, _, port = address.removeprefix("ray://").rpartition(":")
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s):
            return True
    except (OSError, ValueError):
        return False


def write_token(folder: str | Path) -> Path:
    """A new Ray authentication token (64 hex digits, as `ray get-auth-token --generate` makes) in
    `folder`, readable by its owner alone; returns its path."""
    path = Path(folder) / TOKEN_FILE
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(secrets.token_hex(32))
    return path


def _execute(spec: RunSpec, out: str) -> Row:
    return execute_run(spec, out)


class RayBackend:
    """Runs as Ray tasks, at most one per `cpus_per_run` CPUs of the cluster (and `workers`, if given)."""

    name = "ray"

    def __init__(self, address: str, workers: int | None = None, cpus_per_run: float = 1.0) -> None:
        self.address = address
        self.workers = workers
        self.cpus_per_run = cpus_per_run
        self.private = False
        self.note = ""
        self._temp_dir: str | None = None
        self._ray: Any = None
        self._remote: Any = None
        self._saved_env: dict[str, str | None] = {}
        self._lifeline: Lifeline | None = None
        self._reaper: subprocess.Popen[bytes] | None = None

    def __enter__(self) -> RayBackend:
        ray = self._ray = _import_ray()
        try:
            self._connect(ray)
        except BaseException:
            self.__exit__()  # a private instance that could not start leaves no temp folder or variable
            raise
        self._remote = ray.remote(num_cpus=self.cpus_per_run, max_retries=0)(_execute)
        return self

    def _connect(self, ray: Any) -> None:
        quiet = {"include_dashboard": False, "log_to_driver": False, "logging_level": logging.WARNING}
        try:
            if self.address == "auto":
                recorded = recorded_cluster()
                if recorded is not None and reachable(recorded):
                    ray.init(address="auto", **quiet)
                else:
                    self.note = (f"no Ray cluster answers at {recorded} (a stale record)" if recorded
                                 else "no Ray cluster on this machine")
                    self._start_private(ray, quiet)
            elif self.address == "local":
                self._start_private(ray, quiet)
            else:
                if not reachable(self.address):
                    raise ConnectionError(f"nothing answers at {self.address}")
                ray.init(address=self.address, **quiet)
        except ray.exceptions.AuthenticationError as exc:  # also a ConnectionError
            raise FlockMavError(f"--ray {self.address}: {NO_TOKEN}; Ray said: {exc}") from None
        except ConnectionError as exc:
            raise FlockMavError(f"--ray {self.address}: cannot connect to a Ray cluster there ({exc})") from None

    def _start_private(self, ray: Any, quiet: dict[str, Any]) -> None:
        # its own short temp folder (Ray's socket paths must fit in 107 bytes), removed at the end
        self._temp_dir = tempfile.mkdtemp(prefix="fmray-")
        self._start_reaper(self._temp_dir)
        # inherited by the Ray processes started now; restored at the end
        self._set_env(MARK_ENV, self._temp_dir)
        self._set_env(SINGLE_MACHINE_ENV, "0")
        self._set_env(TOKEN_PATH_ENV, str(write_token(self._temp_dir)))
        self._set_env(TOKEN_ENV, None)  # it would win over the file
        with contextlib.suppress(AttributeError):  # read when ray was imported; read again at each use
            ray._private.ray_constants.ENABLE_RAY_CLUSTER = False
        extra = {"num_cpus": self.workers} if self.workers else {}
        ray.init(address="local", _temp_dir=self._temp_dir, **quiet, **extra)
        self.private = True

    def _start_reaper(self, temp_dir: str) -> None:
        """The private instance's watch, on this process's lifeline (it must not carry the mark itself)."""
        self._lifeline = Lifeline()
        env = self._lifeline.env({k: v for k, v in os.environ.items() if k != MARK_ENV})
        self._reaper = subprocess.Popen([sys.executable, "-m", "flock_mav.sweep.ray_reaper", temp_dir],
                                        pass_fds=self._lifeline.pass_fds, env=env, stdin=subprocess.PIPE,
                                        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)

    def _set_env(self, name: str, value: str | None) -> None:
        self._saved_env.setdefault(name, os.environ.get(name))
        if value is None:
            os.environ.pop(name, None)
        else:
            os.environ[name] = value

    def __exit__(self, *exc: object) -> None:
        if self._ray is not None and self._ray.is_initialized():
            self._ray.shutdown()
        if self._temp_dir is not None:
            shutil.rmtree(self._temp_dir, ignore_errors=True)
        if self._lifeline is not None and self._reaper is not None:
            with contextlib.suppress(OSError), self._reaper.stdin as notice:  # type: ignore[union-attr]
                notice.write(END)
            self._lifeline.close()  # the watch stops what Ray left running, then ends
            try:
                self._reaper.wait(TERM_GRACE_S + 10.0)
            except subprocess.TimeoutExpired:
                self._reaper.kill()
                self._reaper.wait()
            self._lifeline = self._reaper = None
        for name, value in self._saved_env.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value
        self._saved_env.clear()

    def cpus(self) -> float:
        """CPUs the cluster has."""
        return float(self._ray.cluster_resources().get("CPU", 0))

    def describe(self) -> str:
        nodes = sum(1 for n in self._ray.nodes() if n.get("Alive"))
        kind = "private local Ray instance" if self.private else f"Ray cluster at {self.address}"
        if self.note:
            kind = f"{kind} ({self.note})"
        plural = "s" if nodes != 1 else ""
        return f"{kind}: {self.cpus():g} CPUs on {nodes} node{plural}, {self.window()} runs at a time"

    def window(self) -> int:
        """Runs in flight at once (so a task starts when it is submitted and its timeout means something)."""
        slots = max(1, int(self.cpus() // self.cpus_per_run))
        return min(slots, self.workers) if self.workers else slots

    def run(self, specs: Iterable[RunSpec], out: Path, emit: Callable[[Row], None],
            on_start: Callable[[RunSpec], None] | None = None, stop: StopSignals | None = None) -> None:
        """Run every spec as a task; `emit` gets each row as its task ends. A stop signal recorded by
        `stop` (or Ctrl-C) cancels the tasks and raises `Interrupted` (KeyboardInterrupt)."""
        ray = self._ray
        pending = list(specs)[::-1]
        flight: dict[Any, tuple[RunSpec, float]] = {}
        window = self.window()
        stop = stop or StopSignals(())
        try:
            while pending or flight:
                stop.check()  # after the rows of the runs that ended are emitted
                while pending and len(flight) < window:
                    stop.check()
                    spec = pending.pop()
                    flight[self._remote.remote(spec, str(out))] = (spec, time.monotonic())
                    if on_start:
                        on_start(spec)
                done, _ = ray.wait(list(flight), num_returns=1, timeout=POLL_S)
                for ref in done:
                    spec, t0 = flight.pop(ref)
                    try:
                        row = ray.get(ref)
                    except ray.exceptions.RayError as exc:
                        row = failed_row(spec, "failed", f"Ray: {type(exc).__name__}: {exc}", time.monotonic() - t0,
                                         "ray")
                    emit(row)
                now = time.monotonic()
                for ref, (spec, t0) in list(flight.items()):
                    limit = spec.options.timeout_s
                    if limit is None:
                        continue
                    limit += MISSION_TIMEOUT_MARGIN_S if spec.kind == "mission" else 0.0
                    if now - t0 > limit:
                        ray.cancel(ref, force=spec.kind == "engine")
                        del flight[ref]
                        emit(failed_row(spec, "timeout", f"the run ran longer than timeout_s = {limit:g} s and was "
                                        "cancelled", now - t0, "ray"))
        except BaseException:
            for ref, (spec, _) in flight.items():
                ray.cancel(ref, force=spec.kind == "engine")  # a mission task unwinds and stops its processes
            raise
