"""The Ray backend gives the process pool's rows: a local Ray cluster (`ray start --head` on free
loopback ports, started here and stopped after) runs the same small F_T sweep as the pool. Every Ray
process here runs with an empty home folder (a token once left in ~/.ray must not make these pass):
the test cluster has its own token in its own temp folder, a private instance makes its own."""

import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from flock_mav.sweep.driver import RESULTS
from flock_mav.sweep.ray_backend import SINGLE_MACHINE_ENV, TOKEN_ENV, TOKEN_PATH_ENV, ray_available, write_token
from flock_mav.sweep.table import ResultsTable, comparable

ROOT = Path(__file__).resolve().parent.parent
SMALL = ["--seeds", "2", "--set", "k=[2]", "--set", "n=[4]", "--set", "activations=300"]

pytestmark = pytest.mark.skipif(not ray_available(), reason="Ray is not installed (pip install '.[ray]')")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _fresh_env(home: Path, **extra: str) -> dict[str, str]:
    """Our environment as on a machine that never ran Ray: an empty HOME, no token variable."""
    home.mkdir(exist_ok=True)
    env = {k: v for k, v in os.environ.items() if k not in (TOKEN_ENV, TOKEN_PATH_ENV)}
    return {**env, "HOME": str(home), **extra}


def _session_processes(sid: int) -> list[str]:
    out = subprocess.run(["ps", "-eo", "pid,sid,args"], capture_output=True, text=True, check=True).stdout
    return [line for line in out.splitlines()[1:] if line.split()[1] == str(sid)]


@pytest.fixture
def ray_cluster(tmp_path):
    """A one-node Ray cluster on 127.0.0.1 (its own session, so everything it starts is found and stopped)."""
    ray_bin = Path(sys.executable).with_name("ray")
    port, agent = _free_port(), _free_port()
    log = tmp_path / "ray-head.log"
    ray_tmp = tempfile.mkdtemp(prefix="fmray")  # short: Ray's socket paths must fit in 107 bytes
    env = _fresh_env(tmp_path / "home", **{SINGLE_MACHINE_ENV: "0", TOKEN_PATH_ENV: str(write_token(ray_tmp))})
    argv = [str(ray_bin), "start", "--head", "--block", f"--port={port}", "--node-ip-address=127.0.0.1",
            f"--dashboard-agent-listen-port={agent}", "--include-dashboard=false", "--num-cpus=2",
            "--disable-usage-stats", f"--temp-dir={ray_tmp}"]
    with open(log, "wb") as f:
        head = subprocess.Popen(argv, stdout=f, stderr=subprocess.STDOUT, env=env, start_new_session=True)
    try:
        deadline = time.monotonic() + 90
        while "Ray runtime started" not in log.read_text(errors="replace"):
            if head.poll() is not None or time.monotonic() > deadline:
                pytest.fail(f"ray start --head did not come up: {log.read_text(errors='replace')[-2000:]}")
            time.sleep(0.2)
        yield f"127.0.0.1:{port}", env
    finally:
        head.send_signal(signal.SIGTERM)
        try:
            head.wait(60)
        except subprocess.TimeoutExpired:
            os.killpg(head.pid, signal.SIGKILL)
            head.wait(10)
        deadline = time.monotonic() + 20
        while _session_processes(head.pid) and time.monotonic() < deadline:
            time.sleep(0.2)
        left = _session_processes(head.pid)
        if left:
            os.killpg(head.pid, signal.SIGKILL)
        shutil.rmtree(ray_tmp, ignore_errors=True)
        assert not left, left


