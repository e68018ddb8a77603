"""The handover waits for every agent to say ACTIVE (the runner's `_agents_active`, one layer, its
status requests answered by a stand-in for the simulator's control interface)."""

import asyncio
from pathlib import Path
from types import SimpleNamespace

import pytest

from flock_mav.mission import runner as runner_mod
from flock_mav.mission.runner import MissionAbort, MissionRunner
from flock_mav.mission.spec import load_mission

MISSIONS = Path(__file__).resolve().parent.parent / "missions"


def _runner(tmp_path, statuses, agents_exited=()):
    r = MissionRunner(load_mission(MISSIONS / "ft-async-crash.toml"), tmp_path)
    answers = iter(statuses)
    last = {}

    async def ask(op, **fields):
        assert op == "status"
        last["s"] = next(answers, last.get("s"))
        return last["s"]

    r._ask = ask
    r.agents = [SimpleNamespace(returncode=1 if i in agents_exited else None) for i in range(3)]
    r.sup = SimpleNamespace(poll=list)
    r.progress = lambda line: None
    return r


def _status(active, crashed=()):
    return {"vehicles": [{"index": i, "sysid": i + 1, "agent_active": a, "crashed": i in crashed}
                         for i, a in enumerate(active)]}


def test_the_handover_waits_until_every_agent_says_active(tmp_path):
    statuses = [_status([True, False, True])] * 3 + [_status([True, True, True])]
    asked = []
    r = _runner(tmp_path, statuses)
    inner = r._ask

    async def counting(op, **fields):
        asked.append(op)
        return await inner(op, **fields)

    r._ask = counting
    asyncio.run(r._agents_active())
    assert len(asked) == 4  # returned at the first status with all three ACTIVE


def test_an_agent_that_never_says_active_aborts_the_run_naming_its_sysid(tmp_path, monkeypatch):
    monkeypatch.setattr(runner_mod, "AGENTS_ACTIVE_TIMEOUT_S", 0.2)
    r = _runner(tmp_path, [_status([True, False, True])])
    with pytest.raises(MissionAbort, match=r"sysids \[2\] did not say ACTIVE"):
        asyncio.run(r._agents_active())


def test_crashed_vehicles_and_exited_agents_are_not_waited_for(tmp_path, monkeypatch):
    monkeypatch.setattr(runner_mod, "AGENTS_ACTIVE_TIMEOUT_S", 0.2)
    asyncio.run(_runner(tmp_path, [_status([False, True, False], crashed=(0,))], agents_exited=(2,))._agents_active())
