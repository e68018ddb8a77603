"""Acceptance: MAVProxy 1.8 `param load`/`param save`, `wp load`, `wp list` and `mode auto` (one session)."""

from __future__ import annotations

import math
import os
import subprocess
import sys
import time
from pathlib import Path

from mavproxy_driver import MAVPROXY, needs_mavproxy, say, stop, wait_text
from pymavlink import mavutil

from flock_mav.protocol.geodesy import TangentPlane
from sim_vehicle.config import SimConfig
from sim_vehicle.param_file import load_parm
from sim_vehicle.params import TABLE
from sim_vehicle.testing import SimProcess

pytestmark = needs_mavproxy
POINTS = ((15.0, 0.0, 8.0), (15.0, 15.0, 10.0), (0.0, 15.0, 8.0))
"""(north, east, altitude) metres from home of the three waypoints."""


def waypoint_file(path: Path) -> Path:
    """A QGC WPL 110 file: home, takeoff to 8 m, DO_CHANGE_SPEED 6 m/s, three waypoints, land."""
    cfg = SimConfig(count=1)
    plane = TangentPlane(cfg.origin)
    home = cfg.start_positions()[0]

    def ll(north: float, east: float) -> tuple[float, float]:
        lat, lon, _ = plane.to_global(home[0] + north, home[1] + east, 0.0)
        return float(lat), float(lon)

    rows = [(0, 1, 0, 16, 0, 0, *ll(0, 0), cfg.origin.alt_m), (1, 0, 3, 22, 0, 0, 0.0, 0.0, 8.0),
            (2, 0, 2, 178, 1, 6, 0.0, 0.0, 0.0)]
    rows += [(3 + k, 0, 3, 16, 0, 0, *ll(n, e), a) for k, (n, e, a) in enumerate(POINTS)]
    rows.append((6, 0, 3, 21, 0, 0, 0.0, 0.0, 0.0))
    lines = ["QGC WPL 110"]
    for seq, cur, frame, cmd, p1, p2, lat, lon, alt in rows:
        lines.append(f"{seq}\t{cur}\t{frame}\t{cmd}\t{p1}\t{p2}\t0\t0\t{lat:.8f}\t{lon:.8f}\t{alt:.2f}\t1")
    path.write_text("\n".join(lines) + "\n")
    return path








def test_mavproxy_loads_params_and_flies_a_mission(tmp_path):
    wps = waypoint_file(tmp_path / "square.txt")
    parm = tmp_path / "fast.parm"
    parm.write_text("# faster moves\nWPNAV_SPEED 800\nWPNAV_ACCEL 400   # cm/s/s\n")
    with SimProcess(["--count", "1", "--speedup", "20"], tmp_path / "sim") as sim:
        out = tmp_path / "mavproxy.out"
        env = dict(os.environ, MAVLINK20="1", HOME=str(tmp_path))
        p = subprocess.Popen(
            [sys.executable, str(MAVPROXY), "--master", f"udpout:127.0.0.1:{sim.ground_port(0)}", "--nowait",
             "--source-system", "255", "--state-basedir", str(tmp_path), "--default-modules",
             "param,wp,mode,arm,cmdlong"],
            stdin=subprocess.PIPE, stdout=out.open("w"), stderr=subprocess.STDOUT, env=env, text=True, cwd=tmp_path)
        try:
            assert wait_text(out, "online system 1", 20), out.read_text()
            assert wait_text(out, f"Received {len(TABLE)} parameters", 20), out.read_text()
            say(p, out, f"param load {parm}", "Loaded 2 parameters from")
            say(p, out, f"param save {tmp_path / 'saved.parm'}", "Saved")
            say(p, out, f"wp load {wps}", "Sent all 7 waypoints")
            say(p, out, "wp list", "Saved 7 waypoints")
            say(p, out, "mode guided", "DO_SET_MODE: ACCEPTED")
            say(p, out, "arm throttle", "COMPONENT_ARM_DISARM: ACCEPTED")
            say(p, out, "mode auto", "AUTO")
            deadline = time.monotonic() + 40
            while (v := sim.control("status")["vehicles"][0])["armed"] and time.monotonic() < deadline:
                time.sleep(0.1)
        finally:
            stop(p)
        text = out.read_text()
    assert "changed WPNAV_SPEED from 500.000000 to 800.000000" in text and "(changed 2)" in text, text
    saved = load_parm(tmp_path / "saved.parm")  # MAVProxy's own format reads back (system ids skipped)
    assert dict(saved.values)["WPNAV_SPEED"] == 800 and {n for _, n in saved.skipped} == {
        "SYSID_THISMAV", "SYSID_ENFORCE", "SYSID_MYGCS"}
    listed = (tmp_path / "way.txt").read_text().splitlines()
    assert len(listed) == 8 and listed[4].split("\t")[3] == "16"
    assert "waypoint 6" in text, text  # MISSION_CURRENT seen advancing to the landing
    log = mavutil.mavlink_connection(str(tmp_path / "mav.tlog"))
    track = []
    while (m := log.recv_match(type="LOCAL_POSITION_NED")) is not None:
        track.append((m.x, m.y, -m.z))
    for north, east, alt in POINTS:  # within WPNAV_RADIUS (2 m) and a 4 Hz sample's travel
        closest = min(math.dist(t, (north, east, alt)) for t in track)
        assert closest < 2.5, (north, east, alt, closest)
    assert not v["armed"] and v["mode"] == "AUTO" and math.hypot(v["north_m"], v["east_m"] - 15) < 2.0
