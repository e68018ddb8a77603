"""A scripted flight's fleet arrays, frame by frame, hashed: the frame's fast paths must not change a bit.

The flight (6 vehicles, gusty wind, a fence) goes through takeoff, position, velocity and
acceleration setpoints, a GUIDED timeout into a brake, a fence breach into RTL, a collision, a
landing, a crash in the air (a fall) and a vehicle left idle on the ground. Every FleetState array
is hashed after every frame; DIGEST was recorded before the per-frame optimisations of
docs/performance.md ("The frame's fixed cost").
"""

from __future__ import annotations

import hashlib
import math

import numpy as np
import pytest

from flock_mav.protocol import codec
from flock_mav.protocol.dialect import mavlink as M
from flock_mav.protocol.modes import CopterMode
from sim_vehicle import control as C
from sim_vehicle import physics
from sim_vehicle.config import SimConfig, Wind
from sim_vehicle.physics import direct_c_available
from sim_vehicle.sim import Simulation
from sim_vehicle.state import CRASHED, FALLING, FLYING, GROUND_DISARMED, LANDING

DIGEST = "49b585d4734def169a1f00a4e72fe6720a1b95f18fa9e85d7705d03719a90696"
HOVER_DIGEST = "ac0849c9697aeed26ee826f0dc75ccc94c157c4c0a2e5e7209af62738222b11d"
SIM_S = 40.0
POSITION, VELOCITY, ACCEL = 0x0DF8, 0x0DC7, 0x0C3F


def _command(ch: codec.Channel, sysid: int, command: int, *params: float) -> bytes:
    p = list(params) + [0.0] * (7 - len(params))
    return ch.pack("COMMAND_LONG", target_system=sysid, target_component=1, command=command, confirmation=0,
                   param1=p[0], param2=p[1], param3=p[2], param4=p[3], param5=p[4], param6=p[5], param7=p[6])


def _target(ch: codec.Channel, sysid: int, mask: int, x: float = 0.0, y: float = 0.0, z: float = -10.0,
            vx: float = 0.0, vy: float = 0.0, afx: float = 0.0, afy: float = 0.0) -> bytes:
    return ch.pack("SET_POSITION_TARGET_LOCAL_NED", target_system=sysid, target_component=1,
                   coordinate_frame=M.MAV_FRAME_LOCAL_NED, type_mask=mask, x=x, y=y, z=z, vx=vx, vy=vy,
                   afx=afx, afy=afy)


def _script(ch: codec.Channel, sysids: list[int], t: float) -> list[tuple[int, bytes]]:
    """The datagrams each vehicle gets at sim time t (s)."""
    out: list[tuple[int, bytes]] = []
    if t == 0.0:
        for i in range(5):  # vehicle 5 stays on the ground, disarmed
            out.append((i, _command(ch, sysids[i], M.MAV_CMD_DO_SET_MODE, 1, int(CopterMode.GUIDED))))
            out.append((i, _command(ch, sysids[i], M.MAV_CMD_COMPONENT_ARM_DISARM, 1)))
            out.append((i, _command(ch, sysids[i], M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 8 + i)))
    half = round(t * 2) == t * 2
    if 8.0 <= t < 30.0 and half:
        a = 0.3 * t
        out.append((0, _target(ch, sysids[0], POSITION, 3 * math.cos(a), 3 * math.sin(a))))
        if t < 20.0:
            out.append((1, _target(ch, sysids[1], VELOCITY, vx=4.0, vy=0.5)))  # into the fence: RTL
        if t < 12.0:
            out.append((2, _target(ch, sysids[2], ACCEL, afx=0.8, afy=-0.6)))  # then a timeout: brake
        if t < 16.0:
            out.append((4, _target(ch, sysids[4], POSITION, x=-5.0, y=0.0, z=-9.0)))  # onto vehicle 3
    if t == 9.0:
        out.append((3, _command(ch, sysids[3], M.MAV_CMD_CONDITION_YAW, 120.0, 30.0, 1, 0)))
    if t == 22.0:
        out.append((2, _command(ch, sysids[2], M.MAV_CMD_NAV_LAND)))
    if t == 30.0:  # forced disarm in the air: a fall
        out.append((3, _command(ch, sysids[3], M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196)))
    return out


