"""The sans-IO algorithm interface: (snapshot, memory, params) -> (destination, memory, report).

Everything an algorithm sees is in its own private frame (thesis frame axes: x east, y north,
metres; origin wherever the robot's frame puts it). It never sees identities, clocks, sockets or
randomness. The Look-Compute-Move engine and the per-vehicle agent call the same `step`.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar, Protocol

import numpy as np

from flock_mav.errors import ParameterError

_EMPTY = np.zeros((0, 2))
_EMPTY.setflags(write=False)


@dataclass(frozen=True, slots=True)
class Snapshot:
    """What one robot sees at its Look, in its own frame.

    points: (m, 2) positions of every robot it sees, itself and crashed robots included, in an order
        that depends on positions only (the engine and the agent sort them), never on identities.
    own: (2,) the observing robot's own position (also one of `points`).
    obstacle_points: (q, 2) the nearest point O_k of each obstacle within sensing range (chapter 7).
    path: (w, 2) the leader path's waypoints, converted to this robot's frame (may be empty).
    """

    points: np.ndarray
    own: np.ndarray
    obstacle_points: np.ndarray = field(default_factory=lambda: _EMPTY)
    path: np.ndarray = field(default_factory=lambda: _EMPTY)

    @property
    def others(self) -> np.ndarray:
        """The seen positions other than the robot's own (one copy of `own` removed)."""
        d = np.abs(self.points - self.own).max(axis=1)
        i = int(np.argmin(d))
        return np.delete(self.points, i, axis=0)


@dataclass(frozen=True, slots=True)
class Report:
    """What an activation believed, in the robot's own frame; the engine or review maps it to ids.

    rank_sequence: (m, 2) positions of correct robots in rank order (leader first), if ranked.
    leader: (2,) the believed leader's position.
    suspected: (s, 2) positions currently suspected to be crashed.
    target: (2,) the robot's formation target (not necessarily its destination this activation).
    values: algorithm-specific scalars (zone kind, zone radius, phase), for traces and telemetry.
    """

    rank_sequence: np.ndarray | None = None
    leader: np.ndarray | None = None
    suspected: np.ndarray | None = None
    target: np.ndarray | None = None
    values: Mapping[str, float | int | str | bool] = field(default_factory=dict)


@dataclass(frozen=True, slots=True)
class StepResult:
    """The Compute phase's output: where to go, the new memory, and what the robot believed."""

    destination: np.ndarray
    memory: Any
    report: Report | None = None


class Algorithm(Protocol):
    """A flocking algorithm as the thesis states it: one pure step per activation."""

    name: ClassVar[str]
    oblivious: ClassVar[bool]
    Params: ClassVar[type]

    def check(self, params: Any, n_robots: int, n_crashes: int) -> None:
        """Raise ParameterError when params cannot work for this many robots and crashes."""

    def initial_memory(self, params: Any) -> Any:
        """The memory a robot starts with (None for an oblivious algorithm)."""

    def step(self, snapshot: Snapshot, memory: Any, params: Any) -> StepResult:
        """One Compute phase."""


def key_values(items: Iterable[str], option: str = "--param") -> dict[str, str]:
    """`KEY=VALUE` command-line items as a dict (the last of a repeated key wins); a ParameterError
    naming `option` for an item without `=`."""
    out: dict[str, str] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep:
            raise ParameterError(option, "use KEY=VALUE", item)
        out[key] = value
    return out


def params_from_mapping(cls: type, values: Mapping[str, object], where: str = "params") -> Any:
    """Build the frozen params dataclass `cls` from strings or plain values, naming bad fields.

    Used by the CLI (`--param k=2`) and mission files alike, so both report errors the same way.
    """
    fields = {f.name: f for f in dataclasses.fields(cls)}
    hints = typing.get_type_hints(cls)
    unknown = sorted(set(values) - set(fields))
    if unknown:
        raise ParameterError(f"{where}.{unknown[0]}", f"unknown parameter; known: {', '.join(sorted(fields))}")
    kwargs: dict[str, object] = {}
    for name, raw in values.items():
        kwargs[name] = _coerce(hints[name], raw, f"{where}.{name}")
    try:
        return cls(**kwargs)
    except TypeError as exc:
        raise ParameterError(where, str(exc)) from exc


def _coerce(hint: object, raw: object, name: str) -> object:
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        blank = raw is None or (isinstance(raw, str) and raw.lower() in ("none", ""))
        if blank and type(None) in args:
            return None
        inner = [a for a in args if a is not type(None)]
        return _coerce(inner[0], raw, name)
    if origin is tuple:
        items = raw.split(",") if isinstance(raw, str) else list(raw)  # type: ignore[arg-type]
        elem = args[0] if args else float
        if len(args) == 2 and args[1] is Ellipsis or len(args) == 1:
            return tuple(_coerce(elem, x, name) for x in items)
        return tuple(_coerce(a, x, name) for a, x in zip(args, items, strict=True))
    try:
        if hint is bool:
            if isinstance(raw, str):
                if raw.lower() in ("1", "true", "yes", "on"):
                    return True
                if raw.lower() in ("0", "false", "no", "off"):
                    return False
                raise ValueError(raw)
            return bool(raw)
        if hint is int:
            if isinstance(raw, float) and not raw.is_integer():
                raise ValueError(raw)
            return int(raw)  # type: ignore[call-overload]
        if hint is float:
            return float(raw)  # type: ignore[arg-type]
        if hint is str:
            return str(raw)
    except (TypeError, ValueError) as exc:
        raise ParameterError(name, f"must be {getattr(hint, '__name__', hint)}", raw) from exc
    return raw
