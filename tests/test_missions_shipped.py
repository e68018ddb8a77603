"""Every shipped mission flies in SITL and its own success criteria hold (real processes, MAVSDK); the
demo mission also holds over lossy links."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

MISSIONS = sorted((Path(__file__).resolve().parent.parent / "missions").glob("*.toml"))


def test_every_shipped_mission_is_valid():
    assert len(MISSIONS) >= 4
    p = subprocess.run([sys.executable, "-m", "flock_mav", "check", *map(str, MISSIONS)], capture_output=True,
                       text=True, check=False, timeout=60)
    assert p.returncode == 0, p.stderr
    assert p.stdout.count(": ok: ") == len(MISSIONS)


@pytest.mark.slow
@pytest.mark.parametrize("mission", MISSIONS, ids=lambda p: p.stem)
def test_shipped_mission_meets_its_criteria(mission, tmp_path):
    out = tmp_path / "run"
    p = subprocess.run([sys.executable, "-m", "flock_mav", "run", str(mission), "--out", str(out)],
                       capture_output=True, text=True, timeout=400, check=False)
    summary = json.loads((out / "summary.json").read_text())
    failed = {k: v for k, v in summary["criteria"].items() if not v["ok"]}
    assert p.returncode == 0 and summary["ok"], f"{failed}\n{p.stdout[-3000:]}\n{p.stderr[-2000:]}\n{diagnosis(out)}"
    assert (out / "metrics.json").exists() and (out / "world.tlog").stat().st_size > 0
    if mission.stem == "free-running":
        # k derived from the rates (docs/thesis-notes.md): the realized k stays within it, no false suspicion
        assert summary["figures"]["realized_k_simulator"] <= summary["figures"]["assumed_k"]
        assert summary["figures"]["false_suspicions"] == 0
    if mission.stem == "ft-telemetry":
        # own-clock Looks: k from the Look intervals with their stated waits; the agents count the
        # intervals outside them (Looks waiting for a crashed vehicle to fall silent, a rare lossy run):
        # measured 0.5-0.8 % of the Looks (docs/thesis-notes.md, own-clock Looks)
        fig = summary["figures"]
        assert fig["activations"] > 1000 and fig["realized_k_simulator"] is None
        assert fig["realized_k_review"] <= fig["assumed_k"] == 2 and fig["false_suspicions"] == 0
        assert isinstance(fig["look_rate_violations"], int) and fig["look_rate_violations"] < 0.02 * fig["activations"]


def diagnosis(out: Path) -> str:
    """The simulator's last line and each agent's final counters, for a failing run's message."""
    lines = []
    sim_log = out / "sim.log"
    if sim_log.exists():
        lines.extend(sim_log.read_text().splitlines()[-1:])
    for f in sorted((out / "agents").glob("*.jsonl")):
        last = json.loads(f.read_text().splitlines()[-1])
        lines.append(f"{f.stem}: " + ", ".join(f"{k} {last.get(k)}" for k in (
            "activations", "snapshots_ignored", "snapshots_dropped", "answers_repeated", "link_losses", "step_errors")))
    return "\n".join(lines)


LOSS = """
[[faults]]
kind = "link_loss"
vehicle = {vehicle}
link = "companion"
drop = 0.05
at_s = 0
end_s = {end}
"""


@pytest.mark.slow
def test_the_demo_mission_over_lossy_companion_links_keeps_every_activation(tmp_path):
    """5 % of the datagrams on two followers' companion links are lost, both ways. Resent snapshots
    and repeated answers keep every activation whole: no stragglers, no false suspicion."""
    text = (MISSIONS[0].parent / "ft-async-crash.toml").read_text()
    leader_crash = '[[faults]]\nkind = "crash"\nvehicle = "leader"\nat_s = 90\n'
    assert "duration_s = 210\n" in text and leader_crash in text and "[criteria]" in text
    text = text.replace("duration_s = 210\n", "duration_s = 100\n").replace(leader_crash, "")
    text = text[: text.index("[criteria]")] + "".join(LOSS.format(vehicle=v, end=100) for v in (2, 5)) + (
        "\n[criteria]\nno_collisions = true\ndetection_within_bound = true\nno_false_suspicions = true\n")
    mission = tmp_path / "lossy.toml"
    mission.write_text(text)
    out = tmp_path / "run"
    p = subprocess.run([sys.executable, "-m", "flock_mav", "run", str(mission), "--out", str(out)],
                       capture_output=True, text=True, timeout=300, check=False)
    summary = json.loads((out / "summary.json").read_text())
    why = f"{p.stdout[-3000:]}\n{p.stderr[-2000:]}\n{diagnosis(out)}"
    assert p.returncode == 0 and summary["ok"], why
    fig = summary["figures"]
    assert fig["snapshots_resent"] > 0, why  # the links really lost snapshots or answers
    assert fig["stragglers"] == 0 and fig["false_suspicions"] == 0, why
    assert fig["realized_k_review"] == fig["assumed_k"], why
    repeated = [json.loads(f.read_text().splitlines()[-1])["answers_repeated"]
                for f in sorted((out / "agents").glob("*.jsonl"))]
    assert repeated[2] > 0 and repeated[5] > 0, why
