"""The stop signals (Ctrl-C, SIGTERM, SIGHUP: a closed terminal or a dropped ssh session), recorded by
their handler and acted on by the loops: the one recorder of the runner, the sweep and its helpers.

A handler that raises (KeyboardInterrupt, SystemExit) fires wherever the main thread happens to be,
e.g. inside logging's lock release during a fork, where the exception is swallowed ("Exception ignored
in ...") and the signal is lost; or halfway through writing a summary. Here the handler only records
the signal's name and wakes whoever waits, in every way at once, so that no replaced handler or
wakeup fd can make a recorded signal go unacted on:
- a pipe, also the interpreter's wakeup fd (a signal that lands on another thread, e.g. one of MAVSDK's,
  still wakes the main thread's `select` at once): `fileno()` for `select` and
  `multiprocessing.connection.wait`;
- every asyncio event given to `watch`, set through its loop's `call_soon_threadsafe`.
Loops call `check` where stopping is safe, which raises `Interrupted`.

A signal ignored when the recorder is installed (nohup, a background job) stays ignored.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import signal
import threading
from types import FrameType, TracebackType
from typing import Any

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
"""SIGHUP: the terminal closed or the ssh session dropped; it stops like SIGTERM."""

_installed: list[StopSignals] = []


class Interrupted(KeyboardInterrupt):
    """Raised by a loop (never by a signal handler): a stop signal was received."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def current() -> StopSignals | None:
    """The recorder installed in this process (inherited by a forked worker), if any."""
    return _installed[-1] if _installed else None


class StopSignals:
    """Records every stop signal (`names`, in order; `first`, `received`); also a context manager
    (install on entry, restore on exit)."""

    def __init__(self, signals: tuple[int, ...] = STOP_SIGNALS) -> None:
        self.signals = signals
        self.names: list[str] = []
        self.received: int | None = None
        """The first signal's number."""
        self._r = self._w = -1
        self._previous: dict[int, Any] = {}
        self._previous_wakeup: int | None = None
        self._watchers: list[tuple[asyncio.AbstractEventLoop, asyncio.Event]] = []

    @property
    def first(self) -> str | None:
        """The first signal's name, if one came."""
        return self.names[0] if self.names else None

    def fileno(self) -> int:
        """The pipe's read end (readable once a signal came), for `select` or `multiprocessing.connection.wait`."""
        return self._r

    def _handler(self, signum: int, _frame: FrameType | None) -> None:
        self.names.append(signal.Signals(signum).name)
        if self.received is None:
            self.received = signum
        with contextlib.suppress(OSError):
            os.write(self._w, b"\0")
        for loop, event in list(self._watchers):
            with contextlib.suppress(RuntimeError):  # a closed loop
                loop.call_soon_threadsafe(event.set)

    def _open(self) -> None:
        self._r, self._w = os.pipe()
        os.set_blocking(self._r, False)
        os.set_blocking(self._w, False)

    def install(self) -> bool:
        """Record the stop signals from now on (again after a library replaced a handler). A signal
        ignored when first installed stays ignored. Main thread only: False elsewhere, and nothing changes."""
        if threading.current_thread() is not threading.main_thread():
            return False
        if self._r < 0:
            self._open()
        for sig in self.signals:
            if sig not in self._previous:
                self._previous[sig] = signal.getsignal(sig)
            if self._previous[sig] != signal.SIG_IGN:
                signal.signal(sig, self._handler)
        wakeup = signal.set_wakeup_fd(self._w, warn_on_full_buffer=False)
        if self._previous_wakeup is None:
            self._previous_wakeup = wakeup
        if self not in _installed:
            _installed.append(self)
        return True

    def restore(self) -> None:
        """The handlers and wakeup fd from before the first `install`; the pipe closed."""
        for sig, previous in self._previous.items():
            signal.signal(sig, previous if previous is not None else signal.SIG_DFL)
        self._previous.clear()
        if self._previous_wakeup is not None:
            signal.set_wakeup_fd(self._previous_wakeup)
            self._previous_wakeup = None
        self._close()
        if self in _installed:
            _installed.remove(self)

    def __enter__(self) -> StopSignals:
        self.install()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.restore()

    def after_fork(self) -> None:
        """In a forked worker: a pipe (and wakeup fd) of its own, as the inherited one wakes the parent.
        A signal the worker got since the fork stays recorded."""
        self._close()
        self._open()
        if self in _installed:
            signal.set_wakeup_fd(self._w, warn_on_full_buffer=False)

    def default_action(self) -> None:
        """In a worker with nothing to clean up: the kernel's action ends it on a stop signal."""
        for sig in self.signals:
            if signal.getsignal(sig) != signal.SIG_IGN:
                signal.signal(sig, signal.SIG_DFL)

    def drain(self) -> None:
        """Empty the pipe (so a wait does not wake again for the same signal)."""
        with contextlib.suppress(OSError):
            while os.read(self._r, 512):
                pass

    def check(self) -> None:
        """Raise `Interrupted` if a stop signal was received."""
        if self.received is not None:
            raise Interrupted(self.received)

    def watch(self, loop: asyncio.AbstractEventLoop, stop: asyncio.Event) -> None:
        """Set `stop` as soon as a stop signal comes (at once if one came already)."""
        assert self._r >= 0, "watch() on a recorder that is not installed"

        def readable() -> None:
            self.drain()
            if self.names:
                stop.set()

        self._watchers.append((loop, stop))
        loop.add_reader(self._r, readable)
        if self.names:
            stop.set()

    def unwatch(self, loop: asyncio.AbstractEventLoop) -> None:
        """Stop waking `loop` (signals are still recorded)."""
        self._watchers = [(lp, ev) for lp, ev in self._watchers if lp is not loop]
        if self._r >= 0:
            loop.remove_reader(self._r)

    def _close(self) -> None:
        for fd in (self._r, self._w):
            if fd >= 0:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self._r = self._w = -1
