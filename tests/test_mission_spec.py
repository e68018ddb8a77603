"""Mission files: valid ones load, every broken rule is reported with file, field and rule."""

import subprocess
import sys
from pathlib import Path

import pytest

from flock_mav.mission import MissionError, load_mission

GOOD = """
name = "t"
duration_s = 60
[vehicles]
count = 5
layout = "line"
[algorithm]
name = "move-right"
[algorithm.params]
step_m = 0.2
[schedule]
kind = "async"
k = 2
[leader]
waypoints = [[0, 0], [10, 0]]
[[obstacles]]
type = "disc"
center = [1, 2]
radius_m = 1
[[obstacles]]
type = "polygon"
vertices = [[5, 5], [6, 5], [6, 6]]
[[faults]]
kind = "crash"
vehicle = 2
at_s = 10
[[faults]]
kind = "crash"
vehicle = "leader"
at_s = 20
[[faults]]
kind = "corrupt"
case = 3
at_s = 5
end_s = 15
[criteria]
formation_within_m = 0.5
formation_by_s = 50
"""


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "m.toml"
    p.write_text(text)
    return p


def test_a_fault_may_name_its_vehicle_by_sysid_as_ground_stations_do(tmp_path):
    m = load_mission(_write(tmp_path, GOOD.replace("vehicle = 2", "sysid = 3", 1)))
    assert m.faults[0].vehicle == 2 == load_mission(_write(tmp_path, GOOD)).faults[0].vehicle


def test_a_valid_mission_loads(tmp_path):
    m = load_mission(_write(tmp_path, GOOD))
    assert m.vehicles.count == 5 and m.schedule.k == 2 and len(m.obstacles) == 2
    assert m.faults[1].vehicle == "leader" and m.faults[2].case == 3
    assert m.leader.waypoints == ((0.0, 0.0), (10.0, 0.0))


@pytest.mark.parametrize(
    ("old", "new", "field", "rule"),
    [
        ("count = 5", "count = 0", "vehicles.count", ">= 1"),
        ("count = 5", "count = 300", "vehicles.count", "254"),
        ("step_m = 0.2", "step_m = -1", "algorithm.params.step_m", "> 0"),
        ("step_m = 0.2", "stepm = 1", "algorithm.params.stepm", "unknown parameter"),
        ('name = "move-right"', 'name = "zz"', "algorithm.name", "unknown algorithm"),
        ("vehicle = 2", "vehicle = 9", "faults[0].vehicle", "0..4"),
        ("vehicle = 2", "sysid = 6", "faults[0].sysid", "1..5"),
        ("vehicle = 2", "sysid = 0", "faults[0].sysid", ">= 1"),
        ("vehicle = 2", "vehicle = 2\nsysid = 3", "faults[0].sysid", "not both"),
        ("at_s = 10", "at_s = 100", "faults[0].at_s", "after the mission ends"),
        ("case = 3", "case = 7", "faults[2].case", "1..4"),
        ("end_s = 15", "end_s = 1", "faults[2].end_s", "> 5"),
        ('kind = "async"', 'kind = "sometimes"', "schedule.kind", "one of"),
        ("radius_m = 1", "radius_m = 0", "obstacles[0].radius_m", "> 0"),
        ("vertices = [[5, 5], [6, 5], [6, 6]]", "vertices = [[5, 5], [6, 5]]", "obstacles[1].vertices", "3"),
        ("formation_by_s = 50", "", "criteria.formation_by_s", "go together"),
        ("duration_s = 60", "duration_s = 60\nspeed = 3", "speed", "unknown field"),
        ("duration_s = 60", 'duration_s = "long"', "duration_s", "must be float"),
        ("duration_s = 60", "duraton_s = 60", "duraton_s", "unknown field (did you mean duration_s?)"),
        ("duration_s = 60", "", "duration_s", "is required"),
    ],
)
def test_each_rule_names_file_field_and_rule(tmp_path, old, new, field, rule):
    assert old in GOOD
    path = _write(tmp_path, GOOD.replace(old, new, 1))
    with pytest.raises(MissionError) as err:
        load_mission(path)
    assert err.value.file == str(path) and err.value.field == field and rule in err.value.rule


def test_syntax_errors_and_missing_files(tmp_path):
    with pytest.raises(MissionError, match="not valid TOML"):
        load_mission(_write(tmp_path, "name = "))
    with pytest.raises(MissionError, match="does not exist"):
        load_mission(tmp_path / "nope.toml")


def test_check_command_validates_only(tmp_path):
    good = _write(tmp_path, GOOD)
    p = subprocess.run([sys.executable, "-m", "flock_mav", "check", str(good)], capture_output=True, text=True,
                       check=False)
    assert p.returncode == 0 and ": ok: t: 5 vehicles" in p.stdout
    bad = tmp_path / "bad.toml"
    bad.write_text(GOOD.replace("count = 5", "count = -2"))
    p = subprocess.run([sys.executable, "-m", "flock_mav", "check", str(bad)], capture_output=True, text=True,
                       check=False)
    assert p.returncode == 2 and "vehicles.count: must be >= 1" in p.stderr


def test_sensor_noise_sets_the_failure_detectors_tolerance(tmp_path):
    base = """
name = "n"
duration_s = 10
[vehicles]
count = 4
[algorithm]
name = "ft"
[algorithm.params]
d_m = 8.0
eps_r_m = 3.0
[sensing]
noise_m = {noise}
"""
    m = load_mission(_write(tmp_path, base.format(noise=0.02)))
    assert m.params.still_m == pytest.approx(0.12)  # 6 sigma
    assert load_mission(_write(tmp_path, base.format(noise=0.0))).params.still_m is None
    with pytest.raises(MissionError) as err:
        load_mission(_write(tmp_path, base.format(noise=0.5)))
    assert err.value.field == "sensing.noise_m" and "still_m" in err.value.rule


def test_obstacle_collisions_can_be_the_only_collision_criterion(tmp_path):
    text = """
name = "o"
duration_s = 10
[vehicles]
count = 3
[algorithm]
name = "adaptive"
[criteria]
no_collisions = false
no_obstacle_collisions = true
"""
    c = load_mission(_write(tmp_path, text)).criteria
    assert (c.no_collisions, c.no_obstacle_collisions) == (False, True)
    assert load_mission(_write(tmp_path, text.replace("no_obstacle_collisions = true\n", ""))).criteria \
        .no_obstacle_collisions is False
