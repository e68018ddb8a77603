"""F_T's step stays bit-identical: SHA-256 digests of destinations, memories and reports over many
seeded runs (random starts, formed polygons, crashed robots, ties on a grid, n = 3..100, several
parameter sets), stored from the step as it was before the issue-17 speed work."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from flock_mav.algorithms.base import Snapshot
from flock_mav.algorithms.ft import FaultTolerantTranslation, FTMemory, FTParams, zones
from flock_mav.algorithms.ft.failure_detector import StillnessRecord
from flock_mav.algorithms.ft.formation import formation_targets
from flock_mav.geometry import canonical_order

ALG = FaultTolerantTranslation()


def _start(kind: str, n: int, rng: np.random.Generator, params: FTParams) -> np.ndarray:
    """Start positions of one kind: random, formed (noisy polygon), grid (exact ties), column."""
    if kind == "random":
        return rng.uniform(-0.6 * n**0.5, 0.6 * n**0.5, size=(n, 2))
    if kind == "formed":
        pts = formation_targets(np.zeros(2), n, params.d_m)
        return pts + rng.normal(0, params.eps_r_m / 4, size=pts.shape)
    if kind == "grid":
        side = int(np.ceil(n**0.5))
        return np.array([[1.5 * (i % side), -1.5 * (i // side)] for i in range(n)], dtype=np.float64)
    if kind == "column":  # many robots sharing an x: the failure detector's worst case
        return np.array([[float(i % 2), -0.7 * i] for i in range(n)])
    raise ValueError(kind)


def _feed(h: hashlib._Hash, *arrays: object) -> None:
    for a in arrays:
        if a is None:
            h.update(b"None")
        elif isinstance(a, np.ndarray):
            h.update(str((a.dtype.str, a.shape)).encode())
            h.update(np.ascontiguousarray(a).tobytes())
        else:
            h.update(repr(a).encode())


def _feed_result(h: hashlib._Hash, res) -> None:
    mem, rep = res.memory, res.report
    _feed(h, res.destination, mem.activations, mem.stillness.points, mem.stillness.still_looks,
          mem.history, mem.waypoint, mem.idle_phase)
    _feed(h, rep.rank_sequence, rep.leader, rep.suspected, rep.target, sorted(rep.values.items()))


def run_case(kind: str, n: int, seed: int, params: FTParams, ticks: int, *, crashes: int = 0,
             path: bool = False, corrupt: bool = False, nudge: bool = False) -> str:
    """SHA-256 over every step of a seeded asynchronous-looking run (random movers, cut moves,
    per-robot frame offsets); crashed robots stay put from the start or from half-way."""
    rng = np.random.default_rng(seed)
    pos = _start(kind, n, rng, params)
    offsets = rng.uniform(-50, 50, size=(n, 2))
    if nudge:
        offsets[0, 0] = np.nextafter(offsets[0, 0], np.inf)
    dead_now = set(range(crashes // 2))
    dead_later = set(range(crashes // 2, crashes))
    mem = {i: ALG.initial_memory(params) for i in range(n)}
    waypoints = np.array([[3.0, 1.0], [6.0, -2.0], [9.0, 0.0]]) if path else np.zeros((0, 2))
    h = hashlib.sha256()
    for tick in range(ticks):
        if tick == ticks // 2:
            dead_now |= dead_later
        movers = [i for i in range(n) if i not in dead_now and rng.random() < 0.6]
        order = canonical_order(pos)
        results = {}
        for i in movers:
            off = offsets[i]
            m = mem[i]
            if corrupt and (tick + i) % 7 == 3 and len(m.stillness.points) > 1:
                m = FTMemory(m.activations, StillnessRecord(m.stillness.points[::-1], m.stillness.still_looks),
                             np.zeros((2, 3)), m.waypoint, m.idle_phase)
            snap = Snapshot(points=pos[order] + off, own=pos[i] + off, path=waypoints + off)
            res = ALG.step(snap, m, params)
            _feed_result(h, res)
            results[i] = (res.destination - off, res.memory)
        for i, (dest, memory) in results.items():
            frac = 1.0 if rng.random() < 0.7 else rng.uniform(0.2, 1.0)  # moves cut short sometimes
            pos[i] = pos[i] + frac * (dest - pos[i])
            mem[i] = memory
    return h.hexdigest()


P = FTParams()
CASES: dict[str, tuple] = {
    **{f"random-{n}": ("random", n, n, P, 30 if n <= 30 else 12) for n in (3, 4, 5, 8, 13, 20, 30, 50, 100)},
    **{f"formed-{n}": ("formed", n, 100 + n, P, 30 if n <= 30 else 12) for n in (3, 6, 10, 20, 30, 100)},
    **{f"grid-{n}": ("grid", n, 200 + n, P, 30 if n <= 30 else 14) for n in (4, 9, 20, 30, 100)},
    "column-12": ("column", 12, 7, P, 30),
    "formed-30-path": ("formed", 30, 31, P, 30, {"path": True}),
    "formed-20-crashes": ("formed", 20, 21, P, 30, {"crashes": 3}),
    "random-30-crashes": ("random", 30, 32, P, 30, {"crashes": 5}),
    "grid-100-crashes": ("grid", 100, 33, P, 12, {"crashes": 10}),
    "grid-20-k1-fsync": ("grid", 20, 34, FTParams(k=1, model="fsync"), 14, {"crashes": 2}),
    "random-10-k3": ("random", 10, 35, FTParams(k=3), 16, {"crashes": 2}),
    "formed-12-thesis": ("formed", 12, 36, FTParams(zone_rule="thesis", detector="thesis"), 14, {"crashes": 2}),
    "formed-12-lateral": ("formed", 12, 37, FTParams(formed_move="lateral"), 14),
    "random-15-noise": ("random", 15, 38, FTParams(still_m=0.005), 14, {"crashes": 2}),
    "grid-16-heading": ("grid", 16, 39, FTParams(heading_rad=0.3, crash_clearance_m=0.1), 14, {"crashes": 2}),
    "random-12-corrupt": ("random", 12, 40, P, 14, {"crashes": 2, "corrupt": True}),
}

DIGESTS: dict[str, str] = {
    'column-12': '52ac8d783e55ab4c89343c8e98b5e07b583b9b72a887f57070e6035e78513f78',
    'formed-10': '7f815c19d0aca638f126384a30b613a3b62aeeaac0f839226c91166f993ff1bf',
    'formed-100': '44fc1a457d590ce560c4453c51349828433bdf39b60f096e042249f9650eaa78',
    'formed-12-lateral': '3efd7b65ee003870d395d0a030c10c38b579a2983501d6017ad6b701252ae053',
    'formed-12-thesis': 'accf990e5b99475410e1ffb15d367690cd6e1eb34ba28237e0ed3c6e0b9a2c0f',
    'formed-20': 'f932bb216ec0939340312ff8dccaa83af79c75892483ce09b288c60fb3e125ff',
    'formed-20-crashes': '1505e8911f2f86713c3c20edef67c62f8371151d3ee509080e546ddab891fbd7',
    'formed-3': '3145bfb757f37f1df138403e62d0909998bca34273269ed95fe24014498ad0a7',
    'formed-30': '9522331a4489829027c0cbb49ee4b2bb6ff2d1ea5b91d6bf4b0cb761371989d2',
    'formed-30-path': '4aba61d3ad6c9658ffe18e867a081eeeedfac9e0d64a0ca432f98ec3f72d4d6d',
    'formed-6': 'af1c6e7437e1edc91e663ab0774fbd62345f5249ff626d0357b58783610ab5aa',
    'grid-100': '9cf3c0c7767eea4b6c0fed3255ad893826ac117da6f71b03e76fa8b07f30c075',
    'grid-100-crashes': 'ff52faa2b24a33490c8c006abd49af8e5622b169c9f9da670bb26fcc82788382',
    'grid-16-heading': '1e21d44aeff0bd9ddae518c5d73285557190981205026f4a8552cfba046da73e',
    'grid-20': '60ffdfc08ed0342bc59154f1c3362d144c36519366fd8324b01a5d58e8cf9019',
    'grid-20-k1-fsync': 'aa111b1df2052136082342afc7189dd86247ef250da30ebe1b5abe31dd545e65',
    'grid-30': '064786f266228ead4a958a179cbd34be785a142db0de8ec0bb14da7c7ec17633',
    'grid-4': 'bf2868869c26e22799077f9f9bba962860203c0872fa0c84d3f20bbe1ca50a25',
    'grid-9': '2bdaf2baf3cd02f11cae2ffbb5d904c32a2e2c247abd27747ed5918d9992840e',
    'random-10-k3': 'f4f00a4c3d9edc4c58e8efc318ed2c53a59ed5a4a03d4603e88ddcf6792eca18',
    'random-100': '3c9ae3f497a222dafa6606f55bace905a44f8a2ed7e195717de4124e0bb7bb6a',
    'random-12-corrupt': 'e0e87d528dade2308d29a7c0f96953b7f4409a095e1ac11d76b1e9338bbab8c7',
    'random-13': '2aba8ecc472f21b55c0c8ffb50909df18806c4a621b824fe6670e9f322f9063d',
    'random-15-noise': 'af6df4347386a3e3252f76a0440d123ec4f4884a3bf86b05a3a1078d08ed4f3f',
    'random-20': '96eeaa63a30cdb7898552c4d7bb765d7386a93420601d1c472981f0e98d0e436',
    'random-3': '7dc0c74bf1f2b998227c90ed3c3fe84336f594c42e5457f59d526380e031ebdd',
    'random-30': '7a86ac252c9be4403a0695a5003d536333fc74cb163bce87377c736c4c836ca6',
    'random-30-crashes': 'db9243e80ec7b7cfcd5318ce45e51f0a733cbf50635eec1efd6ad5d633c7059b',
    'random-4': '2f6e82816148ff14276e1ad795f2c01c90650932a1071f12c5e7d8aab58c705f',
    'random-5': 'fea92a470574ba16f65fd95bbd03065ae64c9f47b1a3d6563ee5eb8154183a75',
    'random-50': '27d2591bfd9a761290204f30fbd87a9a6bef0b3a1d2888b3f0b3d4c7878513ef',
    'random-8': '4b8fae9d20c30a829e286855102c356c27c85472394ca4f68a5b3fb7929f2494',
}
CHOOSE_DIGEST: str = '664fb0a068c0fdec52869934fda80845bfb1f7b72d57f80a356b632b0f1a0fd0'


def digest(name: str) -> str:
    """The digest of one case."""
    kind, n, seed, params, ticks, *extra = CASES[name]
    return run_case(kind, n, seed, params, ticks, **(extra[0] if extra else {}))


@pytest.mark.parametrize("name", sorted(CASES))
def test_ft_step_digest_unchanged(name: str) -> None:
    assert digest(name) == DIGESTS[name]


def choose_digest(seed: int, count: int) -> tuple[str, dict[int, int]]:
    """SHA-256 over `count` random destination searches (zones, goals, crashed robots close by,
    zig-zag histories ending at the robot), and how many ended in each fallback."""
    rng = np.random.default_rng(seed)
    h = hashlib.sha256()
    fallbacks: dict[int, int] = {}
    for j in range(count):
        k = int(rng.integers(1, 4))
        own = rng.uniform(-5, 5, size=2)
        prev = None if j % 5 == 0 else own + rng.normal(0, 0.3, size=2) * [1, 0.01 if j % 3 == 0 else 1]
        nxt = None if j % 7 == 0 else own + rng.normal(0, 0.3, size=2) * [1, 0.01 if j % 4 == 0 else 1]
        zone = zones.movement_zone(own, prev, nxt, 0.2, k, rule="thesis" if j % 6 == 0 else "directional")
        step = zone.reach_m * rng.uniform(0.2, 1.5)
        walk = own - np.cumsum(rng.normal(0, step, size=(int(rng.integers(0, k + 2)), 2)), axis=0)[::-1]
        corners = np.concatenate([walk, own[None]]) if len(walk) else own[None]
        history = np.stack([corners[:-1], corners[1:]], axis=1) if len(corners) > 1 else zones.EMPTY_HISTORY
        crashed = own + rng.normal(0, 0.03, size=(int(rng.integers(0, 7)), 2))
        goal = own + rng.normal(0, 0.3, size=2) if j % 9 else own.copy()
        choice = zones.choose_destination(
            own, zone, goal, max_len=float(rng.uniform(0, 0.1)), floor=float(rng.uniform(0, 0.01)),
            crashed=crashed, clearance=float(rng.uniform(0.001, 0.1)), history=history,
            rest_direction=float(rng.uniform(-3, 3)) if j % 2 else 0.0, fast=j % 10 != 0)
        _feed(h, choice.destination, choice.fallback)
        fallbacks[choice.fallback] = fallbacks.get(choice.fallback, 0) + 1
    return h.hexdigest(), fallbacks


def test_destination_search_digest_unchanged() -> None:
    """choose_destination alone, over searches that reach the fallbacks (shorter moves, clearance waived)."""
    got, fallbacks = choose_digest(1, 3000)
    assert fallbacks.get(1, 0) > 0 and fallbacks.get(2, 0) > 0
    assert got == CHOOSE_DIGEST


def test_digest_sees_a_one_ulp_change() -> None:
    """The check itself: moving one robot's frame by one ulp changes the digest."""
    assert run_case("random", 8, 1, P, 4) != run_case("random", 8, 1, P, 4, nudge=True)


if __name__ == "__main__":  # print the digests to store (run on the reference code only)
    for key in sorted(CASES):
        print(f"    {key!r}: {digest(key)!r},")
    print("CHOOSE_DIGEST =", repr(choose_digest(1, 3000)[0]))
