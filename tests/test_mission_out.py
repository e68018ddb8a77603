"""The run folder of `flock-mav run --out DIR`: a used one is refused before anything starts, or replaced
whole on `--overwrite`; no file of an old run can pass for the new one."""

import argparse
import json
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest
from mission_proc import write_mission

from flock_mav.mission.runner import RunFolderError, claim_run_folder


def _run(*args: str, timeout: float = 240) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "flock_mav", "run", *args], capture_output=True, text=True,
                          timeout=timeout, check=False)


def _old_run(out: Path) -> None:
    """A previous run's folder: its ready.json names ports and a simulator that are long gone."""
    (out / "agents").mkdir(parents=True)
    (out / "links").mkdir()
    (out / "ready.json").write_text(json.dumps({"pid": 1, "control_port": 1, "vehicles": [
        {"index": 0, "sysid": 1, "ground_port": 1, "companion_port": 2}]}))
    (out / "summary.json").write_text(json.dumps({"mission": "old", "ok": True}))
    (out / "metrics.json").write_text("{}")
    (out / "report.html").write_text("<html>old</html>")
    (out / "agents" / "agent009.log").write_text("old agent\n")
    (out / "links" / "vehicle009-ground.tlog").write_bytes(b"old")


def test_a_used_out_folder_is_refused_before_anything_starts(tmp_path):
    out = tmp_path / "run"
    _old_run(out)
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    p = _run(str(write_mission(tmp_path)), "--out", str(out), timeout=60)
    assert p.returncode == 2, p.stdout + p.stderr
    assert str(out) in p.stderr and "--overwrite" in p.stderr and "Traceback" not in p.stderr
    assert "connecting" not in p.stdout
    assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file()} == before  # nothing touched


def test_overwrite_never_empties_a_folder_that_is_not_a_run_folder(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(RunFolderError, match="not a run folder"):
        claim_run_folder(tmp_path, overwrite=True)
    assert (tmp_path / "notes.txt").read_text() == "mine"
    (tmp_path / "file").write_text("x")
    with pytest.raises(RunFolderError, match="not a folder"):
        claim_run_folder(tmp_path / "file", overwrite=True)


def test_an_empty_or_new_folder_is_taken_and_a_used_one_replaced_on_overwrite(tmp_path):
    claim_run_folder(tmp_path / "new", overwrite=False)
    assert (tmp_path / "new").is_dir()
    claim_run_folder(tmp_path / "new", overwrite=False)  # still empty: nothing to lose
    _old_run(tmp_path / "used")
    with pytest.raises(RunFolderError, match="--overwrite"):
        claim_run_folder(tmp_path / "used", overwrite=False)
    claim_run_folder(tmp_path / "used", overwrite=True)
    assert list((tmp_path / "used").iterdir()) == []


@pytest.mark.slow
def test_overwrite_replaces_a_used_folder_and_no_stale_file_is_left(tmp_path):
    out = tmp_path / "run"
    _old_run(out)
    p = _run(str(write_mission(tmp_path, 4)), "--out", str(out), "--overwrite")
    assert p.returncode == 0, p.stdout + p.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["mission"] == "slice" and summary["ok"]
    for stale in ("report.html", "agents/agent009.log", "links/vehicle009-ground.tlog"):
        assert not (out / stale).exists(), stale
    assert json.loads((out / "ready.json").read_text())["pid"] != 1
    assert json.loads((out / "metrics.json").read_text())["runs"]


def test_the_demo_replaces_its_own_folder_on_every_run(tmp_path, monkeypatch):
    from flock_mav import demo

    asked = {}

    def fake_fly(path, out_dir, progress=print, speedup=None, overwrite=False):
        asked.update(out=out_dir, overwrite=overwrite)
        return {"ok": True}, SimpleNamespace(out_dir=out_dir)

    monkeypatch.setattr(demo, "fly_and_finish", fake_fly)
    monkeypatch.setattr(demo, "print_summary", lambda doc: None)
    parser = argparse.ArgumentParser()
    demo.add_arguments(parser)
    assert demo.run(parser.parse_args([])) == 0
    assert asked == {"out": "runs/demo", "overwrite": True}
