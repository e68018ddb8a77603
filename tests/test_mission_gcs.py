"""A mission in the ground-station world: one run, watched and read with stock tools.

`flock-mav run --gcs udp:HOST:PORT`: a station on one port sees every vehicle and is answered by
each (DENIED: a run enforces SYSID_MYGCS, MAVSDK's 245; the station here is 255); the run prints
where to attach. Its logs: world.tlog stamps never step back, and pymavlink's own tools
(mavlogdump.py, mavloss.py, mavflightmodes.py) read them right once `flock-mav dialect --install`
has put our dialect into a pymavlink (here a copy in tmp_path, never the venv's).
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pymavlink
import pytest
from mission_proc import RunProc, write_mission
from pymavlink import mavutil

from flock_mav.protocol.dialect import mavlink, parser
from flock_mav.protocol.tlog import read_messages, read_records

BIN = Path(sys.executable).parent
N = 3


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    """One short run with a pymavlink station on --gcs: (run folder, output, sysids seen, answers)."""
    tmp = tmp_path_factory.mktemp("gcs-run")
    conn = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=255, source_component=190,
                                      dialect="ardupilotmega")
    port = conn.port.getsockname()[1]
    crash = '[[faults]]\nkind = "crash"\nvehicle = 2\nat_s = 2\n'
    run = RunProc(write_mission(tmp, duration=4, faults=crash), tmp / "run", "--gcs", f"udp:127.0.0.1:{port}")
    try:
        run.wait_line(f"every vehicle streamed to udp 127.0.0.1:{port}", 60)
        seen: set[int] = set()
        deadline = time.monotonic() + 20
        while seen != set(range(1, N + 1)) and time.monotonic() < deadline:
            m = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
            if m is not None and m.get_srcComponent() == 1:
                seen.add(m.get_srcSystem())
        answers: dict[int, int] = {}
        for target in range(1, N + 1):
            conn.mav.command_long_send(target, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                                       mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
            deadline = time.monotonic() + 3
            while target not in answers and time.monotonic() < deadline:
                m = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.3)
                if m is not None and m.command == mavlink.MAV_CMD_REQUEST_MESSAGE and m.target_system == 255:
                    answers[m.get_srcSystem()] = m.result
        code = run.wait(90)
        output = run.output()
    finally:
        run.cleanup()
        conn.close()
    assert not run.leftovers()
    return {"out": tmp / "run", "output": output, "code": code, "seen": seen, "answers": answers}


def test_a_station_on_one_port_sees_every_vehicle_of_a_run(flown):
    assert flown["code"] in (0, 1) and "mission over" in flown["output"], flown["output"]
    assert "simulator up: 3 vehicles, sysids 1-3" in flown["output"]
    assert "commands are taken only from sysid 245" in flown["output"]
    assert flown["seen"] == {1, 2, 3}
    assert flown["answers"] == dict.fromkeys((1, 2, 3), mavlink.MAV_RESULT_DENIED)


def test_world_tlog_stamps_never_step_back(flown):
    """They stepped back at every frame with an event (events stamped inside the frame, after its state)."""
    stamps = [t for t, _ in read_records(flown["out"] / "world.tlog")]
    events = sum(1 for _, m in read_messages(flown["out"] / "world.tlog", parser()) if m.get_type() == "FLOCK_EVENT")
    assert events > 10 and len(stamps) > 100
    assert all(b >= a for a, b in zip(stamps, stamps[1:], strict=False))


def _pymavlink_copy(root: Path) -> Path:
    """A pymavlink package under root made of links to the installed one, its dialect folders real folders."""
    real = Path(pymavlink.__file__).resolve().parent
    pkg = root / "pymavlink"
    pkg.mkdir(parents=True)
    for entry in real.iterdir():
        if entry.name != "dialects":
            (pkg / entry.name).symlink_to(entry)
    (pkg / "dialects").mkdir()
    for entry in (real / "dialects").iterdir():
        if entry.name in ("v10", "v20"):
            (pkg / "dialects" / entry.name).mkdir()
            for f in entry.iterdir():
                if f.name != "__pycache__":
                    (pkg / "dialects" / entry.name / f.name).symlink_to(f)
        elif entry.name != "__pycache__":
            (pkg / "dialects" / entry.name).symlink_to(entry)
    return pkg / "dialects"


def _tool(name: str, *args: str, site: Path, **env: str) -> str:
    """A pymavlink tool on `site`'s pymavlink; MAVLINK_DIALECT=flockmav unless `env` says (MAVLINK20 unset)."""
    environ = {k: v for k, v in os.environ.items() if k not in ("MAVLINK20", "MAVLINK_DIALECT")}
    environ |= {"PYTHONPATH": str(site), "HOME": str(site), "MAVLINK_DIALECT": "flockmav", **env}
    p = subprocess.run([sys.executable, str(BIN / name), *args], capture_output=True, text=True, timeout=60,
                       env=environ, check=False)
    assert p.returncode == 0, p.stderr
    return p.stdout


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    """A pymavlink with our dialect installed by `flock-mav dialect --install --dialects-dir`."""
    root = tmp_path_factory.mktemp("site")
    dialects = _pymavlink_copy(root)
    p = subprocess.run([sys.executable, "-m", "flock_mav", "dialect", "--install", "--dialects-dir", str(dialects)],
                       capture_output=True, text=True, timeout=60, check=False)
    assert p.returncode == 0 and "wrote" in p.stdout, p.stderr
    check = subprocess.run([sys.executable, "-m", "flock_mav", "dialect", "--dialects-dir", str(dialects)],
                           capture_output=True, text=True, timeout=60, check=False)
    assert check.returncode == 0 and "installed, current" in check.stdout
    return root


