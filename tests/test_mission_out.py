"""The run folder of `flock-mav run --out DIR`: a used one is refused before anything starts, or its run
replaced on `--overwrite` (the run's own files only: never anything else in the folder); no file of an old
run can pass for the new one."""

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest
from mission_proc import write_mission

from flock_mav.mission.runner import RUN_MARKER, RunFolderError, claim_run_folder


def _run(*args: str, timeout: float = 240) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "flock_mav", "run", *args], capture_output=True, text=True,
                          timeout=timeout, check=False)


def _old_run(out: Path, marked: bool = True) -> None:
    """A previous run's folder: its ready.json names ports and a simulator that are long gone (`marked`:
    claimed by this version, which marks its folders; earlier ones did not)."""
    (out / "agents").mkdir(parents=True)
    (out / "links").mkdir()
    if marked:
        (out / RUN_MARKER).write_text(json.dumps({"pid": 1, "host": "elsewhere", "proc_start": 1}))
    (out / "mission.toml").write_text('name = "old"\n')
    (out / "world.toml").write_text("# old\n")
    (out / "ready.json").write_text(json.dumps({"pid": 1, "control_port": 1, "vehicles": [
        {"index": 0, "sysid": 1, "ground_port": 1, "companion_port": 2}]}))
    (out / "summary.json").write_text(json.dumps({"mission": "old", "ok": True}))
    (out / "metrics.json").write_text("{}")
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


def _tree(folder: Path) -> dict[str, bytes | None]:
    return {str(p.relative_to(folder)): (None if p.is_dir() else p.read_bytes()) for p in folder.rglob("*")}


def test_overwrite_never_removes_what_is_not_a_run_of_a_folder_that_holds_run_files(tmp_path):
    """A project folder that happens to hold a world.toml (the review's find: src/ and notes.txt went)."""
    proj = tmp_path / "proj"
    (proj / "src").mkdir(parents=True)
    (proj / "src" / "important.py").write_text("print('mine')\n")
    (proj / "notes.txt").write_text("mine")
    (proj / "world.toml").write_text("# my own world\n")
    before = _tree(proj)
    with pytest.raises(RunFolderError, match="not a run folder") as err:
        claim_run_folder(proj, overwrite=True)
    assert "notes.txt" in str(err.value) and "src" in str(err.value)
    assert _tree(proj) == before


def test_overwrite_of_a_run_folder_with_other_entries_is_refused_naming_them(tmp_path):
    out = tmp_path / "run"
    _old_run(out)
    (out / "report.html").write_text("<html>the old run's report</html>")
    (out / "plots").mkdir()
    before = _tree(out)
    for overwrite in (False, True):
        with pytest.raises(RunFolderError, match="not the run's own: plots, report.html"):
            claim_run_folder(out, overwrite=overwrite)
        assert _tree(out) == before


def test_a_run_folder_of_a_version_without_the_marker_is_replaced_when_it_holds_only_run_files(tmp_path):
    out = tmp_path / "demo"  # a runs/demo left by an earlier `make demo`
    _old_run(out, marked=False)
    (out / "sim.log").write_text("old\n")
    with pytest.raises(RunFolderError, match="--overwrite"):
        claim_run_folder(out, overwrite=False)
    claim_run_folder(out, overwrite=True)
    assert [p.name for p in out.iterdir()] == [RUN_MARKER]
    partial = tmp_path / "partial"  # run files, but not what every run writes first: no run made this
    partial.mkdir()
    (partial / "summary.json").write_text("{}")
    with pytest.raises(RunFolderError, match="not a run folder"):
        claim_run_folder(partial, overwrite=True)
    assert (partial / "summary.json").exists()


def test_a_folder_a_run_is_still_flying_into_is_not_replaced(tmp_path):
    out = tmp_path / "run"
    claim_run_folder(out)  # claimed by this (live) process ...
    marker = json.loads((out / RUN_MARKER).read_text())
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:  # ... and now as if by another live one
        proc_start = int(Path(f"/proc/{child.pid}/stat").read_text().rsplit(")", 1)[1].split()[19])
        (out / RUN_MARKER).write_text(json.dumps({**marker, "pid": child.pid, "proc_start": proc_start}))
        with pytest.raises(RunFolderError, match=f"still flying into it \\(pid {child.pid}\\)"):
            claim_run_folder(out, overwrite=True)
        assert (out / RUN_MARKER).exists()
    finally:
        child.kill()
        child.wait()
    claim_run_folder(out, overwrite=True)  # that run is over: its folder may be replaced


def test_an_empty_or_new_folder_is_taken_and_a_used_one_replaced_on_overwrite(tmp_path):
    claim_run_folder(tmp_path / "new", overwrite=False)
    assert (tmp_path / "new").is_dir()
    claim_run_folder(tmp_path / "new", overwrite=False)  # still empty: nothing to lose
    _old_run(tmp_path / "used")
    with pytest.raises(RunFolderError, match="--overwrite"):
        claim_run_folder(tmp_path / "used", overwrite=False)
    claim_run_folder(tmp_path / "used", overwrite=True)
    assert [p.name for p in (tmp_path / "used").iterdir()] == [RUN_MARKER]  # claimed for the new run
    marker = json.loads((tmp_path / "used" / RUN_MARKER).read_text())
    assert marker["pid"] == os.getpid() and marker["started"]


@pytest.mark.slow
def test_overwrite_replaces_a_used_folder_and_no_stale_file_is_left(tmp_path):
    out = tmp_path / "run"
    _old_run(out)
    p = _run(str(write_mission(tmp_path, 4)), "--out", str(out), "--overwrite")
    assert p.returncode == 0, p.stdout + p.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["mission"] == "slice" and summary["ok"]
    for stale in ("agents/agent009.log", "links/vehicle009-ground.tlog"):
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
