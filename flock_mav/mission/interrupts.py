"""The signals that end a run (Ctrl-C, SIGTERM, a closed terminal), every one recorded.

Installed for the whole command, flight, review and summary alike: the handler only appends the
signal's name, and the interpreter's wakeup file descriptor wakes the event loop, which then stops the
run. A later Ctrl-C is one more record, never a KeyboardInterrupt halfway through writing a summary.
"""

from __future__ import annotations

import asyncio
import signal
import socket
from types import FrameType, TracebackType
from typing import Any

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
"""SIGHUP: the terminal closed or ssh dropped; the run ends as on SIGTERM."""


class SignalLog:
    """A context manager: while inside, the stop signals are recorded in `names` (in order)."""

    def __init__(self) -> None:
        self.names: list[str] = []
        self._old: dict[int, Any] = {}
        self._old_wakeup = -1
        self._socks: tuple[socket.socket, socket.socket] | None = None

    @property
    def first(self) -> str | None:
        """The signal that stopped the run, if any came."""
        return self.names[0] if self.names else None

    def __enter__(self) -> SignalLog:
        r, w = socket.socketpair()
        r.setblocking(False)
        w.setblocking(False)
        self._socks = (r, w)
        self._old_wakeup = signal.set_wakeup_fd(w.fileno(), warn_on_full_buffer=False)
        for sig in STOP_SIGNALS:
            self._old[sig] = signal.signal(sig, self._record)
        return self

    def _record(self, signum: int, _frame: FrameType | None) -> None:
        self.names.append(signal.Signals(signum).name)

    def watch(self, loop: asyncio.AbstractEventLoop, stop: asyncio.Event) -> None:
        """Set `stop` as soon as a stop signal comes (at once if one came already)."""
        assert self._socks is not None, "watch() outside the SignalLog's with-block"
        r = self._socks[0]
        stop_numbers = {int(s) for s in STOP_SIGNALS}

        def readable() -> None:
            woke = b""
            while True:
                try:
                    chunk = r.recv(4096)
                except (BlockingIOError, InterruptedError):
                    break
                if not chunk:
                    break
                woke += chunk
            if self.names or stop_numbers.intersection(woke):
                stop.set()

        loop.add_reader(r.fileno(), readable)
        if self.names:
            stop.set()

    def unwatch(self, loop: asyncio.AbstractEventLoop) -> None:
        """Stop waking `loop` (signals are still recorded)."""
        if self._socks is not None:
            loop.remove_reader(self._socks[0].fileno())

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, signal.SIG_DFL if old is None else old)
        self._old.clear()
        signal.set_wakeup_fd(self._old_wakeup)
        if self._socks is not None:
            for s in self._socks:
                s.close()
            self._socks = None
