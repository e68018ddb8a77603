"""Parameter files: `.parm` parsing, `--defaults`, and [params] in world and mission files."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest
from pymavlink import mavutil

from flock_mav.errors import ParameterError
from flock_mav.mission.spec import MissionError, parse_mission
from flock_mav.mission.world import world_document, write_toml
from sim_vehicle.__main__ import main
from sim_vehicle.config import load_world, world_from_mapping
from sim_vehicle.param_file import load_parm, parse_parm
from sim_vehicle.testing import CoreHarness, SimProcess

MISSIONS = Path(__file__).resolve().parent.parent / "missions"


def test_parm_lines_comments_commas_and_read_only_names():
    text = "# saved\nWPNAV_SPEED     800.000000\n\nfence_radius,200  # trailing\nSYSID_THISMAV 7\n"
    parm = parse_parm(text, "x.parm")
    assert parm.values == (("WPNAV_SPEED", 800.0), ("FENCE_RADIUS", 200.0))
    assert parm.skipped == ((5, "SYSID_THISMAV"),)


@pytest.mark.parametrize(("text", "rule"), [
    ("WPNAV_SPEED 800\nNO_SUCH_PARAM 1\n", "x.parm:2: unknown parameter NO_SUCH_PARAM"),
    ("WPNAV_SPEED fast\n", "x.parm:1: WPNAV_SPEED: value is not a number"),
    ("WPNAV_SPEED 8000\n", "x.parm:1: WPNAV_SPEED must be within [20, 2000]"),
    ("WPNAV_SPEED 800 1\n", "x.parm:1: expected NAME VALUE"),
])
def test_bad_parm_lines_name_file_and_line(text, rule):
    with pytest.raises(ParameterError) as err:
        parse_parm(text, "x.parm")
    assert str(err.value).startswith(rule)


def test_missing_file_is_a_clear_error(tmp_path):
    with pytest.raises(ParameterError, match="cannot read the parameter file"):
        load_parm(tmp_path / "nope.parm")


def test_world_params_table_is_applied_to_every_vehicle():
    cfg = world_from_mapping({"vehicles": {"count": 2}, "params": {"WPNAV_SPEED": 900, "FENCE_ACTION": 2}})
    core = CoreHarness(cfg).core
    assert core.params.column("WPNAV_SPEED").tolist() == [900, 900]
    assert core.params.column("FENCE_ACTION").tolist() == [2, 2]
    assert core.fleet.speed_max_m_s.tolist() == [9.0, 9.0]
    with pytest.raises(ParameterError, match="params.BOGUS: unknown parameter"):
        world_from_mapping({"params": {"BOGUS": 1}})
    with pytest.raises(ParameterError, match="params.SYSID_THISMAV: SYSID_THISMAV is read-only"):
        world_from_mapping({"params": {"SYSID_THISMAV": 3}})


def test_mission_params_reach_the_world_document(tmp_path):
    raw = tomllib.loads((MISSIONS / "free-running.toml").read_text())
    raw["params"] = {"WPNAV_SPEED": 700, "FENCE_RADIUS": 300}
    m = parse_mission(raw, "free-running.toml")
    doc = world_document(m)
    assert doc["params"] == {"WPNAV_SPEED": 700, "FENCE_RADIUS": 300}
    write_toml(doc, tmp_path / "world.toml")  # as `flock-mav run` writes it for the simulator
    assert dict(load_world(tmp_path / "world.toml").params) == {"WPNAV_SPEED": 700, "FENCE_RADIUS": 300}
    raw["params"] = {"WPNAV_SPEED": 1}
    with pytest.raises(MissionError, match="params.WPNAV_SPEED"):
        parse_mission(raw, "free-running.toml")


def test_defaults_flag_errors_exit_2_naming_the_line(tmp_path, capsys):
    bad = tmp_path / "bad.parm"
    bad.write_text("WPNAV_SPEED 800\nWPNAV_SPEDE 800\n")
    assert main(["--defaults", str(bad), "--base-port", "0"]) == 2
    assert f"{bad}:2: unknown parameter WPNAV_SPEDE" in capsys.readouterr().err


def test_defaults_file_is_served_over_mavlink(tmp_path):
    world = tmp_path / "w.toml"
    world.write_text('[vehicles]\ncount = 2\n[params]\nWPNAV_SPEED = 900\nRTL_ALT = 2000\n')
    parm = tmp_path / "d.parm"
    parm.write_text("WPNAV_SPEED 700\nSYSID_THISMAV 9\n")
    with SimProcess(["--world", str(world), "--defaults", str(parm)], tmp_path / "sim") as sim:
        c = mavutil.mavlink_connection(f"udpout:127.0.0.1:{sim.ground_port(1)}", source_system=255)
        try:
            got = {}
            for name in ("WPNAV_SPEED", "RTL_ALT", "SYSID_THISMAV"):
                for _ in range(20):
                    c.mav.param_request_read_send(2, 1, name.encode(), -1)
                    m = c.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.5)
                    if m is not None and m.param_id == name:
                        got[name] = m.param_value
                        break
        finally:
            c.close()
    assert got == {"WPNAV_SPEED": 700.0, "RTL_ALT": 2000.0, "SYSID_THISMAV": 2.0}  # file over world; ids kept
    assert "d.parm:2: SYSID_THISMAV is read-only here, skipped" in sim.stderr()
