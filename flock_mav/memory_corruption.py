"""Memory corruption of thesis 6.2, applied to any algorithm memory made of dataclasses (engine and agent).

Every field of every memory is reached: scalar counters (ints), point sets and counter arrays
(numeric arrays of any shape: F_T's HistoryMove segments (h, 2, 2), Algorithm 1's counters (m,),
a rank table (R, 2), a single point (2,)), and tuples of them (F_R's history of snapshots).
Booleans and strings are not counters and are kept (no algorithm memory holds one today).

Case 1: values exchanged among themselves (array rows permuted, tuple items permuted, and the
memory's integer counters exchanged with one another). Case 2: values replaced by others (random
values of the same shape and kind). Case 3: values made equal (every row of an array, every item of
a tuple equal to one of them; every integer counter equal, to 0). Case 4: part or all of the values missing (a
random share of array rows and tuple items dropped; a fixed-size value, an integer counter or a
single point, that goes missing reads as 0).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from typing import Any

import numpy as np

CASES: tuple[int, ...] = (1, 2, 3, 4)


def corrupt_memory(memory: Any, case: int, rng: np.random.Generator) -> Any:
    """A corrupted copy of `memory` (unchanged when it holds nothing corruptible, e.g. None)."""
    if case not in CASES:
        raise ValueError(f"corruption case must be one of {CASES}, got {case!r}")
    if memory is None:
        return None
    counters = _corrupt_counters([int(v) for v in _counters(memory)], case, rng)
    return _rebuild(memory, case, rng, iter(counters))


def _is_counter(value: Any) -> bool:
    return isinstance(value, int | np.integer) and not isinstance(value, bool | np.bool_)


def _counters(value: Any) -> Iterator[Any]:
    """Every scalar integer in `value`, in a fixed traversal order (the one `_rebuild` uses)."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        for f in dataclasses.fields(value):
            yield from _counters(getattr(value, f.name))
    elif isinstance(value, tuple):
        for x in value:
            yield from _counters(x)
    elif _is_counter(value):
        yield value


def _rebuild(value: Any, case: int, rng: np.random.Generator, counters: Iterator[int]) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        changes = {f.name: _rebuild(getattr(value, f.name), case, rng, counters) for f in dataclasses.fields(value)}
        return dataclasses.replace(value, **changes)
    if isinstance(value, tuple):
        items = [_rebuild(x, case, rng, counters) for x in value]
        if hasattr(value, "_fields"):
            return type(value)(*items)
        return tuple(_corrupt_sequence(items, case, rng))
    if _is_counter(value):
        return next(counters)
    if isinstance(value, np.ndarray) and value.dtype.kind in "fiu" and value.ndim >= 1:
        return _corrupt_array(value, case, rng)
    return value


def _corrupt_counters(values: list[int], case: int, rng: np.random.Generator) -> list[int]:
    if not values:
        return values
    if case == 1:
        return [values[i] for i in rng.permutation(len(values))]
    if case == 2:
        return [int(rng.integers(0, max(2 * abs(v), 4) + 1)) for v in values]
    if case == 3:
        return [0] * len(values)  # made equal, to 0 (as a memory that was never written reads)
    share = rng.random()
    return [0 if rng.random() >= share else v for v in values]


def _corrupt_sequence(items: list[Any], case: int, rng: np.random.Generator) -> list[Any]:
    m = len(items)
    if m == 0 or case == 2:
        return items
    if case == 1:
        return [items[i] for i in rng.permutation(m)]
    if case == 3:
        return [items[int(rng.integers(m))]] * m
    keep = rng.random(m) < rng.random()
    return [x for x, kept in zip(items, keep, strict=True) if kept]


def _corrupt_array(values: np.ndarray, case: int, rng: np.random.Generator) -> np.ndarray:
    m = len(values)
    point = values.ndim == 1 and values.dtype.kind == "f"  # one position: a fixed-size value
    if m == 0:
        return values.copy()
    if case == 1:
        return values[rng.permutation(m)]
    if case == 2:
        if values.dtype.kind == "f":
            centre = values.mean(axis=0) if not point else 0.0
            spread = max(float(np.ptp(values, axis=0).max()) if m > 1 else float(np.abs(values).max()), 1.0)
            return centre + rng.normal(0.0, spread, size=values.shape)
        top = max(2 * int(np.abs(values).max()), 4)
        return rng.integers(0, top + 1, size=values.shape).astype(values.dtype)
    if case == 3:
        return np.repeat(values[int(rng.integers(m))][None, ...], m, axis=0)
    keep = rng.random(m) < rng.random()  # case 4: a random share survives, possibly none
    if point:
        return np.where(keep, values, 0.0)
    return values[keep]
