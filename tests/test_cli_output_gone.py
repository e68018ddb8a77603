"""A closed stdout (`| head`, `| tee` then Ctrl-C) never aborts a command nor loses its files; bad
option values are one error line and exit 2, not a traceback."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from mission_proc import write_mission

ROOT = Path(__file__).resolve().parents[1]


def _closed_early(*argv: str, lines: int = 0, timeout_s: float = 240) -> tuple[int, bytes]:
    """Run `flock-mav ARGV | head -LINES`: its exit code and its stderr."""
    proc = subprocess.Popen([sys.executable, "-m", "flock_mav", *argv], cwd=ROOT, stdin=subprocess.DEVNULL,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert proc.stdout is not None and proc.stderr is not None
    for _ in range(lines):
        proc.stdout.readline()
    proc.stdout.close()
    err = proc.stderr.read()
    proc.stderr.close()
    return proc.wait(timeout_s), err


def test_run_review_and_check_go_on_when_stdout_is_closed(tmp_path):
    out = tmp_path / "run"
    code, err = _closed_early("run", str(write_mission(tmp_path, 5)), "--out", str(out), lines=1)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["ok"] is True and summary["error"] is None, summary
    assert code == 0 and b"Traceback" not in err, err.decode()

    html = tmp_path / "r.html"
    code, err = _closed_early("review", str(out), "--html", str(html))
    assert code == 0 and b"Traceback" not in err, err.decode()
    assert html.stat().st_size > 0

    code, err = _closed_early("check", *map(str, sorted((ROOT / "missions").glob("*.toml"))))
    assert code == 0 and b"Traceback" not in err, err.decode()


def _error_line(capsys, *argv: str) -> str:
    from flock_mav.cli import main

    assert main(list(argv)) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    return err


def test_unreadable_replay_unmakeable_out_and_bad_connect_are_one_error_line(tmp_path, capsys):
    assert "--replay: cannot read" in _error_line(capsys, "lcm", "--replay", str(tmp_path / "missing.jsonl"))
    junk = tmp_path / "junk.jsonl"
    junk.write_text("not json\n")
    assert "--replay: " in _error_line(capsys, "lcm", "--replay", str(junk))
    out = tmp_path / "a-file"
    out.write_text("")
    mission = str(ROOT / "missions/free-running.toml")
    assert "cannot create the run folder" in _error_line(capsys, "run", mission, "--out", str(out / "run"))
    agent = ("--algorithm", "move-right", "--altitude", "5", "--duration", "0.1")
    assert "--connect: " in _error_line(capsys, "agent", "--connect", "bogus:xx", *agent)
    assert "--swarm: " in _error_line(capsys, "agent", "--connect", "udpout:127.0.0.1:9", "--perception", "telemetry",
                                      "--swarm", "udpin:0.0.0.0:x", *agent)


def test_gcs_errors_quote_the_value_as_typed_and_host_port_means_udp(capsys):
    import pytest

    from flock_mav.cli import main
    from flock_mav.mission.run_cmd import _gcs_address

    for typed in ("udp:127.0.0.1:99999", "127.0.0.1:0", "udp:127.0.0.1"):
        with pytest.raises(SystemExit) as stop:
            main(["run", str(ROOT / "missions/free-running.toml"), "--gcs", typed])
        assert stop.value.code == 2
        err = capsys.readouterr().err
        assert "argument --gcs: expected udp:HOST:PORT" in err and f"got {typed!r}" in err, err
    with pytest.raises(SystemExit):
        main(["run", str(ROOT / "missions/free-running.toml"), "--gcs", "tcp:127.0.0.1:5760"])
    assert "only udp:HOST:PORT is supported" in capsys.readouterr().err
    assert _gcs_address("127.0.0.1:14550") == _gcs_address("udp:127.0.0.1:14550") == ("127.0.0.1", 14550)


def test_an_agent_with_no_vehicle_says_what_it_waits_for():
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    p = subprocess.run([sys.executable, "-m", "flock_mav", "agent", "--connect", f"udpin:127.0.0.1:{port}",
                        "--algorithm", "move-right", "--altitude", "5", "--duration", "0.5"], check=False, cwd=ROOT,
                       capture_output=True, text=True, timeout=60, stdin=subprocess.DEVNULL)
    assert p.returncode == 0, p.stderr
    assert p.stderr.splitlines()[0].startswith(f"flock-mav agent: on udpin:127.0.0.1:{port}, waiting for"), p.stderr
