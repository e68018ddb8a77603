"""One set of rules: what the simulator refuses, `flock-mav check` refuses before anything starts,
naming the mission's own field; command-line overrides go through the same validation."""

import argparse
import math
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from flock_mav.errors import ParameterError
from flock_mav.mission import MissionError, load_mission, parse_mission
from flock_mav.mission.spec import speedup_arg, with_overrides
from flock_mav.mission.world import world_document
from sim_vehicle.config import world_from_mapping

MISSIONS = Path(__file__).resolve().parent.parent / "missions"
BASE = (MISSIONS / "ft-async-crash.toml").read_text(encoding="utf-8")
START = "start = [[-2.051, 8.988], [5.748, 7.208], [-8.306, 4.000], [9.219, -0.000]"
OBSTACLE_ON_VEHICLE_3 = '\n[[obstacles]]\ntype = "disc"\ncenter = [30.0, 0.0]\nradius_m = 1.0\n' \
                        '\n[[obstacles]]\ntype = "disc"\ncenter = [9.219, 0.0]\nradius_m = 1.0\n'

# (what is wrong, change to ft-async-crash.toml, the mission field the error must name, words of the rule)
BROKEN = [
    ("altitude 100 km", ("altitude_m = 10.0", "altitude_m = 100000.0"), "vehicles.altitude_m", "within [1, 100] m"),
    ("rate 1e9 Hz", ("rate_hz = 5.0", "rate_hz = 1e9"), "schedule.rate_hz", "within (0, 100] Hz"),
    ("duplicate start", (START, START.replace("[9.219, -0.000]", "[-8.306, 4.000]")), "vehicles.start[3]",
     "vehicles 2 and 3 overlap"),
    ("latitude 90", ("lat_deg = -35.363261", "lat_deg = 90.0"), "origin.lat_deg", "[-89, 89]"),
    ("obstacle over a start", ("[criteria]", OBSTACLE_ON_VEHICLE_3 + "\n[criteria]"), "obstacles[1]",
     "vehicle 3 starts"),
    ("negative seed", ("seed = 1", "seed = -1"), "schedule.seed", "[0, 2^32"),
    ("seed past 32 bits for its faults", ("seed = 1", "seed = 4294967295"), "schedule.seed", "[0, 2^32 - 1)"),
    ("negative layout seed", ("altitude_m = 10.0", "altitude_m = 10.0\nseed = -1"), "vehicles.seed", "[0, 2^32)"),
    ("a k whose zones vanish", ("k = 2\nrate_hz", "k = 100000000000000000000\nrate_hz"),
     "algorithm.params.leader_step_m", "with k = 100000000000000000000 from schedule.k"),
]


def _mission(tmp_path: Path, old: str, new: str, name: str = "m.toml") -> Path:
    assert BASE.count(old) == 1
    path = tmp_path / name
    path.write_text(BASE.replace(old, new), encoding="utf-8")
    return path


@pytest.mark.parametrize(("what", "change", "field", "rule"), BROKEN, ids=[b[0] for b in BROKEN])
def test_check_refuses_what_the_simulator_would_refuse_naming_the_missions_field(tmp_path, what, change, field,
                                                                                 rule):
    path = _mission(tmp_path, *change)
    p = subprocess.run([sys.executable, "-m", "flock_mav", "check", str(path)], capture_output=True, text=True,
                       timeout=60, check=False)
    assert p.returncode == 2, p.stdout
    assert f"{path}: {field}: " in p.stderr and rule in p.stderr, p.stderr
    assert "world.toml" not in p.stderr and "Traceback" not in p.stderr
    with pytest.raises(MissionError) as err:
        load_mission(path)
    assert err.value.field == field


