"""The `[perception]` mission table: validation naming the mission's field, the world file the
simulator gets, and each agent's command line."""

import json
import tomllib
from pathlib import Path

import pytest

from flock_mav.mission.runner import MissionRunner
from flock_mav.mission.spec import MissionError, agent_look_intervals_s, load_mission
from flock_mav.mission.world import obstacles_latlon, world_document, write_toml
from sim_vehicle.config import load_world

MISSIONS = Path(__file__).resolve().parent.parent / "missions"


def _variant(tmp_path, old, new, name="ft-telemetry.toml"):
    text = (MISSIONS / name).read_text()
    assert old in text
    p = tmp_path / "m.toml"
    p.write_text(text.replace(old, new))
    return p


@pytest.mark.parametrize(("old", "new", "field"), [
    ('source = "telemetry"', 'source = "radar"', "perception.source"),
    ('look = "own-clock"', 'look = "later"', "perception.look"),
    ("loss = 0.1", "loss = 1.0", "perception.loss"),
    ("latency_ms = 100.0", "latency_ms = -5.0", "perception.latency_ms"),
    ("rate_hz = 10.0", "rate_hz = 0.0", "perception.rate_hz"),
    ("rate_hz = 10.0", "rate_hz = 10.0\nrange_m = 0.0", "perception.range_m"),
    ("rate_hz = 10.0", "rate_hz = 10.0\nsilence_s = 0.2", "perception.silence_s"),
    ('kind = "free"', 'kind = "async"', "perception.look"),  # the simulator's schedules need look = scheduler
    ('look = "own-clock"', 'look = "scheduler"\ndialect = false', "perception.dialect"),
    ('look = "own-clock"', 'look = "own-clock"\ncolour = "red"', "perception.colour"),
    ("[perception]", "[sensing]\nnoise_m = 0.02\n\n[perception]", "sensing"),
    ("speedup = 10.0", "lockstep = true", "schedule.lockstep"),
    ("look_wait_s = 0.55", "look_wait_s = 0.1", "perception.look_wait_s"),  # below latency + a clock step
    ("look_wait_s = 0.55", "look_wait_s = 1.5", "perception.look_wait_s"),  # above the longest a Look waits
    ('look = "own-clock"', 'look = "scheduler"', "perception.look_wait_s"),  # the scheduler's Looks wait for nothing
    ('kind = "free"', 'kind = "free"\nk = 1', "schedule.k"),  # below the k the Look intervals imply
])
def test_perception_rules_name_the_missions_field(tmp_path, old, new, field):
    with pytest.raises(MissionError) as exc:
        load_mission(_variant(tmp_path, old, new))
    assert exc.value.field == field, str(exc.value)


def test_sensor_perception_refuses_telemetry_only_fields(tmp_path):
    text = (MISSIONS / "ft-async-crash.toml").read_text() + '\n[perception]\nlook = "own-clock"\n'
    p = tmp_path / "m.toml"
    p.write_text(text)
    with pytest.raises(MissionError, match="perception.look"):
        load_mission(p)
    assert load_mission(MISSIONS / "ft-async-crash.toml").perception.source == "sensor"


def test_the_world_file_carries_the_radio_and_the_simulator_reads_it_back(tmp_path):
    m = load_mission(MISSIONS / "ft-telemetry.toml")
    doc = world_document(m)
    assert doc["perception"] == {"source": "telemetry", "look": "own-clock", "rate_hz": 10.0, "latency_ms": 100.0,
                                 "loss": 0.1, "range_m": "inf", "dialect": True}
    write_toml(doc, tmp_path / "world.toml")
    cfg = load_world(tmp_path / "world.toml")
    assert cfg.perception.telemetry and cfg.perception.loss == 0.1 and cfg.perception.latency_ms == 100.0
    assert "perception" not in world_document(load_mission(MISSIONS / "ft-async-crash.toml"))


def test_each_agent_gets_its_swarm_port_look_trigger_latency_and_silence(tmp_path):
    m = load_mission(MISSIONS / "ft-telemetry.toml")
    argv = MissionRunner(m, tmp_path)._perception_args(3, {"swarm_port": 40123})
    assert argv[:4] == ["--perception", "telemetry", "--swarm", "udpout:127.0.0.1:40123"]
    assert argv[argv.index("--look") + 1] == "own-clock" and argv[argv.index("--latency-ms") + 1] == "100.0"
    assert argv[argv.index("--look-rate") + 1] == "2.0" and argv[argv.index("--look-jitter") + 1] == "0.1"
    assert "--forget-silent" not in argv  # F_T keeps a silent vehicle where it was last heard
    assert MissionRunner(load_mission(MISSIONS / "ft-async-crash.toml"), tmp_path)._perception_args(0, {}) == []


