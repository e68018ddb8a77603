"""The README's command lines use only options their command has (a new user copies them), and it says
what pymavlink's tools need besides `flock-mav dialect --install`."""

from __future__ import annotations

import re
from pathlib import Path

from flock_mav.cli import build_parser

README = Path(__file__).resolve().parents[1] / "README.md"


def _options(command: str) -> set[str]:
    parser = build_parser(command)
    sub = next(a for a in parser._actions if a.dest == "command").choices[command]
    return {s for a in sub._actions for s in a.option_strings}


def test_readme_command_lines_use_only_their_commands_options():
    wrong = []
    for line in README.read_text().splitlines():
        m = re.match(r"\s*flock-mav ([a-z-]+)\b(.*)", line)
        if not m or m.group(1) in ("sweep",):  # sweep has sub-subcommands (sweep report DIR)
            continue
        known = _options(m.group(1))
        wrong += [f"{line.strip()}: {o}" for o in re.findall(r"(?<![\w-])--[a-z][a-z0-9-]*", m.group(2))
                  if o not in known]
    assert not wrong, wrong


def test_readme_says_pymavlink_tools_need_the_dialect_named():
    from flock_mav.dialect_cmd import DIALECT_NAME

    text = " ".join(README.read_text().split())
    at = text.index("after `flock-mav dialect --install`")
    said = text[at:at + 300]
    assert f"--dialect {DIALECT_NAME}" in said and f"MAVLINK_DIALECT={DIALECT_NAME}" in said, said