def test_the_simulator_refuses_the_same_worlds_by_the_same_rules(tmp_path):
    """The world the mission would generate with the broken value: the simulator's own check says the
    same rule (one rule function), in the world file's own field names."""
    good = load_mission(MISSIONS / "ft-async-crash.toml")
    doc = world_document(good)
    doc["vehicles"]["altitude_m"] = 100000.0
    with pytest.raises(ParameterError) as sim_err:
        world_from_mapping(doc)
    with pytest.raises(MissionError) as mission_err:
        load_mission(_mission(tmp_path, *BROKEN[0][1]))
    assert sim_err.value.parameter == "vehicles.altitude_m"
    assert mission_err.value.rule.startswith(sim_err.value.rule)

    doc = world_document(good)
    north, east = doc["vehicles"]["positions_ne_m"][3]
    doc["obstacles"] = [{"kind": "disc", "north_m": north + 0.1, "east_m": east, "radius_m": 0.05}]
    with pytest.raises(ParameterError) as sim_err:
        world_from_mapping(doc)
    assert sim_err.value.parameter == "obstacles[0]" and "vehicle 3 starts" in sim_err.value.rule

    doc = world_document(good)
    doc["vehicles"]["positions_ne_m"][5] = doc["vehicles"]["positions_ne_m"][1]
    with pytest.raises(ParameterError) as sim_err:
        world_from_mapping(doc)
    assert sim_err.value.parameter == "vehicles.positions_ne_m[5]" and "vehicles 1 and 5 overlap" in sim_err.value.rule


@pytest.mark.parametrize("mission", sorted(MISSIONS.glob("*.toml")), ids=lambda p: p.stem)
def test_every_shipped_mission_is_a_world_the_simulator_accepts(mission):
    world_from_mapping(world_document(load_mission(mission)))


def test_a_generated_layout_too_tight_names_the_spacing(tmp_path):
    path = tmp_path / "tight.toml"
    path.write_text('name = "t"\nduration_s = 10\n[vehicles]\ncount = 4\nlayout = "line"\nspacing_m = 0.3\n'
                    '[algorithm]\nname = "move-right"\n', encoding="utf-8")
    with pytest.raises(MissionError) as err:
        load_mission(path)
    assert err.value.field == "vehicles.spacing_m" and "overlap" in err.value.rule
    path.write_text(path.read_text(encoding="utf-8").replace("spacing_m = 0.3", "spacing_m = 0.6"), encoding="utf-8")
    world_from_mapping(world_document(load_mission(path)))


@pytest.mark.parametrize(("changes", "field", "rule"), [
    ({"speedup": -3.0}, "--speedup (overrides schedule.speedup)", "must be > 0"),
    ({"speedup": 0.0}, "--speedup (overrides schedule.speedup)", "must be > 0"),
    ({"speedup": math.nan}, "--speedup (overrides schedule.speedup)", "must be > 0"),
    ({"duration_s": -1.0}, "--duration (overrides duration_s)", "must be > 0"),
    ({"duration_s": 30.0}, "faults[0].at_s", "after the mission ends (duration_s = 30)"),
])
def test_overrides_go_through_the_missions_validation(changes, field, rule):
    m = load_mission(MISSIONS / "ft-async-crash.toml")
    with pytest.raises(MissionError) as err:
        with_overrides(m, **changes)
    assert err.value.field == field and rule in err.value.rule
    assert err.value.file == m.source


def test_valid_overrides_apply():
    m = load_mission(MISSIONS / "ft-async-crash.toml")
    assert with_overrides(m, speedup=None) == m
    fast = with_overrides(m, speedup=math.inf, lockstep=True, duration_s=120.0)
    assert (fast.schedule.speedup, fast.schedule.lockstep, fast.duration_s) == (math.inf, True, 120.0)
    assert fast.params == m.params and fast.vehicles == m.vehicles
    with pytest.raises(TypeError, match="no override 'altitude'"):
        with_overrides(m, altitude=3.0)


def test_the_speedup_flag_is_refused_by_argparse_before_anything_starts(capsys):
    p = argparse.ArgumentParser(prog="flock-mav run")
    p.add_argument("--speedup", type=speedup_arg)
    assert p.parse_args(["--speedup", "2.5"]).speedup == 2.5
    assert p.parse_args(["--speedup", "max"]).speedup == math.inf
    for bad in ("-3", "0", "nan", "fast"):
        with pytest.raises(SystemExit) as exit_:
            p.parse_args(["--speedup", bad])
        assert exit_.value.code == 2
        err = capsys.readouterr().err
        assert "argument --speedup" in err and ("must be > 0" in err or "not a number" in err), err


