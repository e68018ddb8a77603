"""The simulator's control interface: JSON Lines over TCP on 127.0.0.1 (see sim_vehicle/README.md).

Never on the MAVLink `--bind` address. With a token (`--control-token FILE`), every request must
carry it as "token" or is refused (and counted); without, any local client is trusted.

One request per line, one reply per request, in order: `{"op": "crash", "vehicle": 2, "at_s": 30}`
-> `{"ok": true, ...}` or `{"ok": false, "error": "..."}`. An optional "id" (string, number or
null) is echoed. This file only carries bytes; what the operations do is decided in sim.py.

Nothing a client sends can stop the simulator or stall its loop: every request is answered on its
own (bad JSON, bad UTF-8, too deep, too long: an error reply naming the rule, never a Python
exception's text), a line longer than MAX_LINE is answered once and skipped, a client handles at
most MAX_REQUESTS_PER_WAKE requests per wake, and replies leave by non-blocking sends: a client
that leaves more than MAX_UNSENT bytes of replies unread is dropped, never waited for.
"""

from __future__ import annotations

import contextlib
import hmac
import json
import math
import selectors
import socket
import sys
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from sim_vehicle.links import bind_or_explain

MAX_LINE = 65536
"""Longest request line in bytes (newline excluded)."""
MAX_UNSENT = 1 << 20
"""Bytes of replies a client may leave unread before it is dropped."""
MAX_REQUESTS_PER_WAKE = 32
"""Requests handled per client each time the loop services the control interface."""
MAX_CLIENTS = 64
MAX_WAITING = 1024
"""Deferred (`wait`) requests one client may have outstanding."""
RECV_BYTES = 65536
SEND_BUFFER_BYTES = 65536
"""The kernel's send buffer of each client socket (fixed, so what a client may leave unread is bounded)."""


@dataclass
class Deferred:
    """A reply that waits for sim time `until_us` (the `wait` operation)."""

    until_us: int
    reply: dict[str, Any]


class _Client:
    def __init__(self, sock: socket.socket) -> None:
        self.sock = sock
        self.inbuf = bytearray()
        self.outbuf = bytearray()
        self.waiting: list[Deferred] = []
        self.skipping = False
        """The tail of an over-long line (already answered) is being discarded up to its newline."""
        self.events = selectors.EVENT_READ
        self.closed = False


class BadRequest(ValueError):
    """A request line that is not a JSON object; the message says which rule it breaks."""


def _finite_float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise BadRequest("numbers must be finite")
    return value


def _no_constant(name: str) -> float:
    raise BadRequest(f"{name} is not a number")


def parse_request(line: bytes) -> dict[str, Any]:
    """One request line -> the request object; raises BadRequest saying what is wrong."""
    try:
        text = line.decode("utf-8")
    except UnicodeDecodeError:
        raise BadRequest("request is not UTF-8") from None
    try:
        req = json.loads(text, parse_float=_finite_float, parse_constant=_no_constant)
    except BadRequest:
        raise
    except RecursionError:
        raise BadRequest("request is nested too deeply") from None
    except ValueError:
        raise BadRequest("request is not valid JSON") from None
    if not isinstance(req, dict):
        raise BadRequest("a request must be a JSON object")
    rid = req.get("id")
    if not (rid is None or isinstance(rid, str | int | float)):
        raise BadRequest("id must be a string, a number or null")
    return req


