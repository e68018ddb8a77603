"""Nothing sent to the control interface stops the simulator or stalls its loop (a real process, real TCP)."""

from __future__ import annotations

import builtins
import itertools
import json
import socket
import time

import pytest

from sim_vehicle.control_interface import MAX_LINE, MAX_REQUESTS_PER_WAKE
from sim_vehicle.testing import SimProcess

PYTHON_EXCEPTIONS = [n for n in dir(builtins) if n.endswith(("Error", "Exception")) and n != "Exception"]
_probes = itertools.count()


@pytest.fixture(scope="module")
def sim():
    with SimProcess(["--count", "2", "--speedup", "4"]) as s:
        yield s
        assert s.alive(), s.stderr()
    assert s.returncode == 0


def _replies_before_probe(port: int, payload: bytes, timeout_s: float = 20.0) -> list[dict]:
    """Send `payload` then a status probe on one connection; every reply that came before the probe's."""
    probe = f"probe-{next(_probes)}"
    replies: list[dict] = []
    with socket.create_connection(("127.0.0.1", port), timeout=timeout_s) as c:
        c.sendall(payload + json.dumps({"op": "status", "id": probe}).encode() + b"\n")
        f = c.makefile("rb")
        while True:
            line = f.readline()
            assert line, "the control interface closed the connection"
            rep = json.loads(line)
            if rep.get("id") == probe:
                assert rep["ok"] is True
                return replies
            replies.append(rep)


HOSTILE = {
    "deep-brackets": b"[" * 1024 + b"\n",
    "deep-brackets-in-an-object": b'{"op": ' + b"[" * 100_000 + b"\n",
    "deep-objects": b'{"a":' * 5000 + b"\n",
    "over-long-line": b"x" * (MAX_LINE + 10) + b"\n",
    "over-long-valid-request": b'{"op": "status", "pad": "' + b"a" * (3 * MAX_LINE) + b'"}\n',
    "not-UTF-8": b"\xff\xfe\x00\x80garbage\n",
    "not-UTF-8-inside-a-string": b'{"op": "\xff\xc3"}\n',
    "NaN-id": b'{"op": "status", "id": NaN}\n',
    "object-id": b'{"op": "status", "id": {"a": [1]}}\n',
    "infinite-number": b'{"op": "link", "vehicle": 0, "drop": 1e999}\n',
    "huge-integer": b'{"op": "wait", "until_s": ' + b"9" * 400 + b"}\n",
    "integer-too-long-to-parse": b'{"op": "wait", "until_s": ' + b"9" * 5000 + b"}\n",
    "far-wait": b'{"op": "wait", "until_s": 1e300}\n',
    "far-crash": b'{"op": "crash", "vehicle": 0, "at_s": 1e300}\n',
    "huge-fault-window": b'{"op": "agent_fault", "vehicle": 0, "kind": "memory_corruption", "end_s": 1e20}\n',
    "huge-fault-value": b'{"op": "agent_fault", "vehicle": 0, "kind": "memory_corruption", "value": 1e300}\n',
    "not-an-object": b"[1, 2]\n",
    "null": b"null\n",
    "op-of-a-wrong-type": b'{"op": ["status"]}\n',
}


@pytest.mark.parametrize("payload", HOSTILE.values(), ids=HOSTILE.keys())
def test_a_hostile_line_gets_one_error_reply_and_the_simulator_runs_on(sim, payload):
    before = sim.control("status")
    replies = _replies_before_probe(int(sim.info["control_port"]), payload)
    assert len(replies) == 1, replies
    (rep,) = replies
    assert rep["ok"] is False and isinstance(rep["error"], str) and rep["error"]
    assert not [n for n in PYTHON_EXCEPTIONS if n in rep["error"]], rep["error"]
    assert "Traceback" not in rep["error"]
    after = sim.control("status")
    assert sim.alive() and after["ok"] and after["crashes"] == before["crashes"] == 0


def test_an_over_long_line_in_pieces_gets_one_reply(sim):
    port = int(sim.info["control_port"])
    with socket.create_connection(("127.0.0.1", port), timeout=20) as c:
        for _ in range(5):
            c.sendall(b"y" * MAX_LINE)
            time.sleep(0.05)
        c.sendall(b'"}\n{"op": "status", "id": "after"}\n')
        f = c.makefile("rb")
        first, second = json.loads(f.readline()), json.loads(f.readline())
    assert first["ok"] is False and str(MAX_LINE) in first["error"]
    assert second["ok"] is True and second["id"] == "after"


def test_a_client_that_never_reads_is_dropped_and_stalls_nothing(sim):
    port = int(sim.info["control_port"])
    start = sim.control("status")
    slow = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    slow.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    slow.settimeout(0.5)
    slow.connect(("127.0.0.1", port))
    burst = b'{"op": "status"}\n' * 500
    clock = [start["t_s"]]
    dropped = False
    deadline = time.monotonic() + 60
    try:
        while not dropped and time.monotonic() < deadline:
            try:
                slow.sendall(burst)
            except TimeoutError:
                pass  # the simulator reads a client's requests only as fast as it handles them
            except OSError:
                dropped = True  # reset by the simulator
            clock.append(sim.control("status")["t_s"])
    finally:
        slow.close()
    end = sim.control("status")
    assert dropped, "the client that never reads was not dropped"
    assert end["control_clients_dropped"] == start["control_clients_dropped"] + 1
    assert clock == sorted(clock) and clock[-1] > clock[0], "the clock stopped while the slow client was served"
    assert end["lag_resets"] == start["lag_resets"], "the loop fell behind real time while the slow client was served"
    assert sim.alive()


def test_many_requests_in_one_write_are_answered_once_each_in_order(sim):
    port = int(sim.info["control_port"])
    n = 10 * MAX_REQUESTS_PER_WAKE
    with socket.create_connection(("127.0.0.1", port), timeout=20) as c:
        c.sendall(b"".join(json.dumps({"op": "status", "id": k}).encode() + b"\n" for k in range(n)))
        f = c.makefile("rb")
        ids = [json.loads(f.readline())["id"] for _ in range(n)]
    assert ids == list(range(n))
