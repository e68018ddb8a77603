"""The engine's traces stay bit-identical for the same seed: SHA-256 digests of canonical traces,
stored here from the engine as it was before the issue-17 speed work, for every model, with the
real algorithms, faults, every event kept and the continuous-time separation check on."""

import hashlib
import json

import pytest

from flock_mav.lcm import CorruptionFault, CrashFault, EngineConfig, run
from flock_mav.lcm.trace import _plain
from flock_mav.obstacles import Disc

VOLATILE = ("wall_s", "us_per_activation")
"""Summary keys measured on the wall clock, left out of the digest."""

CASES: dict[str, dict] = {
    "move-right-fsync": {"algorithm": "move-right", "model": "fsync", "n": 12, "activations": 600},
    "move-right-ssync": {"algorithm": "move-right", "model": "ssync", "n": 12, "activations": 600},
    "move-right-async": {"algorithm": "move-right", "model": "async", "n": 12, "activations": 600},
    "move-right-async-faults": {"algorithm": "move-right", "model": "async", "n": 10, "activations": 500,
                                "crashes": (CrashFault(2, at_time=3.0), CrashFault(4, at_activation=90),
                                            CrashFault(7, initial=True)),
                                "adversary": "pair:0,1", "sensing_range_m": 6.0},
    "move-right-async-60": {"algorithm": "move-right", "model": "async", "n": 60, "activations": 900,
                            "obstacles": (Disc((5.0, 2.0), 1.0),), "path": ((0.0, 0.0), (30.0, 0.0))},
    "move-right-line-collisions": {"algorithm": "move-right", "model": "async", "n": 10, "activations": 400,
                                   "layout": "line"},
    "ft-fsync": {"algorithm": "ft", "model": "fsync", "n": 8, "activations": 320},
    "ft-ssync": {"algorithm": "ft", "model": "ssync", "n": 8, "activations": 320},
    "ft-async": {"algorithm": "ft", "model": "async", "n": 8, "activations": 400},
    "ft-async-crashes": {"algorithm": "ft", "model": "async", "n": 9, "activations": 400, "adversary": "burst",
                         "crashes": (CrashFault(1, at_activation=50), CrashFault(5, at_time=4.0))},
    "ft-async-slow": {"algorithm": "ft", "model": "async", "n": 7, "activations": 300, "adversary": "slow:3"},
    "fr-async": {"algorithm": "fr", "model": "async", "n": 8, "activations": 300},
    "fr-ssync": {"algorithm": "fr", "model": "ssync", "n": 8, "activations": 300},
    "ft-async-corrupt": {"algorithm": "ft", "model": "async", "n": 8, "activations": 400,
                         "corruptions": (CorruptionFault(1, 2.0, 6.0), CorruptionFault(3, 5.0, 9.0, (0, 2)))},
    "adaptive-async": {"algorithm": "adaptive", "model": "async", "n": 8, "activations": 300},
    "adaptive-ssync": {"algorithm": "adaptive", "model": "ssync", "n": 8, "activations": 300},
}

DIGESTS = {
    'adaptive-async': '1c9e6d1bb68dcc246e5a170410b58cd64895580be702fd52d9562a8d6466e40d',
    'adaptive-ssync': '01ae9e0cd2014d736a7ed84c9370cdf180e74f8580dc8d826beec02d2eb8faf2',
    'fr-async': '905e4bf5eacbe6513073d74bab62326304ea110a15f0677c85d09f56896f4f1d',
    'fr-ssync': '6fc613bd6eb4121b4be9bb813cb7bd8f5a0b86f9ae86faaf6c4e0d7b2f5c062b',
    'ft-async': '05d2280105860d06b6c285ab4b39df2c0aad3e3bc1f8d89e56dcc8a1b0d905c1',
    'ft-async-corrupt': '90407a813e5d00fde34142ba36e2e83fdd9dc3c077007a8034e4ea1a0ace7196',
    'ft-async-crashes': '676d08a52adeb40a284cb2ebb25f781a92466cd5f0f2b9b5142ab5c6104690af',
    'ft-async-slow': 'b6a03b3e7d4d7283fcc64c6f0ce7b1cba0588b8f1d56fa95a358981d0f623d36',
    'ft-fsync': 'bb7fda271c4c713defd4aa68e3446214f5a82e08fed67f77fa022ee29316cf5c',
    'ft-ssync': 'a4bab549100ed577acc13bbb5bfddf69b9293dc53ad6a82ddceef877a80ca414',
    'move-right-async': '6db217784af90c54838f92042aa23d5751cb77d9e1832e9d93f15268dadfe57a',
    'move-right-async-60': '1e9dee4195dc485e3d8d7112b8f2fcf045eecf3bd6be2ca4ebaa4e1d4fdc1126',
    'move-right-async-faults': '9e0ad60630352f911f956ff127f84f2fbb41815b660f6d08cbaacfa6d23b1e4a',
    'move-right-fsync': '5567afb7b5f47a5739026be76230507ddd96cd8c5a6d34522a4e3b1278cf395f',
    'move-right-line-collisions': '8ef874ece05e04a76a1f0be469d177a8921a1354369e6ddc74d02a93a5f20b89',
    'move-right-ssync': '16d40a47bbaa88319df65df5a11a3d17fe045a541c64e5f51f73b10d617c175a',
}


def trace_digest(events: list[dict]) -> str:
    """SHA-256 of the events as canonical JSON lines (sorted keys, exact floats), clock figures left out."""
    h = hashlib.sha256()
    for e in events:
        if e.get("event") == "summary":
            e = {k: v for k, v in e.items() if k not in VOLATILE}
        h.update(json.dumps(e, default=_plain, sort_keys=True, separators=(",", ":")).encode())
        h.update(b"\n")
    return h.hexdigest()


def _run(name: str):
    kw = {"k": 2, "seed": 17, "keep_events": True, "separation": True, **CASES[name]}
    return run(EngineConfig(**kw))


@pytest.mark.parametrize("name", sorted(CASES))
def test_trace_digest_is_unchanged(name):
    res = _run(name)
    assert res.summary["activations"] > 0
    assert trace_digest(res.events) == DIGESTS[name]


@pytest.mark.parametrize("name", ["ft-async-crashes", "move-right-async-60", "move-right-line-collisions"])
def test_runs_without_events_end_the_same(name):
    kept = _run(name).summary
    plain = run(EngineConfig(**{"k": 2, "seed": 17, **CASES[name], "keep_events": False})).summary
    assert {k: v for k, v in plain.items() if k not in VOLATILE} == {k: v for k, v in kept.items() if k not in VOLATILE}


if __name__ == "__main__":  # prints the table of digests (to store them after a deliberate change)
    for case in sorted(CASES):
        print(f"    {case!r}: {trace_digest(_run(case).events)!r},")
