"""Replay an explicit list of decisions: a counterexample found once is replayed forever."""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path

from flock_mav.errors import ParameterError
from flock_mav.schedule.events import LOOK, MOVE, ScheduleEvent


class ReplayScheduler:
    """Yields the given events in order, dropping those of retired robots."""

    def __init__(self, events: Iterable[ScheduleEvent], model: str) -> None:
        self.model = model
        self._events = list(events)
        last = float("-inf")
        for i, e in enumerate(self._events):
            if e.kind not in (LOOK, MOVE):
                raise ParameterError(f"schedule[{i}].kind", "must be 'look' or 'move'", e.kind)
            if e.t < last:
                raise ParameterError(f"schedule[{i}].t", "times must be nondecreasing", e.t)
            if e.kind == MOVE and not e.t_end >= e.t:
                raise ParameterError(f"schedule[{i}].t_end", "a Move must end at or after it starts", e.t_end)
            last = e.t
        self._i = 0
        self._retired: set[int] = set()

    def retire(self, robot: int) -> None:
        self._retired.add(robot)

    def next_event(self) -> ScheduleEvent | None:
        while self._i < len(self._events):
            e = self._events[self._i]
            self._i += 1
            if e.robot not in self._retired:
                return e
        return None


def load_schedule(path: str | Path, option: str = "schedule") -> list[ScheduleEvent]:
    """Read a schedule: JSON Lines of decisions ({"t", "kind", "robot", ...}), or an engine trace,
    whose `look` and `move_start` events are the decisions that produced it. A file that cannot be
    read or parsed is a ParameterError naming `option` (the CLI's one error line, exit 2)."""
    try:
        return _parse_schedule(Path(path).read_text())
    except OSError as exc:
        raise ParameterError(option, f"cannot read {path}: {exc.strerror or exc}") from None
    except (ValueError, KeyError, TypeError, AttributeError) as exc:
        raise ParameterError(option, f"{path} is not a schedule or trace file ({type(exc).__name__}: {exc})") from None


def _parse_schedule(text: str) -> list[ScheduleEvent]:
    out: list[ScheduleEvent] = []
    for line in text.splitlines():
        if not line.strip():
            continue
        d = json.loads(line)
        event = d.get("event")
        if event == "look":
            out.append(ScheduleEvent(float(d["t"]), LOOK, int(d["robot"])))
        elif event == "move_start":
            out.append(ScheduleEvent(float(d["t"]), MOVE, int(d["robot"]), float(d["t_end"]),
                                     float(d["fraction"])))
        elif event is None and "kind" in d:
            out.append(ScheduleEvent.from_dict(d))
    return out
