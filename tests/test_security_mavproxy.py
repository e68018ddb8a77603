"""MAVProxy flies a signed vehicle with `signing setup PASSPHRASE`, and cannot with the wrong passphrase."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

from mavproxy_driver import MAVPROXY, needs_mavproxy, say, stop, wait_text

from flock_mav.protocol.link_security import write_key
from sim_vehicle.testing import SimProcess

pytestmark = needs_mavproxy


def mavproxy(port: int, passphrase: str, workdir: Path) -> tuple[subprocess.Popen[str], Path]:
    """MAVProxy on a ground link, MAVLink 2 (signing needs it), signing set up at start, its files in workdir."""
    out = workdir / "mavproxy.out"
    env = dict(os.environ, MAVLINK20="1", HOME=str(workdir))
    p = subprocess.Popen(
        [sys.executable, str(MAVPROXY), "--master", f"udpout:127.0.0.1:{port}", "--nowait", "--source-system", "255",
         "--cmd", f"signing setup {passphrase}", "--state-basedir", str(workdir),
         "--default-modules", "signing,mode,arm,cmdlong"],
        stdin=subprocess.PIPE, stdout=out.open("w"), stderr=subprocess.STDOUT, env=env, text=True, cwd=workdir)
    return p, out








def test_mavproxy_flies_a_signed_vehicle(tmp_path):
    """The wrong key's refusal is shown with pymavlink in test_security_sim (a second MAVProxy costs seconds)."""
    key = write_key(tmp_path / "signing.key")
    passphrase = key.read_text(encoding="ascii").strip()
    args = ["--count", "1", "--speedup", "5", "--signing-key", str(key), "--sysid-enforce"]
    with SimProcess(args, tmp_path / "sim") as sim:
        p, out = mavproxy(sim.ground_port(0), passphrase, tmp_path)
        try:
            assert wait_text(out, "online system 1", 20), out.read_text()
            say(p, out, "mode guided", "DO_SET_MODE: ACCEPTED", timeout_s=5)
            say(p, out, "arm throttle", "COMPONENT_ARM_DISARM: ACCEPTED", timeout_s=5)
            say(p, out, "takeoff 10", "NAV_TAKEOFF: ACCEPTED", timeout_s=5)
            deadline = time.monotonic() + 5
            while (v := sim.control("status")["vehicles"][0])["alt_m"] < 2.0 and time.monotonic() < deadline:
                time.sleep(0.1)
        finally:
            stop(p)
    assert v["armed"] and v["mode"] == "GUIDED" and v["alt_m"] >= 2.0, v
    ground = v["link_security"]["ground"]
    assert ground["signed_in"] > 3 and ground["accepted"] == ground["signed_in"]
    assert ground["refused"]["unsigned"] >= 1  # MAVProxy's own SETUP_SIGNING leaves before its key is set