class ControlServer:
    """Accepts clients and turns their lines into calls of `handle(request) -> reply`."""

    def __init__(
        self,
        bind: str,
        port: int,
        selector: selectors.BaseSelector,
        handle: Callable[[dict[str, Any]], dict[str, Any] | Deferred],
        token: str | None = None,
    ) -> None:
        self.token = token
        """Every request must carry this as "token" (None: any client of the loopback port is trusted)."""
        self.refused = 0
        """Requests refused for a missing or wrong token."""
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        bind_or_explain(self.sock, bind, port, "control interface")
        self.sock.listen(16)
        self.sock.setblocking(False)
        self.port = self.sock.getsockname()[1]
        self._sel = selector
        self._handle = handle
        self._clients: dict[socket.socket, _Client] = {}
        self._backlog: dict[socket.socket, _Client] = {}
        """Clients with whole request lines not yet handled (their reading waits until these are)."""
        self.dropped = 0
        """Clients dropped for leaving too many replies unread."""
        selector.register(self.sock, selectors.EVENT_READ, ("control-listen", None))

    def on_ready(self, which: str, sock: socket.socket, events: int = selectors.EVENT_READ) -> None:
        """Called by the event loop for a ready listening socket or client (`events`: the selector's mask)."""
        if which == "control-listen":
            self._accept()
            return
        client = self._clients.get(sock)
        if client is None:
            return
        if events & selectors.EVENT_WRITE:
            self._flush(client)
        if events & selectors.EVENT_READ and not client.closed:
            self._read(client)

    def _accept(self) -> None:
        try:
            conn, _ = self.sock.accept()
        except OSError:
            return
        if len(self._clients) >= MAX_CLIENTS:
            conn.close()
            return
        conn.setblocking(False)
        conn.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, SEND_BUFFER_BYTES)
        client = _Client(conn)
        self._clients[conn] = client
        self._sel.register(conn, client.events, ("control", conn))

    def _read(self, client: _Client) -> None:
        try:
            data = client.sock.recv(RECV_BYTES)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            data = b""
        if not data:
            self._drop(client)
            return
        client.inbuf += data
        self._serve(client)

    def _serve(self, client: _Client) -> None:
        """Handle up to MAX_REQUESTS_PER_WAKE whole lines; the rest wait in the backlog."""
        buf = client.inbuf
        handled = 0
        while not client.closed:
            nl = buf.find(b"\n")
            if nl < 0:
                if len(buf) > MAX_LINE:
                    if not client.skipping:
                        self._send(client, _error(f"request line longer than {MAX_LINE} bytes"))
                        client.skipping = True
                    buf.clear()
                break
            if handled >= MAX_REQUESTS_PER_WAKE:
                break
            line = bytes(buf[:nl])
            del buf[: nl + 1]
            if client.skipping:
                client.skipping = False  # the end of a line already answered
                continue
            if len(line) > MAX_LINE:
                self._send(client, _error(f"request line longer than {MAX_LINE} bytes"))
            elif line.strip():
                self._request(client, line)
            handled += 1
        if client.closed:
            return
        if b"\n" in buf:
            self._backlog[client.sock] = client
        else:
            self._backlog.pop(client.sock, None)
        self._interest(client)

    def service(self) -> None:
        """Handle some more of every backlogged client's requests (the loop calls this after each poll)."""
        for client in list(self._backlog.values()):
            self._serve(client)

    def busy(self) -> bool:
        """Whether requests already received wait to be handled."""
        return bool(self._backlog)

    def _request(self, client: _Client, line: bytes) -> None:
        try:
            req = parse_request(line)
        except BadRequest as exc:
            self._send(client, _error(f"bad request: {exc}"))
            return
        if self.token is not None:
            given = req.pop("token", None)
            if not (isinstance(given, str) and hmac.compare_digest(given.encode(), self.token.encode())):
                self.refused += 1
                rep = _error("unauthenticated: this control interface needs the run's token (--control-token)")
                if "id" in req:
                    rep["id"] = req["id"]
                self._send(client, rep)
                return
        try:
            rep = self._handle(req)
        except Exception:  # a bad request must never stop the simulator; the trace goes to the log
            print(f"sim-vehicle: control request {line[:200]!r} failed:", file=sys.stderr)
            traceback.print_exc(file=sys.stderr)
            rep = _error("internal error handling this request; see the simulator's log")
        if isinstance(rep, Deferred):
            if len(client.waiting) >= MAX_WAITING:
                rep = _error(f"more than {MAX_WAITING} wait requests outstanding")
            else:
                if "id" in req:
                    rep.reply["id"] = req["id"]
                client.waiting.append(rep)
                return
        if "id" in req:
            rep["id"] = req["id"]
        self._send(client, rep)

    def tick(self, now_us: int, extra: Callable[[], dict[str, Any]]) -> None:
        """Answer deferred requests whose time has come (`extra()` adds the current state)."""
        for client in list(self._clients.values()):
            if not client.waiting:
                continue
            due = [d for d in client.waiting if d.until_us <= now_us]
            if due:
                client.waiting = [d for d in client.waiting if d.until_us > now_us]
                for d in due:
                    if not client.closed:
                        self._send(client, {**d.reply, **extra()})

    def _send(self, client: _Client, reply: dict[str, Any]) -> None:
        """Queue one reply line and send what the socket takes now; drop the client if too much is unread."""
        try:
            text = json.dumps(reply, allow_nan=False, default=str)
        except (ValueError, TypeError, RecursionError):
            fallback = _error("the reply could not be encoded as JSON")
            if "id" in reply:
                fallback["id"] = reply["id"]
            text = json.dumps(fallback, allow_nan=False, default=str)
        client.outbuf += (text + "\n").encode()
        self._flush(client)

    def _flush(self, client: _Client) -> None:
        out = client.outbuf
        while out:
            try:
                n = client.sock.send(out)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                self._drop(client)
                return
            del out[:n]
        if len(out) > MAX_UNSENT:
            self.dropped += 1
            self._drop(client)
            return
        self._interest(client)

    def _interest(self, client: _Client) -> None:
        """Watch for reading unless requests are backlogged, for writing while replies are unsent."""
        events = (0 if client.sock in self._backlog else selectors.EVENT_READ) | (
            selectors.EVENT_WRITE if client.outbuf else 0
        )
        if events == client.events:
            return
        if client.events:
            self._sel.unregister(client.sock)
        if events:
            self._sel.register(client.sock, events, ("control", client.sock))
        client.events = events

    def _drop(self, client: _Client) -> None:
        client.closed = True
        self._clients.pop(client.sock, None)
        self._backlog.pop(client.sock, None)
        if client.events:
            with contextlib.suppress(KeyError, ValueError):
                self._sel.unregister(client.sock)
        client.events = 0
        client.sock.close()

    def close(self) -> None:
        """Close every connection and the listening socket."""
        for client in list(self._clients.values()):
            self._drop(client)
        with contextlib.suppress(KeyError, ValueError):
            self._sel.unregister(self.sock)
        self.sock.close()


def _error(message: str) -> dict[str, Any]:
    return {"ok": False, "error": message}


def request(port: int, req: dict[str, Any], host: str = "127.0.0.1", timeout_s: float = 10.0,
            token: str | None = None) -> dict[str, Any]:
    """One request to a running simulator's control interface, and its reply (a small client)."""
    if token is not None:
        req = {**req, "token": token}
    with socket.create_connection((host, port), timeout=timeout_s) as s:
        s.sendall((json.dumps(req) + "\n").encode())
        buf = b""
        while b"\n" not in buf:
            chunk = s.recv(65536)
            if not chunk:
                raise ConnectionError("control interface closed the connection")
            buf += chunk
    return json.loads(buf.split(b"\n", 1)[0])