@pytest.mark.parametrize("speedup", ["-3", "0", "nan"])
def test_run_with_a_bad_speedup_starts_nothing(tmp_path, speedup):
    out = tmp_path / "run"
    p = subprocess.run([sys.executable, "-m", "flock_mav", "run", str(MISSIONS / "ft-async-crash.toml"),
                        "--speedup", speedup, "--out", str(out)], capture_output=True, text=True, timeout=60,
                       check=False)
    assert p.returncode == 2 and "argument --speedup" in p.stderr, p.stdout + p.stderr
    assert not out.exists()


def test_run_mission_validates_its_speedup_override(tmp_path):
    from flock_mav.mission.runner import run_mission

    with pytest.raises(MissionError) as err:
        run_mission(MISSIONS / "ft-async-crash.toml", tmp_path / "run", speedup=-3.0)
    assert err.value.field == "--speedup (overrides schedule.speedup)"
    assert not (tmp_path / "run").exists()


def test_every_vehicles_home_must_be_on_the_map(tmp_path):
    """Origin at 89 deg, the edge the geodesy accepts: the homes north of it are beyond, and the
    agent of such a vehicle would fail on its HOME_POSITION."""
    path = _mission(tmp_path, "lat_deg = -35.363261", "lat_deg = 89.0")
    with pytest.raises(MissionError) as err:
        load_mission(path)
    assert err.value.field == "vehicles.start[0]" and "home (lat 89.0000" in err.value.rule
    doc = world_document(load_mission(MISSIONS / "ft-async-crash.toml"))
    doc["origin"]["lat_deg"] = 89.0
    with pytest.raises(ParameterError) as sim_err:
        world_from_mapping(doc)
    assert sim_err.value.parameter == "vehicles.positions_ne_m[0]" and "[-89, 89]" in sim_err.value.rule


# mission field -> a strategy of values every rule accepts
_VALID = {
    ("vehicles", "altitude_m"): st.floats(1, 100), ("schedule", "rate_hz"): st.floats(0.01, 100),
    ("schedule", "jitter"): st.floats(0, 0.999), ("schedule", "rate_spread"): st.floats(0, 0.999),
    ("schedule", "arrive_share"): st.floats(0, 0.999), ("sensing", "noise_m"): st.floats(0, 0.05),
    ("sensing", "range_m"): st.floats(0.01, 100), ("origin", "lat_deg"): st.floats(-88.99, 88.99),
    ("origin", "lon_deg"): st.floats(-180, 180), ("origin", "alt_m"): st.floats(-500, 10000),
}
_ANY = st.one_of(st.floats(-1e12, 1e12), st.sampled_from([0.0, 1.0, 0.999999, 100.0, 100.000001, 1e9, 90.0, -1e-9]))


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(valid=st.fixed_dictionaries(_VALID), broken=st.sampled_from([None, *_VALID]), value=_ANY,
       spacing=st.floats(0.01, 30), layout=st.sampled_from(["polygon", "line", "grid", "random"]),
       count=st.integers(1, 12), disc=st.tuples(st.floats(-40, 40), st.floats(-40, 40), st.floats(0.01, 10)))
def test_whatever_check_accepts_the_simulator_accepts(valid, broken, value, spacing, layout, count, disc):
    """Valid values everywhere but (maybe) one field set to anything: if the mission validates, the
    simulator accepts its world."""
    raw = {"name": "p", "duration_s": 10.0, "algorithm": {"name": "move-right"},
           "vehicles": {"count": count, "layout": layout, "spacing_m": spacing},
           "obstacles": [{"type": "disc", "center": [disc[0], disc[1]], "radius_m": disc[2]}]}
    for (table, key), v in valid.items():
        raw.setdefault(table, {})[key] = value if (table, key) == broken else v
    try:
        m = parse_mission(raw, "p.toml")
    except MissionError:
        return
    world_from_mapping(world_document(m))
