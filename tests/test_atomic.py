"""The one atomic-write helper: the old file or the whole new one, never half, and no temporary file left
(for every writer that uses it: run summaries, sweep manifests, plans and results tables)."""

import contextlib
import json
import os
import resource
import signal

import pytest

from flock_mav.atomic import atomic_write, write_json_atomic, write_text_atomic
from flock_mav.mission import run_cmd
from flock_mav.sweep.table import ResultsTable


class Unserializable:
    """json.dump cannot write this one, and str() of it fails too (so default=str cannot save it)."""

    def __str__(self) -> str:
        raise RuntimeError("cannot be written")


def test_a_failing_serialization_leaves_the_old_file_and_no_temporary_file(tmp_path):
    path = tmp_path / "summary.json"
    write_json_atomic(path, {"run": "old"})
    with pytest.raises(RuntimeError, match="cannot be written"):
        write_json_atomic(path, {"first": list(range(1000)), "then": Unserializable()})
    assert json.loads(path.read_text()) == {"run": "old"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["summary.json"]


@contextlib.contextmanager
def _file_size_limit(n_bytes: int):
    """Writes past `n_bytes` fail with EFBIG, as on a full disk (SIGXFSZ ignored, so it is an OSError)."""
    old_limit = resource.getrlimit(resource.RLIMIT_FSIZE)
    old_handler = signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (n_bytes, old_limit[1]))
    try:
        yield
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, old_limit)
        signal.signal(signal.SIGXFSZ, old_handler)


def test_a_run_summary_whose_write_fails_midway_leaves_the_old_file_and_no_temporary_file(tmp_path):
    path = tmp_path / "summary.json"
    path.write_text('{"old": true}')
    with pytest.raises(OSError), _file_size_limit(4096):
        run_cmd.write_json_atomic(path, {"statuses": list(range(10_000))}, indent=2)
    assert json.loads(path.read_text()) == {"old": True}
    assert [p.name for p in tmp_path.iterdir()] == ["summary.json"]


def test_an_error_inside_the_block_leaves_the_target_untouched(tmp_path):
    path = tmp_path / "plan.jsonl"
    write_text_atomic(path, "old\n")
    with pytest.raises(KeyboardInterrupt), atomic_write(path) as f:
        f.write("half of the new")
        raise KeyboardInterrupt
    assert path.read_text() == "old\n"
    assert [p.name for p in tmp_path.iterdir()] == ["plan.jsonl"]


def test_a_new_file_gets_the_permissions_a_plain_open_would_give(tmp_path):
    write_text_atomic(tmp_path / "a.txt", "x")
    (tmp_path / "b.txt").write_text("x")
    assert os.stat(tmp_path / "a.txt").st_mode == os.stat(tmp_path / "b.txt").st_mode


def test_a_results_table_rewrite_that_fails_keeps_the_old_table(tmp_path, monkeypatch):
    table = ResultsTable(tmp_path / "results.csv")
    table.append({"run_id": "r1", "point_id": "p", "index": 0, "seed": 1, "status": "ok"})
    before = (tmp_path / "results.csv").read_text()

    def boom(row):
        raise RuntimeError("disk full")

    monkeypatch.setattr(table, "_line", boom)
    with pytest.raises(RuntimeError, match="disk full"):
        table._rewrite()
    assert (tmp_path / "results.csv").read_text() == before
    assert [p.name for p in tmp_path.iterdir()] == ["results.csv"]