def _hover_script(ch: codec.Channel, sysids: list[int], t: float) -> list[tuple[int, bytes]]:
    """The benchmark's traffic: everyone hovering in GUIDED, a slow circle target every 0.5 s."""
    if round(t * 2) != t * 2:
        return []
    return [(i, _target(ch, s, POSITION, 2 * math.cos(0.2 * t + i), 2 * math.sin(0.2 * t + i)))
            for i, s in enumerate(sysids)]


def _fly(hover: bool = False) -> tuple[str, dict[str, set[int]], int]:
    if hover:
        cfg = SimConfig(count=8, start="hover", speedup=math.inf, spacing_m=6.0, seed=3)
    else:
        cfg = SimConfig(count=6, start="ground", speedup=math.inf, spacing_m=5.0, seed=7,
                        wind=Wind(speed_m_s=3.0, from_deg=40.0, gust_m_s=1.0),
                        params=(("FENCE_RADIUS", 30.0),))
    script = _hover_script if hover else _script
    sim = Simulation(cfg, sink=True, epoch_us=1_700_000_000_000_000)
    core = sim.core
    f = core.fleet
    ch = codec.Channel(255, 190)
    sysids = [int(s) for s in core.sysids]
    arrays = [name for name, v in vars(f).items() if isinstance(v, np.ndarray)]
    h = hashlib.sha256()
    seen: dict[str, set[int]] = {"h_mode": set(), "v_mode": set(), "phase": set(), "rtl_stage": set()}
    frames = round(SIM_S * 1e6 / core.frame_us)
    for k in range(frames):
        t = k * core.frame_us / 1e6
        for i, d in script(ch, sysids, t):
            sim._datagram(i, 0, d)
        if not hover and k == round(26.0 * 1e6 / core.frame_us):
            core.crash(0)  # in the air: frozen where it is
        sim.frame()
        for name in arrays:
            h.update(np.ascontiguousarray(getattr(f, name)).tobytes())
        for key, s in seen.items():
            s.update(int(x) for x in getattr(f, key))
    collisions = sim.counts["collisions"]
    sim.close()
    return h.hexdigest(), seen, collisions


def test_scripted_flight_is_bit_identical_to_the_recorded_one():
    digest, seen, collisions = _fly()
    assert {C.H_IDLE, C.H_POSITION, C.H_VELOCITY, C.H_ACCEL, C.H_BRAKE} <= seen["h_mode"]
    assert {C.V_GROUND, C.V_ALTITUDE, C.V_LAND, C.V_FALL} <= seen["v_mode"]
    assert {GROUND_DISARMED, FLYING, LANDING, FALLING, CRASHED} <= seen["phase"]
    assert {1, 2} <= seen["rtl_stage"]
    assert collisions > 0
    assert digest == DIGEST


def test_hovering_fleet_with_setpoints_is_bit_identical_to_the_recorded_one():
    digest, seen, collisions = _fly(hover=True)
    assert seen["h_mode"] == {C.H_POSITION} and collisions == 0
    assert digest == HOVER_DIGEST


@pytest.mark.skipif(not direct_c_available(), reason="this pymunk takes the public path already")
def test_pymunks_public_path_gives_the_same_bits(monkeypatch: pytest.MonkeyPatch) -> None:
    """With a pymunk version the direct C path was not checked against, the public path flies the same."""
    monkeypatch.setattr(physics, "direct_c_available", lambda: False)
    digest, _, collisions = _fly()
    assert collisions > 0 and digest == DIGEST


def test_any_of_and_all_of_agree_with_numpy():
    rng = np.random.default_rng(1)
    cases = [np.zeros(0, bool), np.zeros(3, bool), np.ones(3, bool), np.array([0, 2, 0]), np.array([np.nan, 0.0])]
    cases += [rng.random(n) < p for n in (1, 5, 40) for p in (0.0, 0.1, 0.9, 1.0)]
    for a in cases:
        assert C.any_of(a) == bool(a.any()) and C.all_of(a) == bool(a.all()), a
