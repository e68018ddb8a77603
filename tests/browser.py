"""Headless Chromium for browser tests: the page's DOM after its scripts ran, or a screenshot.

Debian's `chromium` package, driven by its command line only (no driver, no download). Tests skip,
saying why, where it is missing. Every profile lives in the test's own tmp_path, and so does the
HOME Chromium sees (its crash reports and dconf cache would otherwise go to the user's ~/.config and
~/.cache).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import pytest

SIZE = (1400, 900)
"""The first screen the issue asks about: 1400 x 900 CSS pixels."""
TIMEOUT_S = 90.0


def chromium() -> str:
    """The chromium executable, or skip the test saying why."""
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        pytest.skip("no chromium on PATH (Debian: apt-get install chromium): browser tests need a real browser")
    return exe


def _args(profile: Path, budget_ms: int, size: tuple[int, int]) -> list[str]:
    return [chromium(), "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
            "--disable-background-networking", "--disable-component-update", "--disable-sync", "--hide-scrollbars",
            "--disable-extensions", f"--user-data-dir={profile}", f"--window-size={size[0]},{size[1]}",
            f"--virtual-time-budget={budget_ms}"]


def env(profile: Path) -> dict[str, str]:
    """The environment for a Chromium whose profile is `profile`: HOME and the XDG folders beside it."""
    home = profile.with_name(profile.name + "-home")
    return {**os.environ, "HOME": str(home), "XDG_CONFIG_HOME": str(home / ".config"),
            "XDG_CACHE_HOME": str(home / ".cache")}


def dump_dom(url: str, profile: Path, budget_ms: int = 3000, size: tuple[int, int] = SIZE) -> str:
    """The serialized DOM of `url` once `budget_ms` of virtual time has passed (scripts have run)."""
    p = subprocess.run([*_args(profile, budget_ms, size), "--dump-dom", url], capture_output=True, text=True,
                       timeout=TIMEOUT_S, check=False, env=env(profile))
    assert p.returncode == 0 and "<html" in p.stdout, p.stderr[-2000:]
    return p.stdout


def screenshot(url: str, png: Path, profile: Path, budget_ms: int = 3000, size: tuple[int, int] = SIZE) -> Path:
    """A PNG of the first screen of `url`."""
    p = subprocess.run([*_args(profile, budget_ms, size), f"--screenshot={png}", url], capture_output=True,
                       text=True, timeout=TIMEOUT_S, check=False, env=env(profile))
    assert p.returncode == 0 and png.exists(), p.stderr[-2000:]
    return png


class _Attrs(HTMLParser):
    def __init__(self, attr: str) -> None:
        super().__init__()
        self.attr = attr
        self.found: dict[str, dict[str, str]] = {}
        self.text: dict[str, str] = {}
        self._open: str | None = None

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        d = {k: v or "" for k, v in attrs}
        if self.attr in d:
            self.found.setdefault(d[self.attr], d)
        if d.get("id"):
            self._open = d["id"]
            self.text.setdefault(self._open, "")

    def handle_data(self, data: str) -> None:
        if self._open is not None:
            self.text[self._open] += data

    def handle_endtag(self, tag: str) -> None:
        self._open = None


def elements(dom: str, attr: str) -> dict[str, dict[str, str]]:
    """attribute value -> all attributes of the first element carrying `attr` (e.g. data-probe)."""
    p = _Attrs(attr)
    p.feed(dom)
    return p.found


def text_of(dom: str, element_id: str) -> str:
    """The text directly inside the element with this id (e.g. a JSON status element)."""
    p = _Attrs("id")
    p.feed(dom)
    return p.text.get(element_id, "")


def file_url(path: Path, fragment: str = "") -> str:
    """file:// URL of a local page, with an optional #fragment."""
    return path.resolve().as_uri() + (f"#{fragment}" if fragment else "")


def strip_tags(dom: str) -> str:
    """The page's text, tags removed (for searching)."""
    return re.sub(r"<[^>]+>", " ", dom)
