"""Shared test settings: hypothesis profiles sized for a 2-core CI machine, signals as from a terminal,
and tests that share a costly fixture kept on one pytest-xdist worker."""

import os
import signal

import pytest
from hypothesis import HealthCheck, settings

settings.register_profile("ci", max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("thorough", max_examples=400, deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


def _stop_signals_as_from_a_terminal() -> None:
    """The suite's processes start with SIGINT and SIGHUP at their defaults, however pytest was started.

    A shell starts a background job with SIGINT ignored, and `nohup` ignores SIGHUP; an ignored signal
    is inherited across exec, and our programs keep a signal ignored that was ignored when they started
    (as `nohup` asks). The tests of Ctrl-C and hang-ups are about programs started from a terminal, so
    the test process does not pass its own starter's choice on; the test of `nohup` sets it itself."""
    for sig in (signal.SIGINT, signal.SIGHUP):
        if signal.getsignal(sig) == signal.SIG_IGN:
            signal.signal(sig, signal.default_int_handler if sig == signal.SIGINT else signal.SIG_DFL)


_stop_signals_as_from_a_terminal()


SHARED_SCOPES = ("module", "package", "session")


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    """`make test` runs on two workers (`-n 2 --dist loadgroup`): tests that use one of our module- or
    session-scoped fixtures (a flown run, a reviewed log) go to one worker, so the fixture is made once;
    every other test is dealt out one by one (the shipped missions fly side by side)."""
    for item in items:
        info = getattr(item, "_fixtureinfo", None)
        if info is None:
            continue
        for name in info.names_closure:
            defs = info.name2fixturedefs.get(name)
            if defs and defs[-1].baseid and defs[-1].scope in SHARED_SCOPES:  # baseid "": pytest's own
                item.add_marker(pytest.mark.xdist_group(item.module.__name__))
                break
