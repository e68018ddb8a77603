"""The simulator's logs are on disk as they are written: a SIGKILLed simulator leaves readable tlogs."""

from __future__ import annotations

import signal
import time
from pathlib import Path

from pymavlink import mavutil

from flock_mav.protocol import codec, tlog
from flock_mav.protocol.dialect import mavlink as M
from flock_mav.review.tlog import scan
from sim_vehicle.links import Tap
from sim_vehicle.testing import SimProcess

GCS_SYSID = 250


def _wait_for_size(path: Path, timeout_s: float = 10.0) -> int:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if path.exists() and path.stat().st_size > 0:
            return path.stat().st_size
        time.sleep(0.05)
    return path.stat().st_size if path.exists() else 0


def test_a_sigkilled_simulator_leaves_every_tlog_readable_to_its_last_record(tmp_path):
    links = tmp_path / "links"
    world = tmp_path / "world.tlog"
    args = ["--count", "2", "--speedup", "10", "--link-tlogs", str(links), "--tlog", str(world)]
    with SimProcess(args, workdir=tmp_path / "sim") as sim:
        gcs = mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{sim.ground_port(0)}", source_system=GCS_SYSID, source_component=190
        )
        try:
            gcs.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            assert gcs.wait_heartbeat(timeout=5) is not None
            gcs.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            ground = links / "vehicle000-ground.tlog"
            assert _wait_for_size(ground) > 0, "a link tlog stays empty while the simulator runs"
            time.sleep(0.5)
            sim.proc.send_signal(signal.SIGKILL)  # type: ignore[union-attr]
            sim.proc.wait(10)  # type: ignore[union-attr]
        finally:
            gcs.close()
    tlogs = sorted(links.glob("*.tlog"))
    assert [p.name for p in tlogs] == [f"vehicle{i:03d}-{k}.tlog" for i in range(2) for k in ("companion", "ground")]
    for path in [*tlogs, world]:
        s = scan(path)
        assert s.records > 0, f"{path.name} is empty after SIGKILL"
        assert s.status in ("complete", "cut short") and s.skipped_bytes == 0, (path.name, s.status, s.detail)
        assert s.has("HEARTBEAT"), path.name
    g = scan(links / "vehicle000-ground.tlog")
    assert (g.sysid == GCS_SYSID).any(), "the ground station's frames were not recorded"
    assert (g.sysid == 1).any(), "the vehicle's own frames were not recorded"


def test_a_tap_writes_each_datagram_at_once(tmp_path):
    path = tmp_path / "t.tlog"
    w = tlog.TlogWriter(path)
    ch = codec.Channel(3, 1)
    tap = Tap(w, lambda: 1_700_000_000_000_000)
    frames = [ch.pack("HEARTBEAT", type=2), ch.pack("SYS_STATUS", load=7)]
    tap.add_datagram(b"".join(frames))
    assert [f for _, f in tlog.read_records(path)] == frames  # on disk before any flush or close
    tap.add(frames[0])
    assert len(list(tlog.read_records(path))) == 3
    w.close()


def test_a_writer_on_a_full_disk_ends_its_log_and_never_raises(tmp_path):
    w = tlog.TlogWriter(Path("/dev/full"))
    w.write(1, [b"\xfd" + bytes(20)])
    w.add(2, b"\xfd" + bytes(20))
    w.flush()
    w.write(3, [b"\xfd" + bytes(20)] * 2)
    w.close()
    assert w.error is not None and "write failed" in w.error and w.records == 0 and w.lost == 4


def test_a_full_disk_under_one_link_log_does_not_stop_the_simulator(tmp_path):
    links = tmp_path / "links"
    links.mkdir()
    (links / "vehicle000-ground.tlog").symlink_to("/dev/full")
    args = ["--count", "1", "--speedup", "10", "--link-tlogs", str(links)]
    with SimProcess(args, workdir=tmp_path / "sim") as sim:
        gcs = mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{sim.ground_port(0)}", source_system=GCS_SYSID, source_component=190
        )
        try:
            gcs.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            assert gcs.wait_heartbeat(timeout=5) is not None
            t0 = sim.control("status")["t_s"]
            time.sleep(1.0)
            status = sim.control("status")
        finally:
            gcs.close()
        assert sim.alive() and status["t_s"] > t0
        assert len(status["log_errors"]) == 1 and "vehicle000-ground.tlog" in status["log_errors"][0]
        assert sim.stop() == 0
    assert "write failed" in sim.stderr() + (tmp_path / "sim" / "sim.out").read_text()
    assert scan(links / "vehicle000-companion.tlog").records > 0  # the other link logs on