def test_mavlogdump_decodes_our_messages(flown, site):
    world = str(flown["out"] / "world.tlog")
    events = sum(1 for _, m in read_messages(world, parser()) if m.get_type() == "FLOCK_EVENT")
    ours = _tool("mavlogdump.py", "--dialect", "flockmav", "--types", "FLOCK_EVENT", world, site=site)
    assert ours.count("FLOCK_EVENT {") == events  # stock pymavlink reads them as UNKNOWN_52110


def _total_loss(text: str) -> int:
    found = re.search(r"Total: (\d+) packets, (\d+) lost", text)
    assert found, text
    return int(found.group(2))


def test_mavloss_finds_no_loss_in_world_tlog_with_our_dialect(flown, site):
    world = str(flown["out"] / "world.tlog")
    stock = _tool("mavloss.py", world, site=site, MAVLINK_DIALECT="ardupilotmega")
    assert _total_loss(stock) > 0  # each undecoded FLOCK_EVENT counts as a lost frame of its vehicle
    assert _total_loss(_tool("mavloss.py", "--dialect", "flockmav", world, site=site)) == 0


def test_mavflightmodes_per_vehicle(flown, site):
    """world.tlog holds every vehicle: mavflightmodes follows the first system it hears (sysid 1). Each
    vehicle's modes are in its own ground link's tlog."""
    logs = [str(flown["out"] / "links" / f"vehicle{i:03d}-ground.tlog") for i in range(N)]
    text = _tool("mavflightmodes.py", *logs, site=site)
    per_log = text.split("Processing log")[1:]
    assert len(per_log) == N, text
    for i, part in enumerate(per_log):
        modes = re.findall(r"MAV.flightmode=(\w+)", part)
        assert modes[0] == "STABILIZE" and "GUIDED" in modes, text
        assert modes[-1] == ("GUIDED" if i == 2 else "LAND"), text  # vehicle 2 crashed in GUIDED; the others landed


def test_review_link_health_per_sender_with_the_shared_counter_and_the_speedup(flown):
    """MAVSDK numbers its frames with one counter across its 3 connections and heartbeats at 1 Hz of the
    wall clock (5 s of sim time at 5x): neither is loss or a link fault (they were, before)."""
    from flock_mav.mission.spec import load_mission
    from flock_mav.review.analyze import ReviewOptions, review
    from flock_mav.review.load import load_runs
    from flock_mav.review.table import rows

    reviewed = review(load_runs([flown["out"]])[0], ReviewOptions())
    ground = [link for link in reviewed.metrics["links"] if link["path"].endswith("-ground.tlog")]
    assert len(ground) == N
    mavsdk = [next(s for s in link["senders"] if s["sysid"] == 245) for link in ground]
    assert all(s["sent_elsewhere"] > 0 for s in mavsdk), mavsdk
    speedup = load_mission(flown["out"] / "mission.toml").schedule.speedup
    assert all(s["clock_speedup"] == speedup and s["heartbeat_gaps_over"] == 0 for s in mavsdk), mavsdk
    text = "\n".join(" ".join(map(str, r)) for r in rows(reviewed.metrics))
    assert "its frames on its other links" in text  # the heartbeat row shows the worst gap in wall terms: any sender


def test_times_are_mission_times_and_vehicles_sysids(flown):
    """Progress and review say which clock a time is on (mission time, 0 at the handover) and name vehicles
    by system id (they said "t=", "robots 0 and 1" and counted from the simulator's start)."""
    import json

    from flock_mav.review.analyze import review
    from flock_mav.review.load import load_runs
    from flock_mav.review.table import rows

    out = flown["output"]
    assert "= mission t=0" in out and re.search(r"mission t=\s+[\d.]+/4 s \(sim t=[\d.]+ s\)", out), out
    assert "suspected by each agent 0..0 vehicles" in out
    assert "crashed sysid 3 (index 2)" in out
    summary = json.loads((flown["out"] / "summary.json").read_text())
    fault = summary["faults_applied"][0]
    assert fault["vehicle_name"] == "sysid 3 (index 2)" and fault["at_s"] == 2
    assert fault["sim_t_s"] == pytest.approx(summary["handover_t_s"] + 2)
    record = load_runs([flown["out"]])[0]
    assert record.handover_t == pytest.approx(summary["handover_t_s"] + record.sim_epoch_s)
    table = {(s, k): v for s, k, v in rows(review(record).metrics)}
    assert table[("run", "times")].startswith("mission time: 0 at the handover")
    assert re.fullmatch(r"sysid 3 \(index 2\) at mission t = 2(\.0\d*)? s", table[("run", "crashes")]), table
    sep = table[("safety", "min separation")]
    assert re.search(r"at mission t = -?[\d.]+ s, vehicles sysid \d \(index \d\) and sysid \d \(index \d\)", sep), sep
