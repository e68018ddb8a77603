"""Thesis 6.2's corruption reaches every field of every algorithm's memory, in each of its four
cases, and every algorithm accepts whatever it produces (a finite destination, never a crash)."""

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from flock_mav import algorithms
from flock_mav.algorithms.base import Snapshot
from flock_mav.memory_corruption import CASES, corrupt_memory

WITH_MEMORY = ("ft", "fr", "fr-mc", "reynolds", "olfati-saber")


def _hexagon() -> np.ndarray:
    a = np.arange(6) * np.pi / 3
    return np.c_[np.cos(a), np.sin(a)] * 1.0


def _memory_after_steps(name: str, steps: int = 4):
    """A real memory: `steps` activations of robot 0 while the others drift (so history differs)."""
    alg = algorithms.get(name)
    params = alg.Params(k=2) if "k" in alg.Params.__dataclass_fields__ else alg.Params()
    mem = alg.initial_memory(params)
    pts = _hexagon()
    for i in range(steps):
        pts = pts.copy()
        pts[1:] += 0.01 * (i + 1)
        out = alg.step(Snapshot(pts, pts[0]), mem, params)
        pts[0] = out.destination
        mem = out.memory
    return alg, params, mem


def _leaves(value, path=()):
    """(path, value) of every field, nested dataclasses expanded (written apart from the module)."""
    if dataclasses.is_dataclass(value):
        for f in dataclasses.fields(value):
            yield from _leaves(getattr(value, f.name), (*path, f.name))
    else:
        yield path, value


def _distinct(mem):
    """The same memory with every int field distinct and every counter array not constant, so a
    corruption that reaches a field shows as a change."""
    def fix(value, seen=[10]):  # noqa: B006 - a running counter across the walk
        if dataclasses.is_dataclass(value):
            fields = dataclasses.fields(value)
            return dataclasses.replace(value, **{f.name: fix(getattr(value, f.name)) for f in fields})
        if isinstance(value, int) and not isinstance(value, bool):
            seen[0] += 3
            return seen[0]
        if isinstance(value, np.ndarray) and value.dtype.kind in "iu":
            return np.arange(1, len(value) + 1, dtype=value.dtype)
        return value
    return fix(mem)


def _same(a, b) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return isinstance(a, np.ndarray) and isinstance(b, np.ndarray) and a.shape == b.shape and np.array_equal(a, b)
    if isinstance(a, tuple):
        return isinstance(b, tuple) and len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    return a == b


@pytest.mark.parametrize("name", WITH_MEMORY)
@pytest.mark.parametrize("case", CASES)
def test_every_field_of_every_memory_is_reached_in_every_case(name, case):
    _alg, _params, mem = _memory_after_steps(name)
    mem = _distinct(mem)
    leaves = dict(_leaves(mem))
    assert leaves, name
    for path, value in leaves.items():
        if isinstance(value, np.ndarray | tuple):
            assert len(value) >= 2, (name, path, "the test needs at least two values to exchange")
    reached = set()
    for seed in range(40):
        bad = dict(_leaves(corrupt_memory(mem, case, np.random.default_rng(seed))))
        reached |= {p for p, v in leaves.items() if not _same(v, bad[p])}
    assert reached == set(leaves), (name, case, sorted(set(leaves) - reached))


def test_the_fields_the_issue_named_are_among_them():
    """Algorithm 1's integer counters and F_T's HistoryMove were passed through before (issue 18)."""
    _a, _p, ft = _memory_after_steps("ft")
    paths = dict(_leaves(ft))
    assert ("stillness", "still_looks") in paths and paths["stillness", "still_looks"].dtype.kind == "i"
    assert ("history",) in paths and paths["history",].ndim == 3
    _a, _p, fr = _memory_after_steps("fr")
    assert isinstance(dict(_leaves(fr))["history",], tuple)


def test_bad_case_is_refused():
    with pytest.raises(ValueError, match="case"):
        corrupt_memory(None, 5, np.random.default_rng(0))


@settings(max_examples=30, deadline=None)
@given(name=st.sampled_from(WITH_MEMORY), case=st.sampled_from(CASES), seed=st.integers(0, 10_000),
       steps=st.integers(1, 5))
def test_any_corrupted_memory_gives_a_finite_destination(name, case, seed, steps):
    alg, params, mem = _memory_after_steps(name, steps)
    mem = corrupt_memory(mem, case, np.random.default_rng(seed))
    pts = _hexagon()
    for i in range(6):
        out = alg.step(Snapshot(pts, pts[i]), mem, params)
        assert out.destination.shape == (2,) and np.isfinite(out.destination).all()
