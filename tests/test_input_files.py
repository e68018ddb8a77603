"""Unreadable input files: `flock-mav check|run` and the sweep reader say which file and why, never a
traceback; `check a b ...` reports every file."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from flock_mav.config_file import read_toml
from flock_mav.errors import ParameterError
from flock_mav.mission import MissionError, load_mission
from flock_mav.sweep.spec import SweepError, load_sweep
from sim_vehicle.config import load_world

GOOD = Path(__file__).resolve().parent.parent / "missions" / "ft-async-crash.toml"


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "flock_mav", *args], capture_output=True, text=True, timeout=60,
                          check=False)


def _bad_files(tmp: Path) -> dict[str, tuple[Path, str]]:
    """name -> (path, words the error must give)."""
    latin1 = tmp / "latin1.toml"
    latin1.write_bytes('name = "café"\n'.encode("latin-1"))
    binary = tmp / "binary.toml"
    binary.write_bytes(bytes(range(256)))
    noise = tmp / "noise.toml"
    noise.write_bytes(b"\xf4\x90\x80\x80" * 64)
    folder = tmp / "folder.toml"
    folder.mkdir()
    fifo = tmp / "fifo.toml"
    os.mkfifo(fifo)
    return {
        "non-UTF-8": (latin1, "is not UTF-8 text (byte 0xe9 at offset 11, line 1)"),
        "binary": (binary, "is a binary file"),
        "random bytes": (noise, "is not UTF-8 text"),
        "directory": (folder, "is a folder"),
        "inside a file": (latin1 / "x.toml", "cannot be read: Not a directory"),
        "device": (Path("/dev/zero"), "larger than 16 MiB"),
        "fifo": (fifo, "is a pipe (FIFO), not a file"),
    }


@pytest.mark.parametrize("kind", ["non-UTF-8", "binary", "random bytes", "directory", "inside a file", "device",
                                  "fifo"])
def test_each_unreadable_input_is_a_mission_error_with_path_and_reason(tmp_path, kind):
    path, words = _bad_files(tmp_path)[kind]
    with pytest.raises(MissionError) as err:
        load_mission(path)
    assert err.value.file == str(path) and err.value.field == "(file)" and words in err.value.rule


@pytest.mark.skipif(not Path("/proc/self/mem").exists(), reason="needs Linux /proc")
def test_a_file_that_fails_to_read_is_a_mission_error():
    # /proc/self/mem at offset 0 fails with EIO whoever reads it, root included
    with pytest.raises(MissionError) as err:
        load_mission("/proc/self/mem")
    assert err.value.rule == "cannot be read: Input/output error"


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads a chmod 000 file; /proc/self/mem covers a failing read")
def test_a_file_without_read_permission_is_a_mission_error(tmp_path):
    path = tmp_path / "secret.toml"
    path.write_text(GOOD.read_text())
    path.chmod(0)
    with pytest.raises(MissionError) as err:
        load_mission(path)
    assert err.value.rule == "cannot be read: Permission denied (check its permissions)"


def test_check_reports_every_file_and_fails_if_any_is_bad(tmp_path):
    bad = _bad_files(tmp_path)
    args = [str(GOOD)] + [str(p) for p, _ in bad.values()] + [str(tmp_path / "missing.toml"), str(GOOD)]
    p = _cli("check", *args)
    assert p.returncode == 2
    assert "Traceback" not in p.stderr, p.stderr
    assert p.stdout.count(f"{GOOD}: ok: ft-async-crash") == 2
    errors = p.stderr.splitlines()
    for (path, words), line in zip(bad.values(), errors, strict=False):
        assert line.startswith(f"flock-mav check: error: {path}: (file): ") and words in line, line
    assert f"{tmp_path / 'missing.toml'}: (file): does not exist" in errors[len(bad)]
    assert errors[-1] == f"flock-mav check: {len(bad) + 1} of {len(args)} files invalid"
    ok = _cli("check", str(GOOD), str(GOOD))
    assert ok.returncode == 0 and ok.stderr == ""


def test_run_on_an_unreadable_file_starts_nothing(tmp_path):
    path, words = _bad_files(tmp_path)["non-UTF-8"]
    p = _cli("run", str(path), "--out", str(tmp_path / "run"))
    assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr
    assert f"{path}: (file): {words}" in p.stderr
    assert not (tmp_path / "run").exists()


def test_the_sweep_reader_shares_the_rules(tmp_path):
    path, words = _bad_files(tmp_path)["non-UTF-8"]
    with pytest.raises(SweepError) as err:
        load_sweep(path)
    assert err.value.field == "(file)" and words in err.value.rule
    sweep = tmp_path / "s.toml"
    sweep.write_text(f'name = "s"\nkind = "mission"\n[base]\nmission = "{path}"\n', encoding="utf-8")
    with pytest.raises(SweepError) as err:
        load_sweep(sweep)
    assert err.value.field == "base.mission" and str(path) in err.value.rule and words in err.value.rule


def test_valid_toml_still_reads(tmp_path):
    path = tmp_path / "ok.toml"
    path.write_text('name = "é"\n[a]\nb = 1\n', encoding="utf-8")
    assert read_toml(path) == {"name": "é", "a": {"b": 1}}


@pytest.mark.parametrize("kind", ["non-UTF-8", "directory", "device"])
def test_the_simulators_world_reader_shares_the_rules(tmp_path, kind):
    path, words = _bad_files(tmp_path)[kind]
    with pytest.raises(ParameterError) as err:
        load_world(path)
    assert err.value.parameter == str(path) and words in err.value.rule