def test_a_ray_cluster_gives_the_pools_rows(tmp_path, ray_cluster):
    address, env = ray_cluster
    sweep = str(ROOT / "sweeps/ft-k-n.toml")
    tokenless = {k: v for k, v in env.items() if k != TOKEN_PATH_ENV}
    refused = subprocess.run([sys.executable, "-m", "flock_mav", "sweep", sweep, "--out", str(tmp_path / "no"),
                              "--ray", address, *SMALL], capture_output=True, text=True, timeout=120, cwd=ROOT,
                             env=tokenless, check=False)
    assert refused.returncode == 2, refused.stdout + refused.stderr
    assert f"--ray {address}: the cluster uses token authentication and this machine has no token" in refused.stderr
    assert "RAY_AUTH_TOKEN_PATH" in refused.stderr and "Traceback" not in refused.stderr
    assert not (tmp_path / "no").exists()
    on_ray = subprocess.run([sys.executable, "-m", "flock_mav", "sweep", sweep, "--out", str(tmp_path / "ray"),
                             "--ray", address, *SMALL], capture_output=True, text=True, timeout=300, cwd=ROOT, env=env,
                            check=False)
    assert on_ray.returncode == 0, on_ray.stdout + on_ray.stderr
    assert f"Ray cluster at {address}: 2 CPUs on 1 node" in on_ray.stderr
    on_pool = subprocess.run([sys.executable, "-m", "flock_mav", "sweep", sweep, "--out", str(tmp_path / "pool"),
                              "--workers", "2", *SMALL], capture_output=True, text=True, timeout=300, cwd=ROOT,
                             env=env, check=False)
    assert on_pool.returncode == 0, on_pool.stderr
    ray_rows = {r["run_id"]: r for r in ResultsTable(tmp_path / "ray" / RESULTS).rows}
    pool_rows = {r["run_id"]: r for r in ResultsTable(tmp_path / "pool" / RESULTS).rows}
    assert len(ray_rows) == 4 and set(ray_rows) == set(pool_rows)
    for rid, row in ray_rows.items():
        assert row["status"] == "ok"
        assert comparable(row) == comparable(pool_rows[rid])
    assert sum(1 for c in next(iter(ray_rows.values())) if c.startswith(("alg.", "review.", "engine."))) > 100


def test_an_address_where_nothing_answers_is_refused_at_once_and_nothing_is_written(tmp_path):
    with socket.socket() as s:  # a port that was free a moment ago: nothing listens there
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    t0 = time.monotonic()
    p = subprocess.run([sys.executable, "-m", "flock_mav", "sweep", str(ROOT / "sweeps/ft-k-n.toml"), "--out",
                        str(tmp_path / "o"), "--ray", f"127.0.0.1:{port}", *SMALL], capture_output=True, text=True,
                       timeout=120, cwd=ROOT, check=False)
    assert p.returncode == 2 and f"--ray 127.0.0.1:{port}: cannot connect to a Ray cluster there" in p.stderr
    assert time.monotonic() - t0 < 30 and not (tmp_path / "o").exists()


def test_a_private_instance_makes_its_own_token_and_leaves_home_alone(tmp_path):
    home = tmp_path / "home"
    p = subprocess.run([sys.executable, "-m", "flock_mav", "sweep", str(ROOT / "sweeps/ft-k-n.toml"), "--out",
                        str(tmp_path / "o"), "--ray", "local", "--workers", "1", "--seeds", "1", "--set", "k=[2]",
                        "--set", "n=[4]", "--set", "crashes=[0]", "--set", "activations=100"],
                       capture_output=True, text=True, timeout=300, cwd=ROOT, env=_fresh_env(home), check=False)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "private local Ray instance" in p.stderr
    assert [r["status"] for r in ResultsTable(tmp_path / "o" / RESULTS).rows] == ["ok"]
    assert list(home.iterdir()) == []  # no ~/.ray/auth_token: the next `ray start` here finds no stray token


def test_kill_9_of_a_sweep_on_a_private_instance_leaves_no_ray_process(tmp_path):
    from test_sweep_orphans import GONE_WITHIN_S, _descendants, _gone_within

    proc = subprocess.Popen([sys.executable, "-m", "flock_mav", "sweep", str(ROOT / "sweeps/ft-k-n.toml"), "--out",
                             str(tmp_path / "o"), "--ray", "local", "--workers", "2", "--seeds", "4", "--set", "k=[2]",
                             "--set", "n=[6]", "--set", "crashes=[0]", "--set", "activations=200000"], cwd=ROOT,
                            env=_fresh_env(tmp_path / "home"), stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        while sum(c.startswith("ray::_execute") for c in _descendants(proc.pid).values()) < 2:
            assert proc.poll() is None and time.monotonic() < deadline, "the Ray tasks did not start"
            time.sleep(0.2)
        tree = _descendants(proc.pid)
        temp_dirs = [p for p in Path(tempfile.gettempdir()).glob("fmray-*")
                     if any(str(p) in cmd for cmd in tree.values())]
        proc.kill()
        proc.wait(10)
        took, left = _gone_within(tree, GONE_WITHIN_S)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)
    assert left == [], left
    assert len(temp_dirs) == 1 and not temp_dirs[0].exists()  # the instance's folder (and token) removed
    print(f"kill -9 of a sweep on a private Ray instance: its {len(tree)} processes gone {took:.1f} s later")
