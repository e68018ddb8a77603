"""Clients of the simulator's control interface (JSON Lines over TCP, sim_vehicle/README.md).

With a token (the run's `control.token`, the simulator's --control-token) every request carries it.

`AsyncSimControl` is the runner's: every request is awaited with a deadline, so a simulator that hangs
never blocks the event loop (signals, the ground station and the stop go on). `SimControl` is a
blocking client for scripts. Both frame requests and read replies with the same two functions.
"""

from __future__ import annotations

import asyncio
import json
import socket
from typing import Any

from flock_mav.errors import FlockMavError

REQUEST_TIMEOUT_S = 10.0
"""How long a reply may take before the simulator counts as not answering."""
MAX_REPLY_BYTES = 16 * 1024 * 1024
"""Longest reply line read (a status of a large fleet is tens of kilobytes)."""


class ControlError(FlockMavError):
    """The simulator refused a request, or its control interface went away or stopped answering."""


def encode_request(op: str, fields: dict[str, Any], token: str | None = None) -> bytes:
    """One request line: `{"op": op, **fields}`, with the control token if the simulator wants one."""
    req = {"op": op, **fields}
    if token is not None:
        req["token"] = token
    return (json.dumps(req) + "\n").encode()


def decode_reply(op: str, line: bytes | str) -> dict[str, Any]:
    """The reply to `op`; ControlError unless it says ok."""
    if not line:
        raise ControlError(f"control interface: {op}: the simulator closed the connection")
    try:
        reply = json.loads(line)
    except (ValueError, RecursionError):  # RecursionError: a line of thousands of '['s
        raise ControlError(f"control interface: {op}: a reply that is not JSON: {line[:200]!r}") from None
    if not isinstance(reply, dict) or not reply.get("ok"):
        raise ControlError(f"control interface: {op}: {reply.get('error') if isinstance(reply, dict) else reply}")
    return reply


class AsyncSimControl:
    """One connection to the control port for asyncio code; `await request(op, **fields)`.

    A request that times out or is cancelled leaves its reply unread, so the connection is closed then
    (a late reply must never be taken for the answer to the next request)."""

    def __init__(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter, timeout_s: float,
                 token: str | None = None) -> None:
        self._reader = reader
        self._writer = writer
        self.timeout_s = timeout_s
        self._token = token
        self._broken: str | None = None

    @classmethod
    async def connect(cls, port: int, host: str = "127.0.0.1",
                      timeout_s: float = REQUEST_TIMEOUT_S, token: str | None = None) -> AsyncSimControl:
        """Open the connection (ControlError if the port does not accept it within `timeout_s`); `token`
        goes with every request (the simulator's --control-token)."""
        try:
            reader, writer = await asyncio.wait_for(asyncio.open_connection(host, port, limit=MAX_REPLY_BYTES),
                                                    timeout_s)
        except (OSError, TimeoutError) as exc:
            raise ControlError(f"control interface on port {port}: {exc or 'no connection'}") from None
        return cls(reader, writer, timeout_s, token)

    async def request(self, op: str, timeout_s: float | None = None, **fields: Any) -> dict[str, Any]:
        """Send `{"op": op, **fields}` and await the reply (ControlError unless ok, or after `timeout_s`)."""
        if self._broken is not None:
            raise ControlError(f"control interface: {op}: connection closed ({self._broken})")
        limit = self.timeout_s if timeout_s is None else timeout_s
        done = False
        try:
            self._writer.write(encode_request(op, fields, self._token))
            line = await asyncio.wait_for(self._exchange(), limit)
            done = True
        except TimeoutError:
            self._broken = f"no reply to {op} within {limit:g} s"
            raise ControlError(f"control interface: {op}: the simulator did not answer within {limit:g} s") from None
        except (OSError, ValueError, asyncio.IncompleteReadError, asyncio.LimitOverrunError) as exc:
            self._broken = str(exc) or type(exc).__name__
            raise ControlError(f"control interface: {op}: {self._broken}") from None
        finally:
            if not done:
                self._broken = self._broken or f"{op} was cancelled"
                self._writer.close()
        return decode_reply(op, line)

    async def _exchange(self) -> bytes:
        await self._writer.drain()
        return await self._reader.readline()

    def close(self) -> None:
        """Close the connection (the simulator keeps running)."""
        self._broken = self._broken or "closed"
        self._writer.close()


class SimControl:
    """A blocking connection to the control port for scripts; `request` sends one op and returns its reply."""

    def __init__(self, port: int, host: str = "127.0.0.1", timeout_s: float = REQUEST_TIMEOUT_S,
                 token: str | None = None) -> None:
        self._token = token
        self._sock = socket.create_connection((host, port), timeout=timeout_s)
        self._file = self._sock.makefile("rb")

    def request(self, op: str, **fields: Any) -> dict[str, Any]:
        """Send `{"op": op, **fields}`; ControlError unless the reply says ok."""
        try:
            self._sock.sendall(encode_request(op, fields, self._token))
            line = self._file.readline(MAX_REPLY_BYTES)
        except OSError as exc:
            raise ControlError(f"control interface: {op}: {exc}") from None
        return decode_reply(op, line)

    def close(self) -> None:
        """Close the connection (the simulator keeps running)."""
        try:
            self._file.close()
            self._sock.close()
        except OSError:
            pass
