"""Stop signals (SIGINT, SIGTERM, SIGHUP), recorded by their handler and acted on by the loops.

A handler that raises (KeyboardInterrupt, SystemExit) fires wherever the main thread happens to be,
e.g. inside logging's lock release during a fork, where the exception is swallowed ("Exception ignored
in ...") and the signal is lost. Here the handler only records the signal and writes a byte to a pipe:
the sweep's loops wait on that pipe (a signal wakes them at once) and call `check` where stopping is
safe, which raises `Interrupted`.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
from typing import Any

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
"""SIGHUP: the terminal closed or the ssh session dropped; it stops a sweep like SIGTERM."""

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
    """Records the first stop signal; `fileno()` becomes readable when one arrives."""

    def __init__(self, signals: tuple[int, ...] = STOP_SIGNALS) -> None:
        self.signals = signals
        self.received: int | None = None
        self._r = self._w = -1
        self._previous: dict[int, Any] = {}

    def fileno(self) -> int:
        """The pipe's read end, for `select` or `multiprocessing.connection.wait`."""
        return self._r

    def _handler(self, signum: int, frame: object) -> None:
        if self.received is None:
            self.received = signum
        with contextlib.suppress(OSError):
            os.write(self._w, b"\0")

    def _open(self) -> None:
        self._r, self._w = os.pipe()
        os.set_blocking(self._r, False)
        os.set_blocking(self._w, False)

    def install(self) -> bool:
        """Record the stop signals from now on (again after a library replaced a handler). A signal
        ignored when first installed (nohup, a background job) stays ignored. Main thread only: False
        elsewhere, and nothing changes."""
        if threading.current_thread() is not threading.main_thread():
            return False
        if self._r < 0:
            self._open()
        for sig in self.signals:
            if sig not in self._previous:
                self._previous[sig] = signal.getsignal(sig)
            if self._previous[sig] != signal.SIG_IGN:
                signal.signal(sig, self._handler)
        if self not in _installed:
            _installed.append(self)
        return True

    def restore(self) -> None:
        """The handlers from before the first `install`; the pipe closed."""
        for sig, previous in self._previous.items():
            signal.signal(sig, previous if previous is not None else signal.SIG_DFL)
        self._previous.clear()
        self._close()
        if self in _installed:
            _installed.remove(self)

    def after_fork(self) -> None:
        """In a forked worker: a pipe of its own (the inherited one wakes the parent). A signal the
        worker got since the fork stays recorded."""
        self._close()
        self._open()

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

    def _close(self) -> None:
        for fd in (self._r, self._w):
            if fd >= 0:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self._r = self._w = -1