def test_own_clock_agents_get_the_free_schedules_own_rates(tmp_path):
    p = _variant(tmp_path, 'kind = "free"', 'kind = "free"\nrate_spread = 0.3\nallow_unsound_k = true')
    m = load_mission(p)
    runner = MissionRunner(m, tmp_path)
    rates = [float((a := runner._perception_args(i, {"swarm_port": 1}))[a.index("--look-rate") + 1])
             for i in range(7)]
    assert all(2.0 * 0.7 <= r <= 2.0 * 1.3 for r in rates) and len(set(rates)) == 7
    assert rates == [float((a := runner._perception_args(i, {"swarm_port": 1}))[a.index("--look-rate") + 1])
                     for i in range(7)]  # from the mission's seed: the same every time


def test_adaptive_agents_get_the_obstacle_map_in_latlon_and_forget_silent_neighbours(tmp_path):
    m = load_mission(MISSIONS / "adaptive-telemetry.toml")
    argv = MissionRunner(m, tmp_path)._perception_args(0, {"swarm_port": 1})
    assert "--forget-silent" in argv and argv[argv.index("--range") + 1] == "10.0"
    obstacles = json.loads(next(a for a in argv if a.startswith("--obstacles-json=")).split("=", 1)[1])
    assert obstacles == obstacles_latlon(m) and [o["radius_m"] for o in obstacles] == [7.5, 5.0, 2.5]
    assert obstacles[0]["lat_deg"] > m.origin.lat_deg and obstacles[0]["lon_deg"] > m.origin.lon_deg  # NE of it
    assert tomllib.loads((MISSIONS / "adaptive-telemetry.toml").read_text())["perception"]["silence_s"] == 0.5


def test_lockstep_cannot_serve_telemetry_perception_flag_or_world(tmp_path):
    from flock_mav.mission.spec import with_overrides
    from sim_vehicle.config import world_from_mapping

    with pytest.raises(MissionError) as exc:
        with_overrides(load_mission(MISSIONS / "ft-telemetry.toml"), lockstep=True)
    assert exc.value.field.startswith("--lockstep")
    with pytest.raises(Exception, match="lockstep"):
        world_from_mapping({"perception": {"source": "telemetry"}}, lockstep=True)


def test_free_running_agents_are_told_the_look_intervals_their_k_came_from(tmp_path):
    from flock_mav.agent.cli import _look_interval
    from flock_mav.errors import ParameterError

    m = load_mission(MISSIONS / "free-running.toml")
    (arg,) = MissionRunner(m, tmp_path)._perception_args(0, {})
    name, _, value = arg.partition("=")
    t_min, t_max, tolerance = _look_interval(value)
    assert name == "--look-interval" and (t_min, t_max) == pytest.approx(m.schedule.look_intervals_s())
    assert tolerance == pytest.approx(0.02)  # one frame of the simulator, on which its free schedule Looks
    for bad in ("0.2,0.1,0", "0.1,0.2", "0.1,0.2,0.5", "a,b,c"):
        with pytest.raises(ParameterError, match="--look-interval"):
            _look_interval(bad)


def test_own_clock_k_counts_each_looks_wait_for_news(tmp_path):
    """ft-telemetry: timer [0.45, 0.55] s, a Look waits [0.15, 0.55] s (look_wait_s): Looks 0.60 s to
    1.15 s apart, k = 2; without look_wait_s the longest wait (latency + 2 steps + silence_s) gives 3."""
    m = load_mission(MISSIONS / "ft-telemetry.toml")
    assert agent_look_intervals_s(m.schedule, m.perception) == pytest.approx((0.60, 1.15))
    assert m.schedule.k == 2 == m.params.k
    text = (MISSIONS / "ft-telemetry.toml").read_text().replace("look_wait_s = 0.55\n", "")
    (tmp_path / "hard.toml").write_text(text)
    hard = load_mission(tmp_path / "hard.toml")
    assert agent_look_intervals_s(hard.schedule, hard.perception) == pytest.approx((0.60, 1.80))
    assert hard.schedule.k == 3
    free = load_mission(MISSIONS / "free-running.toml")  # sensor perception: the timer's intervals alone
    assert agent_look_intervals_s(free.schedule, free.perception) == free.schedule.look_intervals_s()


def test_a_k_below_the_own_clock_bound_names_the_waits(tmp_path):
    text = (MISSIONS / "ft-telemetry.toml").read_text().replace("look_wait_s = 0.55\n", "")
    (tmp_path / "m.toml").write_text(text.replace('kind = "free"\n', 'kind = "free"\nk = 2\n'))
    with pytest.raises(MissionError, match=r"is 2, below the k = 3 .*wait for news \(0.15 to 1.2 s"):
        load_mission(tmp_path / "m.toml")


def test_own_clock_agents_are_told_the_look_intervals_their_k_rests_on(tmp_path):
    m = load_mission(MISSIONS / "ft-telemetry.toml")
    argv = MissionRunner(m, tmp_path)._perception_args(3, {"swarm_port": 40123})
    (arg,) = [a for a in argv if a.startswith("--look-interval=")]
    t_min, t_max, tol = (float(x) for x in arg.split("=", 1)[1].split(","))
    assert (t_min, t_max) == pytest.approx(agent_look_intervals_s(m.schedule, m.perception)) and tol == 0.001
